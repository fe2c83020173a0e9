"""``stairpilot bench TARGET``: benchmarks, one registered function per target.

Each target takes the parsed arguments and returns a JSON-able dict; ``--json``
prints it as one JSON object, otherwise as ``key: value`` lines. Register a
new target by adding it to :data:`TARGETS`.

Target ``sim``: real-time factor of the mock robot (physics + sensors + truth,
one thread) over an open-loop ascent of the paper's stairs, median of ``--runs``:
wall-clock and process-CPU figures (on a shared machine the CPU figure is the
one that says what one core can do).
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import time
from collections.abc import Callable
from typing import Any

from shared.errors import UserError

SIM_TARGET_RTF = 50.0  # the target: ≥ 50x real time at ≥ 500 Hz physics
MIN_RUNS = 1

Target = Callable[[argparse.Namespace], dict[str, Any]]


def bench_sim(args: argparse.Namespace) -> dict[str, Any]:
    from robot_agent.sim import Simulator
    from robot_agent.sim import openloop as ol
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


TARGETS: dict[str, Target] = {
    "sim": bench_sim,
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("target", choices=sorted(TARGETS), help="what to benchmark")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--runs", type=int, default=3, help="repetitions; the median is reported (default 3)")
    parser.add_argument("--duration", type=float, default=60.0, help="simulated seconds per run (default 60)")
    parser.add_argument("--robot", default="kenaf", help="robot profile name or TOML path")
    parser.add_argument("--stairs", default="paper-30-200", help="stair profile name or TOML path")


def run(args: argparse.Namespace) -> int:
    if args.runs < MIN_RUNS:
        raise UserError(f"--runs {args.runs} is not allowed; expected a whole number ≥ {MIN_RUNS}")
    if not (math.isfinite(args.duration) and args.duration > 0):
        raise UserError(f"--duration {args.duration} is not allowed; expected a time > 0 s")
    result = TARGETS[args.target](args)
    if args.json:
        print(json.dumps(result))
    else:
        for key, value in result.items():
            print(f"{key}: {value}")
    return 0
