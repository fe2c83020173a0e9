"""``stairpilot bench recovery``: abort anywhere on the flight, then continue or retreat.

For each of the paper's conditions and both directions, one reference mission
(seed 0, no fault) gives the times of the moving phases; mission k of the sweep
(seed k) is aborted at a time drawn from its own seeded generator inside phase
k mod (number of moving phases), away from the phase's ends by 5 % of its
length, so the aborts are spread over every moving phase. Each aborted mission
is run twice in lockstep with the scripted operator's recovery
(``after_hold``): **continue** succeeds when the climb completes with no
ground-truth failure; **retreat** when the robot ends completed, level (|θp| ≤
e_p, truth) and wholly on the landing it started from, with no failure.
The acceptance is ≥ 19 of 20 per condition, direction and mode
(docs/autonomy.md, "Continue or retreat").

The missions are a campaign (robot_agent.bench.pool over
robot_agent.bench.campaign.mission_summary): the reference missions first, then
every aborted one, on ``--jobs`` processes or a Dask ``--scheduler``, with the
same results as in one process; beside the wall time its floor, perfect scaling
of the missions' own times.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from robot_agent.bench.campaign import mission_summary
from robot_agent.bench.pool import executor_text, run_all, scaling_floor
from robot_agent.mission.lockstep import AbortAt, MissionConfig
from shared.messages import ArmMode, Direction, Phase
from shared.profiles import RobotProfile

MOVING = {
    Direction.ASCEND: (Phase.PITCH_UP_ASCEND, Phase.NORMAL_CLIMBING_UP, Phase.PITCH_DOWN_ASCEND),
    Direction.DESCEND: (Phase.DESCEND_READY, Phase.PITCH_UP_DESCEND, Phase.NORMAL_CLIMBING_DOWN,
                        Phase.PITCH_DOWN_DESCEND),
}
EDGE_SHARE = 0.05  # aborts keep this share of a phase's length away from its ends
MODES = (ArmMode.CONTINUE, ArmMode.RETREAT)
ACCEPT_SHARE = 0.95  # ≥ 19 of 20 per condition, direction and mode


def phase_spans(result: dict[str, Any]) -> dict[str, tuple[float, float]]:
    """(start, end) s of every phase of a mission (its summary), from its phase list."""
    out: dict[str, tuple[float, float]] = {}
    ps = result["phases"]
    for here, nxt in zip(ps, ps[1:] + [{"phase": "", "t_s": result["duration_s"]}]):
        out.setdefault(here["phase"], (here["t_s"], nxt["t_s"]))
    return out


def abort_times(reference: dict[str, Any], direction: Direction, seeds: list[int], salt: int) -> list[tuple[str, float]]:
    """(phase aimed at, abort time s) for each seed: phase k mod n, a seeded time inside it."""
    spans = phase_spans(reference)
    moving = [p for p in MOVING[direction] if p.value in spans]
    out = []
    for k, seed in enumerate(seeds):
        phase = moving[k % len(moving)]
        a, b = spans[phase.value]
        u = float(np.random.default_rng((seed, salt, 0x5EC)).uniform(EDGE_SHARE, 1.0 - EDGE_SHARE))
        out.append((phase.value, round(a + u * (b - a), 3)))
    return out


def succeeded(result: dict[str, Any], mode: ArmMode) -> bool:
    after = result.get("after_hold") or {}
    return result["outcome"] == "completed" and not result["failures"] and bool(after.get("reached"))


def run(robot: RobotProfile, conditions: list[tuple[str, Direction]], seeds: list[int], noise: str = "default",
        load_stairs: Any = None, *, jobs: int = 1, scheduler: str | None = None) -> dict[str, Any]:
    """The sweep; returns the table rows, every mission that did not succeed, and the text table."""
    from shared.profiles import load_stairs as _load

    load = load_stairs or _load
    wall0 = time.perf_counter()
    flights = [load(name) for name, _direction in conditions]
    refs = run_all(mission_summary, [MissionConfig(robot, stairs, direction, seed=0, noise=noise)
                                     for stairs, (_name, direction) in zip(flights, conditions)],
                   jobs, label="recovery references", scheduler=scheduler)
    plan: list[tuple[int, ArmMode, int, float]] = []  # (condition, mode, seed, abort time)
    configs: list[MissionConfig] = []
    for ci, ((_name, direction), stairs, ref) in enumerate(zip(conditions, flights, refs)):
        times = abort_times(ref, direction, seeds, salt=ci * 2 + (direction is Direction.DESCEND))
        for mode in MODES:
            for seed, (_aimed, t_abort) in zip(seeds, times):
                plan.append((ci, mode, seed, t_abort))
                configs.append(MissionConfig(robot, stairs, direction, seed=seed, noise=noise,
                                             faults=(AbortAt(t_abort),), after_hold=mode))
    executor, workers = executor_text(jobs, len(configs), scheduler)
    campaign0 = time.perf_counter()
    results = run_all(mission_summary, configs, jobs, label="recovery", scheduler=scheduler)
    campaign_wall = time.perf_counter() - campaign0
    rows: list[dict[str, Any]] = [{"stairs": name, "direction": direction.value, "missions": len(seeds),
                                   "held_in": {}, **{m.value: 0 for m in MODES}} for name, direction in conditions]
    misses: list[dict[str, Any]] = []
    for (ci, mode, seed, t_abort), r in zip(plan, results):
        row = rows[ci]
        held = r["holds"][0]["phase"] if r.get("holds") else "none"
        if mode is MODES[0]:
            row["held_in"][held] = row["held_in"].get(held, 0) + 1
        if succeeded(r, mode):
            row[mode.value] += 1
        else:
            after = r.get("after_hold") or {}
            misses.append({"stairs": row["stairs"], "direction": row["direction"], "mode": mode.value, "seed": seed,
                           "abort_t_s": t_abort, "held_in": held, "outcome": r["outcome"],
                           "reason": r["reason"][:300], "final_place": after.get("final_place"),
                           "level": after.get("level"), "failures": [f["mode"] for f in r["failures"]]})
    return {
        "target": "recovery",
        "robot": robot.name,
        "seeds": f"{seeds[0]}-{seeds[-1]}" if seeds == list(range(seeds[0], seeds[-1] + 1)) else seeds,
        "noise": noise,
        "rows": rows,
        "misses": misses,
        "acceptance": all(r[m.value] >= math.ceil(ACCEPT_SHARE * r["missions"]) for r in rows for m in MODES),
        "wall_s": round(time.perf_counter() - wall0, 1),
        "executor": executor,
        # the floor of the aborted missions' campaign: their own times added up over the workers
        **scaling_floor([r["wall_s"] for r in results], workers, campaign_wall),
        "table": table(rows),
    }


def table(rows: list[dict[str, Any]]) -> list[str]:
    """The sweep as text lines (what ``stairpilot bench recovery`` prints)."""
    head = f"{'stairs':<14}{'direction':<10}{'continue':>10}{'retreat':>10}   aborts held in"
    lines = [head, "-" * len(head)]
    for r in rows:
        n = r["missions"]
        held = ", ".join(f"{p} {c}" for p, c in r["held_in"].items())
        lines.append(f"{r['stairs']:<14}{r['direction']:<10}{r['continue']:>7}/{n:<2}{r['retreat']:>7}/{n:<2}   {held}")
    return lines
