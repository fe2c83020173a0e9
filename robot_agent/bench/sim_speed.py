"""``stairpilot bench sim``: the mock robot's real-time factor beside its bare-physics floor.

Three variants of one open-loop ascent take turns, a chunk of CHUNK_PERIODS sensor
periods at a time, so that a noisy host slows them alike:

* ``sim``: :meth:`Simulator.step` then :meth:`Simulator.truth` every period (what the
  benchmark has always timed: physics, sensors, yaw, judges, truth);
* ``sim_no_truth``: ``step`` alone (what the lockstep runner and the driver node pay
  on the three periods of four they read no truth);
* ``floor``: the bare physics of the same bodies — the pymunk steps with the belt
  callback, fed the belt speed and servo rates ``sim`` gave its physics in the same
  chunk (:meth:`World.replay`); it retraces ``sim``'s trajectory bit for bit (checked,
  ``floor_matches``), so it does the same contact work.

Each variant is timed by the wall clock and by this thread's CPU time. The ratios
(``ratio_to_floor`` = floor time / sim time) compare the simulator with what it
cannot avoid, on the same host at the same moment.
"""

from __future__ import annotations

import statistics
import time
from typing import Any

SIM_TARGET_RTF = 100.0  # issue 15: ≥ 100x real time on one core ...
SIM_TARGET_FLOOR_RATIO = 0.66  # ... or ≥ 0.66 of the bare-physics floor measured in the same run
CHUNK_PERIODS = 200  # sensor periods per timed turn (1 s of simulation at 200 Hz)
VARIANTS = ("sim", "sim_no_truth", "floor")


def _commands(robot: Any, steps: int, dt: float) -> list[Any]:
    from robot_agent.drivers.sim import openloop as ol
    from shared.messages import ActuatorCommand

    script = ol.ascent_script(robot, ol.in_line_angles(robot))
    out = []
    for i in range(steps):
        speed, theta_f, theta_r = script(i * dt, None)  # type: ignore[arg-type]
        out.append(ActuatorCommand(seq=i, stamp_s=i * dt, track_left_mps=speed, track_right_mps=speed,
                                   flipper_front_rad=theta_f, flipper_rear_rad=theta_r))
    return out


def one_run(robot: Any, stairs: Any, seed: int, duration_s: float) -> dict[str, Any]:
    """One run: the three variants in turns over ``duration_s`` simulated seconds (seed ``seed``)."""
    from robot_agent.drivers.sim import Simulator

    sims = {}
    for name in VARIANTS:
        sim = Simulator(robot, stairs, seed=seed, noise="default")
        sim.reset(placement="ascend")
        sims[name] = sim
    full, bare, floor_sim = sims["sim"], sims["sim_no_truth"], sims["floor"]
    dt = full.dt
    steps = round(duration_s / dt)
    commands = _commands(robot, steps, dt)
    wall = dict.fromkeys(VARIANTS, 0.0)
    cpu = dict.fromkeys(VARIANTS, 0.0)
    perf, thread = time.perf_counter, time.thread_time
    world, n_phys, pdt = floor_sim.world, floor_sim.physics_steps, floor_sim.physics_dt
    for k, start in enumerate(range(0, steps, CHUNK_PERIODS)):
        chunk = commands[start:start + CHUNK_PERIODS]
        inputs: list[tuple[float, float, float]] = []
        record = inputs.append
        order = ("sim", "sim_no_truth") if k % 2 == 0 else ("sim_no_truth", "sim")
        for name in order:
            w0, c0 = perf(), thread()
            if name == "sim":
                step, truth = full.step, full.truth
                for cmd in chunk:
                    step(cmd)
                    truth()
                    record(full.physics_inputs)
            else:
                step = bare.step
                for cmd in chunk:
                    step(cmd)
            wall[name] += perf() - w0
            cpu[name] += thread() - c0
        w0, c0 = perf(), thread()
        world.replay(inputs, n_phys, pdt)
        wall["floor"] += perf() - w0
        cpu["floor"] += thread() - c0
    sim_s = steps * dt
    final = full.truth()
    mine, theirs = full.world.main, world.main
    return {
        "sim_s": sim_s,
        **{f"wall_{n}_s": wall[n] for n in VARIANTS},
        **{f"cpu_{n}_s": cpu[n] for n in VARIANTS},
        "floor_matches": (mine.position, mine.angle, mine.velocity) == (theirs.position, theirs.angle, theirs.velocity),
        "outcome": {"final_region": final.region, "accel_peak_g": round(final.accel_peak_g, 2),
                    "failures": sorted({f.mode for f in full.failures()})},
    }


