"""``stairpilot bench TARGET``: benchmarks, one registered target each, each with its own flags
(``stairpilot bench TARGET --help``).

Each target takes the parsed arguments and returns a JSON-able dict; ``--json``
prints it as one JSON object, otherwise as ``key: value`` lines. Every target
prints its figure beside a floor measured in the same run, so that a noisy host
shows in both:

* ``sim`` — the mock robot's real-time factor (physics + sensors + truth, one
  thread, an open-loop ascent) beside the bare physics of the same bodies
  (robot_agent.bench.sim_speed);
* ``lockstep`` — a long lockstep mission (simulator + agent core, one thread)
  beside the core replayed with exact stamps plus the bare physics
  (robot_agent.bench.lockstep_speed);
* ``missions`` — the acceptance sweep (paper conditions x directions x seeds) on
  every core or a Dask cluster, beside perfect scaling of the missions' own times
  (robot_agent.bench.missions);
* ``latency`` — abort from the client's call to the stop command at a stand-in
  driver through a real agent, beside zenoh's bare two-hop round trip
  (robot_agent.bench.latency); ``--ros2`` through ``driver ros2``,
  ``--via-router`` through a TLS router with access control, as deployed;
* ``envelope`` — plan vs physics over a grid of stairs: JSON, a PNG heat map per
  direction and a table (robot_agent.bench.envelope);
* ``recovery`` — abort at seeded times over every moving phase of the paper's
  conditions, then continue or retreat as an operator would: successes per
  condition (robot_agent.bench.recovery);
* ``stress`` — live missions (sim + agent as child processes at normal priority,
  the mission --live machinery) while busy spin loops load the CPU: completed
  missions, pauses, latched holds and their reasons (robot_agent.bench.stress);
* ``estimation`` — the estimator and core per frame with jittered stamps beside
  exact ones, and import costs (robot_agent.bench.estimation).

Register a new target in :data:`TARGETS` with its function, its flags and a line
of help.
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from shared import logs
from shared.errors import UserError

MIN_RUNS = 1


@dataclass(frozen=True)
class Target:
    run: Callable[[argparse.Namespace], dict[str, Any]]
    add_flags: Callable[[argparse.ArgumentParser], None]
    help: str


def _runs_flags(p: argparse.ArgumentParser, *, runs: int, what: str, duration: bool = True) -> None:
    p.add_argument("--runs", type=int, default=runs, metavar="N",
                   help=f"{what}; the median is reported (default {runs})")
    if duration:
        p.add_argument("--duration", type=float, default=60.0, metavar="S",
                       help="simulated seconds per run (default 60; lockstep: the shortest mission allowed)")
    p.add_argument("--stairs", default="paper-30-200", help="stair profile name or TOML path (default paper-30-200)")


def _sim_flags(p: argparse.ArgumentParser) -> None:
    _runs_flags(p, runs=5, what="runs, seeds 0..N-1")


def _lockstep_flags(p: argparse.ArgumentParser) -> None:
    _runs_flags(p, runs=5, what="missions, seeds 0..N-1")
    p.add_argument("--noise", default="default", choices=("none", "default", "harsh"),
                   help="sensor noise preset (default: default)")


def _latency_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("--aborts", type=int, default=200, metavar="N", help="aborts to time (default 200)")
    p.add_argument("--actuator-qos", default="drop", choices=("drop", "block"),
                   help="the agent's actuator congestion control (default drop)")
    p.add_argument("--stairs", default="paper-30-200", help="the stairs the client sets (default paper-30-200)")
    p.add_argument("--set-stairs-aborts", type=int, default=50, metavar="N",
                   help="aborts sent while the agent plans a set_stairs, at rest (default 50; 0: none)")
    p.add_argument("--ros2", action="store_true",
                   help="through `stairpilot driver ros2` to a stand-in ROS 2 robot, timed at both ends (the "
                        "agent's command and the robot's zero Twist)")
    p.add_argument("--normal-priority", action="store_true",
                   help="run the agent, driver and echo children at normal priority (default: real-time, "
                        "chrt -f 10, as deployed, where this machine allows it)")
    p.add_argument("--via-router", action="store_true",
                   help="as deployed: the operator reaches the agent through a `stairpilot router` with TLS, mTLS "
                        "and access control (a key set made in a temporary directory); the driver stays on the "
                        "robot's loopback")


def _estimation_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("--noise", default="default", choices=("none", "default", "harsh"),
                   help="sensor noise preset of the recorded mission (default: default)")


def _missions_flags(p: argparse.ArgumentParser) -> None:
    from robot_agent.bench.missions import add_flags

    add_flags(p)


def _recovery_flags(p: argparse.ArgumentParser) -> None:
    from robot_agent.bench.missions import DEFAULT_SEEDS
    from robot_agent.bench.pool import add_pool_flags

    p.add_argument("--seeds", default=DEFAULT_SEEDS, metavar="LIST",
                   help=f"seeds of every condition, e.g. 0-19, 3 or 0,2,5-7 (default {DEFAULT_SEEDS})")
    p.add_argument("--conditions", default="all", metavar="STAIRS[:DIRECTION],...",
                   help="the conditions of the sweep (default all: every paper condition, both ways)")
    p.add_argument("--noise", default="default", choices=("none", "default", "harsh"),
                   help="sensor noise preset (default: default)")
    add_pool_flags(p)


def _stress_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("--stairs", default="paper-30-200", help="stair profile name or TOML path (default paper-30-200)")
    p.add_argument("--busy", default="4", metavar="N",
                   help="busy processes (spin loops) loading the CPU meanwhile (default 4)")
    p.add_argument("--missions", default="10", metavar="K", help="live missions to run (default 10)")


def _envelope_flags(p: argparse.ArgumentParser) -> None:
    from robot_agent.bench.envelope import add_flags

    add_flags(p)


def bench_sim(args: argparse.Namespace) -> dict[str, Any]:
    """The mock robot's real-time factor beside its bare-physics floor (robot_agent.bench.sim_speed)."""
    from robot_agent.bench.sim_speed import bench_sim as run_sim
    from shared.profiles import load_robot, load_stairs

    return run_sim(load_robot(args.robot), load_stairs(args.stairs), args.runs, args.duration)


