"""``stairpilot bench TARGET``: benchmarks, one registered function per target.

Each target takes the parsed arguments and returns a JSON-able dict; ``--json``
prints it as one JSON object, otherwise as ``key: value`` lines. Register a
new target by adding it to :data:`TARGETS`.

Target ``missions``: the acceptance sweep (robot_agent.mission.lockstep): the paper's
three stair conditions x ascend/descend x ``--seeds``, with completed counts
and the shock figures (peak 20 ms acceleration, free fall) per condition, on
``--jobs`` processes.

Target ``envelope``: plan vs physics over a grid of stairs (robot_agent.bench.envelope):
JSON, a PNG heat map per direction and a table.

Target ``latency``: abort latency from the client's ``abort()`` call to the
stop command a stand-in driver receives, through a real ``stairpilot agent``
child, p50/p99 over ``--aborts``, beside zenoh's one-way latency measured in
the same run (robot_agent.bench.latency); ``--via-router``: the operator's
client goes through a TLS router with access control, as deployed.

Target ``lockstep``: real-time factor of a lockstep mission (simulator + agent
core, one thread, robot_agent.mission.lockstep) of at least ``--duration`` simulated
seconds: an ascent of the ``--stairs`` flight lengthened to LOCKSTEP_STEPS
steps (paper-30-200: 62 s), median over ``--runs`` seeds, wall-clock and CPU.

Target ``recovery``: abort at seeded times spread over every moving phase of the
paper's conditions, both directions, then recover as an operator would
(``--after-hold continue`` and ``retreat``): the table of successes per condition
(robot_agent.bench.recovery). ``--conditions`` narrows it (``paper-30-200:ascend,...``).

Target ``stress``: ``--missions`` live missions (sim + agent as child processes at
normal priority, the mission --live machinery) while ``--busy`` pure-Python spin
loops load the CPU: completed missions, pauses, latched holds and their reasons
(robot_agent.bench.stress).

Target ``sim``: real-time factor of the mock robot (physics + sensors + truth,
one thread) over an open-loop ascent of the paper's stairs, median of ``--runs``:
wall-clock and process-CPU figures (on a shared machine the CPU figure is the
one that says what one core can do).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import statistics
import time
from collections.abc import Callable
from typing import Any

from shared.errors import UserError

SIM_TARGET_RTF = 50.0  # the target: ≥ 50x real time at ≥ 500 Hz physics
LOCKSTEP_TARGET_RTF = 20.0  # the autonomy issue's target for a 60 s mission in lockstep
LOCKSTEP_STEPS = 10  # 30°/200 mm with 10 steps: a 62 s ascent, the shortest past 60 s
MIN_RUNS = 1

Target = Callable[[argparse.Namespace], dict[str, Any]]


def bench_sim(args: argparse.Namespace) -> dict[str, Any]:
    from robot_agent.drivers.sim import Simulator
    from robot_agent.drivers.sim import openloop as ol
    from shared.messages import ActuatorCommand
    from shared.profiles import load_robot, load_stairs

    robot = load_robot(args.robot)
    stairs = load_stairs(args.stairs)
    script = ol.ascent_script(robot, ol.in_line_angles(robot))
    runs: list[dict[str, float]] = []
    outcome: dict[str, Any] = {}
    for run in range(args.runs):
        sim = Simulator(robot, stairs, seed=run, noise="default")
        sim.reset(placement="ascend")
        steps = round(args.duration / sim.dt)
        commands = []
        for i in range(steps):
            speed, theta_f, theta_r = script(i * sim.dt, None)  # type: ignore[arg-type]
            commands.append(
                ActuatorCommand(
                    seq=i,
                    stamp_s=i * sim.dt,
                    track_left_mps=speed,
                    track_right_mps=speed,
                    flipper_front_rad=theta_f,
                    flipper_rear_rad=theta_r,
                )
            )
        world = sim.world
        advance = world.advance
        physics = [0.0]

        def timed_advance(n: int, dt: float, **kw: Any) -> None:
            t0 = time.perf_counter()
            advance(n, dt, **kw)
            physics[0] += time.perf_counter() - t0

        world.advance = timed_advance  # type: ignore[method-assign]
        truth_time = 0.0
        perf = time.perf_counter
        wall0, cpu0 = perf(), time.process_time()
        for cmd in commands:
            sim.step(cmd)
            t0 = perf()
            sim.truth()
            truth_time += perf() - t0
        wall, cpu = perf() - wall0, time.process_time() - cpu0
        sim_s = steps * sim.dt
        runs.append(
            {
                "wall_s": wall,
                "cpu_s": cpu,
                "rtf_wall": sim_s / wall,
                "rtf_cpu": sim_s / cpu if cpu > 0 else math.inf,
                "us_per_sensor_step": wall / steps * 1e6,
                "physics_share": physics[0] / wall,
                "truth_share": truth_time / wall,
            }
        )
        final = sim.truth()
        outcome = {
            "final_region": final.region,
            "accel_peak_g": round(final.accel_peak_g, 2),
            "failures": sorted({f.mode for f in sim.failures()}),
        }
    median = {k: statistics.median(r[k] for r in runs) for k in runs[0]}
    return {
        "target": "sim",
        "robot": robot.name,
        "stairs": stairs.name,
        "sim_seconds": args.duration,
        "runs": args.runs,
        "physics_rate_hz": robot.sim.physics_rate,
        "physics_steps_per_sensor_step": round(robot.sim.physics_rate / robot.imu.rate),
        "sensor_rate_hz": robot.imu.rate,
        "threads": 1,  # pymunk and the sensor models run in this one Python thread
        "rtf_median": round(median["rtf_wall"], 1),
        "rtf_cpu_median": round(median["rtf_cpu"], 1),
        "rtf_runs": [round(r["rtf_wall"], 1) for r in runs],
        "us_per_sensor_step": round(median["us_per_sensor_step"], 1),
        "physics_share": round(median["physics_share"], 3),
        "truth_share": round(median["truth_share"], 3),
        "target_rtf": SIM_TARGET_RTF,
        "meets_target": median["rtf_wall"] >= SIM_TARGET_RTF,
        "outcome": outcome,
    }


PAPER_CONDITIONS = ("paper-30-200", "paper-30-300", "paper-45-200")  # the paper's §6.2 stairs, n = 4
DEFAULT_MISSION_SEEDS = "0-19"


def parse_seeds(text: str) -> list[int]:
    """'0-19' or '3' or '0,2,5-7' -> the seeds (whole numbers ≥ 0)."""
    seeds: list[int] = []
    try:
        for part in text.split(","):
            lo, _, hi = part.strip().partition("-")
            a, b = int(lo), int(hi) if hi else int(lo)
            if a < 0 or b < a:
                raise ValueError
            seeds.extend(range(a, b + 1))
    except ValueError:
        raise UserError(f"--seeds {text!r} is not allowed; expected seeds like 0-19, 3 or 0,2,5-7") from None
    return seeds


def _stats(values: list[float]) -> dict[str, float]:
    return {"median": round(statistics.median(values), 3), "max": round(max(values), 3)}


def bench_missions(args: argparse.Namespace) -> dict[str, Any]:
    """The acceptance sweep: every paper condition x both directions x the seeds, in lockstep,
    on ``--jobs`` processes (robot_agent.bench.pool: the same results as one)."""
    from robot_agent.bench.campaign import mission_summary
    from robot_agent.bench.pool import parse_jobs, run_all
    from robot_agent.mission.lockstep import MissionConfig
    from shared.messages import Direction
    from shared.profiles import load_robot, load_stairs

    robot = load_robot(args.robot)
    seeds = parse_seeds(args.seeds or DEFAULT_MISSION_SEEDS)
    jobs = parse_jobs(args.jobs)
    mitigation = not args.no_shock_mitigation
    conditions: list[dict[str, Any]] = []
    not_completed: list[dict[str, Any]] = []
    wall0 = time.perf_counter()
    groups = [(name, direction) for name in PAPER_CONDITIONS for direction in Direction]
    configs = [MissionConfig(robot, load_stairs(name), direction, seed=seed, noise=args.noise,
                             shock_mitigation=mitigation)
               for name, direction in groups for seed in seeds]
    summaries = run_all(mission_summary, configs, jobs, label="missions")
    rtfs = [r["realtime_factor"] for r in summaries]
    cpu_rtfs = [r["cpu_realtime_factor"] for r in summaries]
    for g, (name, direction) in enumerate(groups):
        results = summaries[g * len(seeds):(g + 1) * len(seeds)]
        for seed, r in zip(seeds, results):
            if r["outcome"] != "completed" or r["failures"]:
                not_completed.append({"stairs": name, "direction": direction.value, "seed": seed,
                                      "outcome": r["outcome"], "reason": r["reason"]})
        shock_failures = sum(1 for r in results if any(f["mode"] == "excessive_shock" for f in r["failures"]))
        clearances = [r["clearance_mm"] for r in results if r["clearance_mm"] is not None]
        conditions.append({
            "stairs": name, "direction": direction.value, "missions": len(results),
            "completed": sum(1 for r in results if r["outcome"] == "completed" and not r["failures"]),
            "excessive_shock": shock_failures,
            "peak_accel_g": _stats([r["peak_accel_g"] for r in results]),
            "max_free_fall_mm": _stats([r["max_free_fall_mm"] for r in results]),
            "duration_s": _stats([r["duration_s"] for r in results]),
            "clearance_mm_min": min(clearances) if clearances else None,  # truth: outline past the last edge
            # the agent's own detections (robot_agent.estimation.progress): missions with any
            "slip_detected": sum(1 for r in results if any(d["kind"] == "slipping" for d in r["detections"])),
            "mismatch_detected": sum(1 for r in results
                                     if any(d["kind"] == "stairs_mismatch" for d in r["detections"])),
        })
    return {
        "target": "missions",
        "robot": robot.name,
        "seeds": f"{seeds[0]}-{seeds[-1]}" if seeds == list(range(seeds[0], seeds[-1] + 1)) else args.seeds,
        "noise": args.noise,
        "shock_mitigation": mitigation,
        "missions": sum(c["missions"] for c in conditions),
        "completed": sum(c["completed"] for c in conditions),
        "conditions": conditions,
        "not_completed": not_completed,
        "realtime_factor_median": round(statistics.median(rtfs), 1),
        "cpu_realtime_factor_median": round(statistics.median(cpu_rtfs), 1),
        "realtime_factor_min": round(min(rtfs), 1),
        "jobs": jobs,
        "wall_s": round(time.perf_counter() - wall0, 1),
    }


def bench_lockstep(args: argparse.Namespace) -> dict[str, Any]:
    """Real-time factor of one long mission in lockstep, median over ``--runs`` seeds."""
    from robot_agent.mission.lockstep import MissionConfig, run_mission
    from shared.messages import Direction
    from shared.profiles import load_robot, load_stairs

    robot = load_robot(args.robot)
    base = load_stairs(args.stairs)
    steps = max(base.steps, LOCKSTEP_STEPS)
    stairs = dataclasses.replace(base, steps=steps, name=f"{base.name}, {steps} steps")
    runs = [run_mission(MissionConfig(robot, stairs, Direction.ASCEND, seed=seed, noise=args.noise))
            for seed in range(args.runs)]
    short = [r.duration_s for r in runs if r.duration_s < args.duration]
    if short:
        raise UserError(f"the lockstep mission on {stairs.name} lasted {min(short):.1f} s, under --duration "
                        f"{args.duration:g} s; pick longer stairs with --stairs")
    median = statistics.median(r.realtime_factor for r in runs)
    return {
        "target": "lockstep",
        "robot": robot.name,
        "stairs": stairs.name,
        "direction": "ascend",
        "runs": args.runs,
        "outcomes": sorted({r.outcome for r in runs}),
        "sim_seconds_median": round(statistics.median(r.duration_s for r in runs), 2),
        "ticks_per_sim_second": robot.supervisor.control_rate,
        "threads": 1,  # the simulator and the agent core step in turn in this one thread
        "rtf_median": round(median, 1),
        "rtf_cpu_median": round(statistics.median(r.cpu_realtime_factor for r in runs), 1),
        "rtf_runs": [r.realtime_factor for r in runs],
        "us_per_tick": round(1e6 / (median * robot.supervisor.control_rate), 1),
        "target_rtf": LOCKSTEP_TARGET_RTF,
        "meets_target": median >= LOCKSTEP_TARGET_RTF,
    }


def bench_latency(args: argparse.Namespace) -> dict[str, Any]:
    """Abort latency through the real agent, beside zenoh's one-way latency (robot_agent.bench.latency)."""
    from robot_agent.bench.latency import bench_latency as run_latency

    return run_latency(args)