def bench_sim(robot: Any, stairs: Any, runs: int, duration_s: float) -> dict[str, Any]:
    results = [one_run(robot, stairs, seed, duration_s) for seed in range(runs)]

    def med(f: Any) -> float:
        return statistics.median(f(r) for r in results)

    rtf = med(lambda r: r["sim_s"] / r["wall_sim_s"])
    rtf_cpu = med(lambda r: r["sim_s"] / r["cpu_sim_s"])
    ratio = med(lambda r: r["wall_floor_s"] / r["wall_sim_s"])
    ratio_cpu = med(lambda r: r["cpu_floor_s"] / r["cpu_sim_s"])
    steps = results[0]["sim_s"] / (1.0 / robot.imu.rate)
    return {
        "target": "sim",
        "robot": robot.name,
        "stairs": stairs.name,
        "sim_seconds": duration_s,
        "runs": runs,
        "physics_rate_hz": robot.sim.physics_rate,
        "physics_steps_per_sensor_step": round(robot.sim.physics_rate / robot.imu.rate),
        "sensor_rate_hz": robot.imu.rate,
        "threads": 1,  # pymunk and the sensor models run in this one Python thread
        "chunk_periods": CHUNK_PERIODS,
        "rtf_median": round(rtf, 1),
        "rtf_cpu_median": round(rtf_cpu, 1),
        "rtf_runs": [round(r["sim_s"] / r["wall_sim_s"], 1) for r in results],
        "rtf_no_truth_median": round(med(lambda r: r["sim_s"] / r["wall_sim_no_truth_s"]), 1),
        "floor_rtf_median": round(med(lambda r: r["sim_s"] / r["wall_floor_s"]), 1),
        "floor_rtf_cpu_median": round(med(lambda r: r["sim_s"] / r["cpu_floor_s"]), 1),
        "ratio_to_floor": round(ratio, 3),
        "ratio_to_floor_cpu": round(ratio_cpu, 3),
        "ratio_to_floor_runs": [round(r["wall_floor_s"] / r["wall_sim_s"], 3) for r in results],
        "floor_matches": all(r["floor_matches"] for r in results),
        "us_per_sensor_step": round(med(lambda r: r["wall_sim_s"]) / steps * 1e6, 1),
        "us_per_sensor_step_cpu": round(med(lambda r: r["cpu_sim_s"]) / steps * 1e6, 1),
        "floor_us_per_sensor_step_cpu": round(med(lambda r: r["cpu_floor_s"]) / steps * 1e6, 1),
        "physics_share": round(ratio, 3),  # the floor's share of the simulator's time
        "truth_share": round(med(lambda r: 1.0 - r["cpu_sim_no_truth_s"] / r["cpu_sim_s"]), 3),
        "target_rtf": SIM_TARGET_RTF,
        "target_ratio_to_floor": SIM_TARGET_FLOOR_RATIO,
        "meets_target": rtf >= SIM_TARGET_RTF or ratio >= SIM_TARGET_FLOOR_RATIO,
        "meets_target_cpu": rtf_cpu >= SIM_TARGET_RTF or ratio_cpu >= SIM_TARGET_FLOOR_RATIO,
        "outcome": results[-1]["outcome"],
    }