def bench_lockstep(args: argparse.Namespace) -> dict[str, Any]:
    """A long lockstep mission beside core replay + bare physics (robot_agent.bench.lockstep_speed)."""
    from robot_agent.bench.lockstep_speed import bench_lockstep as run_lockstep
    from shared.profiles import load_robot, load_stairs

    return run_lockstep(load_robot(args.robot), load_stairs(args.stairs), args.runs, args.duration, args.noise)


def bench_missions(args: argparse.Namespace) -> dict[str, Any]:
    """The acceptance sweep on every core or a Dask cluster (robot_agent.bench.missions)."""
    from robot_agent.bench.missions import bench_missions as run_missions

    return run_missions(args)


def bench_latency(args: argparse.Namespace) -> dict[str, Any]:
    """Abort latency through the real agent, beside zenoh's two-hop round trip (robot_agent.bench.latency)."""
    from robot_agent.bench.latency import bench_latency as run_latency

    return run_latency(args)


def bench_estimation(args: argparse.Namespace) -> dict[str, Any]:
    """The estimator's cost per frame with exact and jittered stamps, and import costs
    (robot_agent.bench.estimation)."""
    from robot_agent.bench.estimation import run as run_estimation

    return run_estimation(robot=args.robot, seed=0, noise=args.noise)


def parse_conditions(text: str) -> list[tuple[str, Any]]:
    """'all' or 'paper-30-200:ascend,paper-45-200' -> [(stairs, Direction)] (no direction: both)."""
    from robot_agent.bench.missions import PAPER_CONDITIONS
    from shared.messages import Direction

    if text.strip() == "all":
        return [(name, d) for name in PAPER_CONDITIONS for d in Direction]
    out = []
    for part in text.split(","):
        name, _, direction = part.strip().partition(":")
        try:
            ways = [Direction(direction)] if direction else list(Direction)
        except ValueError:
            raise UserError(f"--conditions {text!r}: {direction!r} is not ascend or descend") from None
        if not name:
            raise UserError(f"--conditions {text!r}: expected STAIRS[:DIRECTION],... or all")
        out.extend((name, d) for d in ways)
    return out


