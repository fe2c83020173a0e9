"""``stairpilot bench missions``: the acceptance sweep, as a campaign (robot_agent.bench.pool
over robot_agent.bench.campaign.mission_summary).

The paper's three stair conditions x ascend/descend x ``--seeds``, one lockstep
mission each, run on ``--jobs`` worker processes (default: every core) or on a
Dask cluster (``--scheduler``); per condition the completed count and the shock
figures (peak 20 ms acceleration, free fall), durations and clearance. The table
is the same wherever the missions ran (each is deterministic from its seed).

Beside the campaign's wall time, its floor measured in the same run: the missions'
own times added up (what one core would take) divided by the workers — perfect
scaling; ``parallel_efficiency`` is that floor over the wall time.
"""

from __future__ import annotations

import argparse
import statistics
import time
from typing import Any

from robot_agent.bench.pool import add_pool_flags
from shared.errors import UserError

PAPER_CONDITIONS = ("paper-30-200", "paper-30-300", "paper-45-200")  # the paper's §6.2 stairs, n = 4
DEFAULT_SEEDS = "0-19"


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


def add_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("--seeds", default=DEFAULT_SEEDS, metavar="LIST",
                   help="seeds of every condition, e.g. 0-19, 3 or 0,2,5-7 (default 0-19: 120 missions)")
    p.add_argument("--noise", default="default", choices=("none", "default", "harsh"),
                   help="sensor noise preset and start-heading spread (default: default)")
    p.add_argument("--no-shock-mitigation", action="store_true",
                   help="keep eq. (5) through the pitch-down phases (the paper's baseline)")
    add_pool_flags(p)
    p.add_argument("--per-mission", action="store_true",
                   help="add every mission's own result (in table order) to the output")


def _stats(values: list[float]) -> dict[str, float]:
    return {"median": round(statistics.median(values), 3), "max": round(max(values), 3)}


def bench_missions(args: argparse.Namespace) -> dict[str, Any]:
    """The acceptance sweep: every paper condition x both directions x the seeds, in lockstep."""
    from robot_agent.bench.campaign import mission_summary
    from robot_agent.bench.pool import executor_text, parse_jobs, parse_scheduler, run_all, scaling_floor
    from robot_agent.mission.lockstep import MissionConfig
    from shared.messages import Direction
    from shared.profiles import load_robot, load_stairs

    robot = load_robot(args.robot)
    seeds = parse_seeds(args.seeds)
    jobs = parse_jobs(args.jobs)
    scheduler = parse_scheduler(args.scheduler)
    mitigation = not args.no_shock_mitigation
    groups = [(name, direction) for name in PAPER_CONDITIONS for direction in Direction]
    configs = [MissionConfig(robot, load_stairs(name), direction, seed=seed, noise=args.noise,
                             shock_mitigation=mitigation)
               for name, direction in groups for seed in seeds]
    executor, workers = executor_text(jobs, len(configs), scheduler)
    wall0 = time.perf_counter()
    summaries = run_all(mission_summary, configs, jobs, label="bench missions", scheduler=scheduler)
    wall = time.perf_counter() - wall0
    rows = [{"stairs": cfg.stairs.name, "direction": cfg.direction.value, "seed": cfg.seed, **summary}
            for cfg, summary in zip(configs, summaries)]
    conditions: list[dict[str, Any]] = []
    not_completed: list[dict[str, Any]] = []
    per = len(seeds)
    for k in range(0, len(rows), per):
        group = rows[k:k + per]
        for r in group:
            if r["outcome"] != "completed" or r["failures"]:
                not_completed.append({"stairs": r["stairs"], "direction": r["direction"], "seed": r["seed"],
                                      "outcome": r["outcome"], "reason": r["reason"]})
        clearances = [r["clearance_mm"] for r in group if r["clearance_mm"] is not None]
        conditions.append({
            "stairs": group[0]["stairs"], "direction": group[0]["direction"], "missions": len(group),
            "completed": sum(1 for r in group if r["outcome"] == "completed" and not r["failures"]),
            "excessive_shock": sum(1 for r in group if any(f["mode"] == "excessive_shock" for f in r["failures"])),
            "peak_accel_g": _stats([r["peak_accel_g"] for r in group]),
            "max_free_fall_mm": _stats([r["max_free_fall_mm"] for r in group]),
            "duration_s": _stats([r["duration_s"] for r in group]),
            "clearance_mm_min": min(clearances) if clearances else None,  # truth: outline past the last edge
            # the agent's own detections (robot_agent.estimation.progress): missions with any
            "slip_detected": sum(1 for r in group if any(d["kind"] == "slipping" for d in r["detections"])),
            "mismatch_detected": sum(1 for r in group
                                     if any(d["kind"] == "stairs_mismatch" for d in r["detections"])),
        })
    rtfs = [r["realtime_factor"] for r in rows]
    out: dict[str, Any] = {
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
        "cpu_realtime_factor_median": round(statistics.median(r["cpu_realtime_factor"] for r in rows), 1),
        "realtime_factor_min": round(min(rtfs), 1),
        "wall_s": round(wall, 1),
        "executor": executor,
        "jobs": None if scheduler else jobs,
        # the floor: the missions' own times added up over the workers (perfect scaling)
        **scaling_floor([r["wall_s"] for r in rows], workers, wall),
    }
    if args.per_mission:
        out["per_mission"] = rows
    return out
