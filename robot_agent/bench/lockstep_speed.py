"""``stairpilot bench lockstep``: a long lockstep mission's real-time factor beside its floor.

The mission: an ascent of the ``--stairs`` flight lengthened to LOCKSTEP_STEPS steps
(paper-30-200: 62 s), one seed per run, simulator and agent core stepping in turn in
one thread (robot_agent.mission.lockstep). Each run first records the mission (every
tick's frame, operator inputs, time and command, and what the physics was given),
then times four variants, one after the other in an order that rotates from run to
run:

* ``mission``: ``run_mission`` itself (the figure);
* ``core``: a fresh AgentCore replaying the recorded ticks with their exact stamps;
* ``sim``: a fresh Simulator stepped with the recorded commands (it reproduces the
  recorded frames: checked);
* ``physics``: the bare physics of the same bodies (World.replay of the recorded belt
  speeds and servo rates; bench sim's floor).

The floor is ``core`` + ``physics``: what a lockstep tick cannot do without. The
shares say where the mission's time goes: the simulator, the core, and the runner's
glue (the rest).
"""

from __future__ import annotations

import dataclasses
import statistics
import time
from typing import Any

LOCKSTEP_TARGET_RTF = 50.0  # issue 15: ≥ 50x real time on one core
LOCKSTEP_STEPS = 10  # 30°/200 mm with 10 steps: a 62 s ascent, the shortest past 60 s
VARIANTS = ("mission", "core", "sim", "physics")


def _timed(fn: Any) -> tuple[float, float]:
    w0, c0 = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - w0, time.process_time() - c0


def one_run(robot: Any, stairs: Any, seed: int, noise: str, rotation: int) -> dict[str, Any]:
    from robot_agent.core.agent_core import AgentCore
    from robot_agent.drivers.sim import Simulator
    from robot_agent.mission.lockstep import ROBOT_ID, MissionConfig, initial_heading_error, run_mission
    from shared.messages import Direction

    cfg = MissionConfig(robot, stairs, Direction.ASCEND, seed=seed, noise=noise)
    ticks: list[tuple[Any, Any, float]] = []
    commands: list[Any] = []

    def tap(frame: Any, inputs: Any, t: float, cmd: Any) -> None:
        ticks.append((frame, inputs, t))
        commands.append(cmd)

    recorded = run_mission(cfg, tap=tap)
    steps = commands[:-1]  # the last command is never stepped: the mission ended on its tick

    def fresh_sim() -> Any:
        sim = Simulator(robot, stairs, seed=seed, noise=noise)
        sim.reset(seed, placement="ascend", heading_error_rad=initial_heading_error(seed, noise),
                  flipper_rad=robot.controller.folded_start)
        return sim

    recorder = fresh_sim()
    inputs = []
    for cmd in steps:
        recorder.step(cmd)
        inputs.append(recorder.physics_inputs)
    result: dict[str, Any] = {}
    spent: dict[str, tuple[float, float]] = {}
    for k in range(len(VARIANTS)):
        name = VARIANTS[(k + rotation) % len(VARIANTS)]
        if name == "mission":
            spent[name] = _timed(lambda: result.setdefault("r", run_mission(cfg)))
        elif name == "core":
            core = AgentCore(robot, robot_id=ROBOT_ID)
            step_core = core.step

            def replay_core() -> None:
                for frame, operator, t in ticks:
                    step_core(frame, operator, t)

            spent[name] = _timed(replay_core)
        elif name == "sim":
            sim = fresh_sim()
            step_sim = sim.step
            last: list[Any] = [None]

            def replay_sim() -> None:
                for cmd in steps:
                    last[0] = step_sim(cmd)

            spent[name] = _timed(replay_sim)
            result["sim_matches"] = last[0] == ticks[-1][0]
        else:
            bare = fresh_sim()
            spent[name] = _timed(lambda: bare.world.replay(inputs, bare.physics_steps, bare.physics_dt))
    r = result["r"]
    return {"seed": seed, "outcome": r.outcome, "sim_s": r.duration_s, "ticks": len(ticks),
            "same_as_recorded": r.as_dict() | {"realtime_factor": 0} == recorded.as_dict() | {"realtime_factor": 0},
            "sim_matches": result["sim_matches"],
            **{f"wall_{n}_s": spent[n][0] for n in VARIANTS}, **{f"cpu_{n}_s": spent[n][1] for n in VARIANTS}}


def bench_lockstep(robot: Any, base_stairs: Any, runs: int, min_duration_s: float, noise: str) -> dict[str, Any]:
    from shared.errors import UserError

    steps = max(base_stairs.steps, LOCKSTEP_STEPS)
    stairs = dataclasses.replace(base_stairs, steps=steps, name=f"{base_stairs.name}, {steps} steps")
    results = [one_run(robot, stairs, seed, noise, seed) for seed in range(runs)]
    short = [r["sim_s"] for r in results if r["sim_s"] < min_duration_s]
    if short:
        raise UserError(f"the lockstep mission on {stairs.name} lasted {min(short):.1f} s, under --duration "
                        f"{min_duration_s:g} s; pick longer stairs with --stairs")

    def med(f: Any) -> float:
        return statistics.median(f(r) for r in results)

    rtf_runs = [round(r["sim_s"] / r["wall_mission_s"], 1) for r in results]
    rtf = statistics.median(rtf_runs)
    per_tick = {n: med(lambda r, n=n: r[f"cpu_{n}_s"] / r["ticks"]) * 1e6 for n in VARIANTS}
    floor = med(lambda r: r["sim_s"] / (r["wall_core_s"] + r["wall_physics_s"]))
    rate = robot.supervisor.control_rate
    return {
        "target": "lockstep",
        "robot": robot.name,
        "stairs": stairs.name,
        "direction": "ascend",
        "runs": runs,
        "outcomes": sorted({r["outcome"] for r in results}),
        "sim_seconds_median": round(med(lambda r: r["sim_s"]), 2),
        "ticks_per_sim_second": rate,
        "threads": 1,  # the simulator and the agent core step in turn in this one thread
        "rtf_median": round(rtf, 1),
        "rtf_cpu_median": round(med(lambda r: r["sim_s"] / r["cpu_mission_s"]), 1),
        "rtf_runs": rtf_runs,
        "us_per_tick": round(1e6 / (rtf * rate), 1),
        "floor_rtf_median": round(floor, 1),  # core replay (exact stamps) + bare physics
        "ratio_to_floor": round(med(lambda r: (r["wall_core_s"] + r["wall_physics_s"]) / r["wall_mission_s"]), 3),
        "cpu_us_per_tick": {n: round(v, 1) for n, v in per_tick.items()},
        "shares": {  # of the mission's time (CPU): the simulator, the core, the runner's glue
            "sim": round(med(lambda r: r["cpu_sim_s"] / r["cpu_mission_s"]), 3),
            "core": round(med(lambda r: r["cpu_core_s"] / r["cpu_mission_s"]), 3),
            "glue": round(med(lambda r: 1.0 - (r["cpu_sim_s"] + r["cpu_core_s"]) / r["cpu_mission_s"]), 3),
        },
        "replays_match": all(r["sim_matches"] and r["same_as_recorded"] for r in results),
        "target_rtf": LOCKSTEP_TARGET_RTF,
        "meets_target": rtf >= LOCKSTEP_TARGET_RTF,
    }