def bench_recovery(args: argparse.Namespace) -> dict[str, Any]:
    """Abort anywhere on the flight, then continue or retreat (robot_agent.bench.recovery)."""
    from robot_agent.bench.missions import parse_seeds
    from robot_agent.bench.pool import parse_jobs, parse_scheduler
    from robot_agent.bench.recovery import run as run_recovery
    from shared.profiles import load_robot

    return run_recovery(load_robot(args.robot), parse_conditions(args.conditions), parse_seeds(args.seeds),
                        noise=args.noise, jobs=parse_jobs(args.jobs), scheduler=parse_scheduler(args.scheduler))


def bench_stress(args: argparse.Namespace) -> dict[str, Any]:
    """Live missions under CPU load (robot_agent.bench.stress)."""
    from robot_agent.bench import stress

    busy = stress.whole_in("--busy", args.busy, 0, stress.MAX_BUSY)
    missions = stress.whole_in("--missions", args.missions, 1, stress.MAX_MISSIONS)
    return stress.run(args.robot, args.stairs, busy, missions)


def bench_envelope(args: argparse.Namespace) -> dict[str, Any]:
    """Plan vs physics over a grid of stairs (robot_agent.bench.envelope)."""
    from robot_agent.bench.envelope import bench_envelope as run_envelope

    return run_envelope(args)


TARGETS: dict[str, Target] = {
    "sim": Target(bench_sim, _sim_flags, "the simulator's real-time factor beside its bare-physics floor"),
    "estimation": Target(bench_estimation, _estimation_flags,
                         "estimator and core cost per frame, jittered beside exact stamps; import costs"),
    "latency": Target(bench_latency, _latency_flags,
                      "abort latency client → agent → driver beside zenoh's bare two-hop round trip"),
    "missions": Target(bench_missions, _missions_flags,
                       "the acceptance sweep (paper stairs x directions x seeds) on every core or a Dask cluster"),
    "lockstep": Target(bench_lockstep, _lockstep_flags,
                       "a long lockstep mission's real-time factor beside core replay + bare physics"),
    "envelope": Target(bench_envelope, _envelope_flags,
                       "plan vs physics over a grid of stairs: JSON, a PNG heat map per direction, a table"),
    "recovery": Target(bench_recovery, _recovery_flags,
                       "abort anywhere on the paper's flights, then continue or retreat: successes per condition"),
    "stress": Target(bench_stress, _stress_flags,
                     "live missions while busy loops load the CPU: completions, pauses, latched holds"),
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="target", metavar="TARGET", required=True)
    for name in sorted(TARGETS):
        target = TARGETS[name]
        p = sub.add_parser(name, help=target.help, description=target.help)
        p.add_argument("--json", action="store_true", help="print one JSON object")
        p.add_argument("--robot", default="kenaf", help="robot profile name or TOML path (default kenaf)")
        target.add_flags(p)
        # after the target too (`bench missions --log-level info`); no default here, so a value
        # given before the target is not overwritten by the sub-parser's default
        p.add_argument("--log-level", default=argparse.SUPPRESS, choices=logs.LEVELS, metavar="LEVEL",
                       help="what this process logs on stderr (as before the target)")


def run(args: argparse.Namespace) -> int:
    runs = getattr(args, "runs", MIN_RUNS)
    if runs < MIN_RUNS:
        raise UserError(f"--runs {runs} is not allowed; expected a whole number ≥ {MIN_RUNS}")
    duration = getattr(args, "duration", 1.0)
    if not (math.isfinite(duration) and duration > 0):
        raise UserError(f"--duration {duration} is not allowed; expected a time > 0 s")
    result = TARGETS[args.target].run(args)
    text = result.pop("text", None)  # a target's own table, printed instead of key: value lines
    if args.json:
        print(json.dumps(result))
    elif text is not None:
        print(text)
    else:
        for line in result.get("table", ()):  # a target with a table prints it first
            print(line)
        for key, value in result.items():
            if key != "table":
                print(f"{key}: {value}")
    return 0