def bench_estimation(args: argparse.Namespace) -> dict[str, Any]:
    """The estimator's cost per frame with exact and jittered stamps, and import costs
    (robot_agent.bench.estimation)."""
    from robot_agent.bench.estimation import run as run_estimation

    return run_estimation(robot=args.robot, seed=0, noise=args.noise)


def parse_conditions(text: str) -> list[tuple[str, Any]]:
    """'all' or 'paper-30-200:ascend,paper-45-200' -> [(stairs, Direction)] (no direction: both)."""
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
    from robot_agent.bench.recovery import run as run_recovery
    from shared.profiles import load_robot

    return run_recovery(load_robot(args.robot), parse_conditions(args.conditions), parse_seeds(args.seeds or DEFAULT_MISSION_SEEDS),
                        noise=args.noise)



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
    "recovery": bench_recovery,
    "stress": bench_stress,
    "envelope": bench_envelope,
    "sim": bench_sim,
    "estimation": bench_estimation,
    "latency": bench_latency,
    "missions": bench_missions,
    "lockstep": bench_lockstep,
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("target", choices=sorted(TARGETS), help="what to benchmark")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--runs", type=int, default=3, help="repetitions; the median is reported (default 3)")
    parser.add_argument("--duration", type=float, default=60.0, help="simulated seconds per run (default 60)")
    parser.add_argument("--robot", default="kenaf", help="robot profile name or TOML path")
    parser.add_argument("--stairs", default="paper-30-200", help="stair profile name or TOML path")
    parser.add_argument("--busy", default="4", metavar="N",
                        help="stress: busy processes (spin loops) loading the CPU meanwhile (default 4)")
    parser.add_argument("--missions", default="10", metavar="K", help="stress: live missions to run (default 10)")
    parser.add_argument("--aborts", type=int, default=200, help="latency: aborts to time (default 200)")
    parser.add_argument("--actuator-qos", default="drop", choices=("drop", "block"),
                        help="latency: the agent's actuator congestion control (default drop)")
    parser.add_argument("--ros2", action="store_true",
                        help="latency: through `stairpilot driver ros2` to a stand-in ROS 2 robot, timed at both "
                             "ends (the agent's command and the robot's zero Twist)")
    parser.add_argument("--via-router", action="store_true",
                        help="latency: as deployed: the operator reaches the agent through a `stairpilot router` "
                             "with TLS, mTLS and access control (a key set made in a temporary directory); the "
                             "driver stays on the robot's loopback")
    parser.add_argument("--seeds", default=None,
                        help="missions, envelope: seeds, e.g. 0-19 or 0,3,5-7 (default 0-19; envelope 0-4)")
    parser.add_argument("--noise", default="default", choices=("none", "default", "harsh"),
                        help="missions, envelope: sensor noise preset (default: default)")
    parser.add_argument("--conditions", default="all",
                        help="recovery: STAIRS[:DIRECTION],... of the sweep (default: all paper conditions, both ways)")
    parser.add_argument("--no-shock-mitigation", action="store_true",
                        help="missions, envelope: keep eq. (5) through the pitch-down phases (the paper's baseline)")
    parser.add_argument("--jobs", default=None, metavar="N",
                        help="missions, envelope: processes to run missions on (default: this machine's cores); "
                             "the results do not depend on it")
    parser.add_argument("--inclines", default="20-45:5", metavar="DEG",
                        help="envelope: inclinations, from-to:step or a list (default 20-45:5)")
    parser.add_argument("--pitches", default="150-400:50", metavar="MM",
                        help="envelope: pitches, from-to:step or a list (default 150-400:50)")
    parser.add_argument("--directions", default="both", metavar="ascend|descend|both",
                        help="envelope: directions (default both)")
    parser.add_argument("--steps", type=int, default=None, metavar="N", help="envelope: steps per flight (default 4)")
    parser.add_argument("--baseline", action="store_true",
                        help="envelope: also run the accepted cells without shock mitigation, for the shock ratio")
    parser.add_argument("--out", default=None, metavar="FILE.json",
                        help="envelope: where to write the JSON (default envelope-ROBOT.json)")
    parser.add_argument("--png", default=None, metavar="FILE.png",
                        help="envelope: where to write the heat map (default: the JSON's name, .png)")


def run(args: argparse.Namespace) -> int:
    if args.runs < MIN_RUNS:
        raise UserError(f"--runs {args.runs} is not allowed; expected a whole number ≥ {MIN_RUNS}")
    if not (math.isfinite(args.duration) and args.duration > 0):
        raise UserError(f"--duration {args.duration} is not allowed; expected a time > 0 s")
    result = TARGETS[args.target](args)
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
