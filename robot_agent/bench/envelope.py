"""``stairpilot bench envelope``: where the plan's feasibility checks and the physics agree.

A lockstep campaign over a grid of stairs — inclinations × pitches × directions
× seeds (defaults 20–45° by 5°, 150–400 mm by 50 mm, both directions, seeds
0–4, n = 4) — run twice per cell:

* **as the agent would**: the operator's path, plan checks on (a refused cell
  ends at set_stairs, at once);
* **physics only**: the same missions with the plan's refusals not enforced
  (``MissionConfig(plan_checks=False)``, robot_agent.laws.plan.plan_physics_only:
  an engineering mode of the lockstep runner that no agent, console, CLI flag or
  wire message reaches). A cell the plan accepts has no refusal to skip: its
  physics-only missions are the very missions already run (same plan, same
  seeds: deterministic), so they are not run again.

Each cell gets a verdict (:func:`verdict`), the campaign a summary against the
acceptance lines (docs/laws.md, "Feasibility"), a JSON file, a PNG heat map per
direction and a printed table. ``--jobs N`` runs the missions on N processes,
``--scheduler`` on a Dask cluster (robot_agent.bench.pool; results identical to
``--jobs 1``); beside the wall time its floor, perfect scaling of the missions'
own times.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import statistics
import time
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from robot_agent.bench.campaign import mission_summary
from robot_agent.bench.pool import add_pool_flags, executor_text, parse_jobs, parse_scheduler, run_all, scaling_floor
from robot_agent.laws.plan import plan, plan_physics_only
from robot_agent.mission.lockstep import MissionConfig
from shared.errors import UserError
from shared.messages import Direction
from shared.profiles import ProfileError, RobotProfile, load_robot, stairs_from_values

DEFAULT_INCLINES = "20-45:5"
DEFAULT_PITCHES = "150-400:50"
DEFAULT_SEEDS = "0-4"
DEFAULT_STEPS = 4
# A mission completes "with margin" when the whole robot ends at least this far past the
# last edge (ground truth). The acceptance lines use it for refusals physics would have survived.
MIN_CLEARANCE_MM = 30.0
SHOCK_GOAL_G = 1.0  # the 20 ms peak every accepted cell must stay under (docs/laws.md)
FALSE_REFUSAL_BUDGET = 0.05  # share of cells the plan may refuse although physics completes them

VERDICTS = {
    "accepted_completed": "accepted, completed",
    "accepted_failed": "accepted, FAILED in physics",
    "refused_physics_fails": "refused, physics fails or leaves < 30 mm",
    "refused_physics_completes": "refused, physics completes (≥ 30 mm)",
    "refused_unplannable": "refused, no plan to run",
}


# ---------------------------------------------------------------- the grid


def parse_values(flag: str, text: str) -> list[float]:
    """'20-45:5' (from-to:step, ends included), '30', or a comma list of either -> the values."""
    out: list[float] = []
    try:
        for part in text.split(","):
            span, _, step_txt = part.strip().partition(":")
            lo_txt, sep, hi_txt = span.partition("-")
            lo = float(lo_txt)
            hi = float(hi_txt) if sep else lo
            step = float(step_txt) if step_txt else (hi - lo if hi > lo else 1.0)
            if not (math.isfinite(lo) and math.isfinite(hi) and step > 0 and hi >= lo):
                raise ValueError
            n = int(math.floor((hi - lo) / step + 1e-9))
            out.extend(round(lo + i * step, 6) for i in range(n + 1))
    except ValueError:
        raise UserError(f"{flag} {text!r} is not allowed; expected values like 20-45:5, 30 or 30,45") from None
    return sorted(set(out))


def parse_directions(text: str) -> list[Direction]:
    names = [t.strip() for t in text.split(",") if t.strip()]
    if names == ["both"]:
        return list(Direction)
    try:
        return [Direction(n) for n in names] or list(Direction)
    except ValueError:
        raise UserError(f"--directions {text!r} is not allowed; expected ascend, descend or both") from None


@dataclasses.dataclass(frozen=True)
class Cell:
    incline_deg: float
    pitch_mm: float
    direction: Direction


def cells(inclines: Iterable[float], pitches: Iterable[float], directions: Iterable[Direction]) -> list[Cell]:
    return [Cell(t, p, d) for d in directions for t in inclines for p in pitches]


# ---------------------------------------------------------------- verdicts


def completed(summary: dict[str, Any]) -> bool:
    return summary["outcome"] == "completed" and not summary["failures"]


def verdict(accepted: bool, physics: Sequence[dict[str, Any]] | None) -> str:
    """The cell's verdict from the plan's answer and its physics missions (None: not plannable)."""
    if accepted:
        assert physics is not None
        return "accepted_completed" if all(completed(s) for s in physics) else "accepted_failed"
    if physics is None:
        return "refused_unplannable"
    clear = all(completed(s) and (s["clearance_mm"] or 0.0) >= MIN_CLEARANCE_MM for s in physics)
    return "refused_physics_completes" if clear else "refused_physics_fails"


def cell_record(cell: Cell, reasons: Sequence[str], accepted: bool,
                physics: Sequence[dict[str, Any]] | None) -> dict[str, Any]:
    rec: dict[str, Any] = {
        "incline_deg": cell.incline_deg, "pitch_mm": cell.pitch_mm, "direction": cell.direction.value,
        "plan": "accepted" if accepted else "refused", "reasons": list(reasons),
        "verdict": verdict(accepted, physics),
    }
    if physics:
        peaks = [s["peak_accel_g"] for s in physics]
        clear = [s["clearance_mm"] for s in physics if s["clearance_mm"] is not None]
        rec.update({
            "missions": len(physics),
            "completed": sum(1 for s in physics if completed(s)),
            "peak_accel_g_max": max(peaks),
            "peak_accel_g_median": round(statistics.median(peaks), 3),
            "min_clearance_mm": min(clear) if clear else None,
            "max_free_fall_mm": max(s["max_free_fall_mm"] for s in physics),
            "duration_s_median": round(statistics.median(s["duration_s"] for s in physics), 2),
            "failures": sorted({f["mode"] for s in physics for f in s["failures"]}),
            "outcomes": sorted({s["outcome"] for s in physics}),
            "not_completed": [{"seed": i, "outcome": s["outcome"], "reason": s["reason"]}
                              for i, s in enumerate(physics) if not completed(s)],
        })
    return rec


def summarise(records: Sequence[dict[str, Any]], baseline: dict[tuple, float] | None = None) -> dict[str, Any]:
    """The acceptance figures of a campaign (docs/laws.md, "Feasibility")."""
    n = len(records)
    count = {v: sum(1 for r in records if r["verdict"] == v) for v in VERDICTS}
    accepted = [r for r in records if r["plan"] == "accepted" and "peak_accel_g_max" in r]
    out: dict[str, Any] = {
        "cells": n,
        "verdicts": count,
        "accepted_cells_that_fail": count["accepted_failed"],
        "false_refusals": count["refused_physics_completes"],
        "false_refusal_share": round(count["refused_physics_completes"] / n, 4) if n else 0.0,
        "false_refusal_budget": FALSE_REFUSAL_BUDGET,
    }
    for d in Direction:
        peaks = [r["peak_accel_g_max"] for r in accepted if r["direction"] == d.value]
        out[f"peak_accel_g_max_{d.value}"] = max(peaks) if peaks else None
    out["accepted_cells_over_shock_goal"] = [
        f"{r['direction']} {r['incline_deg']:g}°/{r['pitch_mm']:g} mm: {r['peak_accel_g_max']:.2f} g"
        for r in accepted if r["peak_accel_g_max"] > SHOCK_GOAL_G]
    if baseline is not None:
        ratios = []
        for r in accepted:
            b = baseline.get((r["direction"], r["incline_deg"], r["pitch_mm"]))
            if b is not None and b > 1.5:
                ratios.append(round(b / r["peak_accel_g_max"], 2))
        out["baseline_over_1_5_g_cells"] = len(ratios)
        out["shock_reduction_min_where_baseline_over_1_5_g"] = min(ratios) if ratios else None
    out["acceptance"] = {
        "no_accepted_cell_fails": count["accepted_failed"] == 0,
        "false_refusals_within_budget": count["refused_physics_completes"] <= FALSE_REFUSAL_BUDGET * n,
        "shock_goal_on_accepted_cells": not out["accepted_cells_over_shock_goal"],
    }
    return out


# ---------------------------------------------------------------- the campaign


def _configs(robot: RobotProfile, cell: Cell, seeds: Sequence[int], steps: int, noise: str,
             mitigation: bool, checks: bool) -> list[MissionConfig]:
    stairs = stairs_from_values(cell.incline_deg, cell.pitch_mm, steps,
                                name=f"grid-{cell.incline_deg:g}-{cell.pitch_mm:g}")
    return [MissionConfig(robot, stairs, cell.direction, seed=s, noise=noise, shock_mitigation=mitigation,
                          plan_checks=checks) for s in seeds]


def run_campaign(robot: RobotProfile, grid: Sequence[Cell], seeds: Sequence[int], *, steps: int = DEFAULT_STEPS,
                 noise: str = "default", mitigation: bool = True, with_baseline: bool = False,
                 jobs: int = 1, scheduler: str | None = None) -> dict[str, Any]:
    """The campaign's result dict (see the module docstring)."""
    wall0 = time.perf_counter()
    plans = []
    for cell in grid:
        try:
            stairs = stairs_from_values(cell.incline_deg, cell.pitch_mm, steps)
        except ProfileError as exc:
            raise UserError(f"grid cell {cell.incline_deg:g}°/{cell.pitch_mm:g} mm: {exc}") from None
        pl = plan(robot, stairs, cell.direction)
        unchecked = plan_physics_only(robot, stairs, cell.direction)
        plans.append((pl, unchecked))
    # accepted cells: the agent's missions; refused ones: physics only (when a plan can be made)
    tasks: list[MissionConfig] = []
    slots: list[tuple[int, str]] = []
    for i, (cell, (pl, unchecked)) in enumerate(zip(grid, plans)):
        if pl.feasible or unchecked.feasible:
            for cfg in _configs(robot, cell, seeds, steps, noise, mitigation, checks=pl.feasible):
                tasks.append(cfg)
                slots.append((i, "physics"))
        if with_baseline and pl.feasible and mitigation:
            for cfg in _configs(robot, cell, seeds, steps, noise, False, checks=True):
                tasks.append(cfg)
                slots.append((i, "baseline"))
    executor, workers = executor_text(jobs, len(tasks), scheduler)
    campaign0 = time.perf_counter()
    results = run_all(mission_summary, tasks, jobs, label="envelope", scheduler=scheduler)
    campaign_wall = time.perf_counter() - campaign0
    physics: dict[int, list[dict[str, Any]]] = {}
    base: dict[int, list[dict[str, Any]]] = {}
    for (i, kind), res in zip(slots, results):
        (physics if kind == "physics" else base).setdefault(i, []).append(res)
    records = []
    baseline_peaks: dict[tuple, float] = {}
    for i, (cell, (pl, _unchecked)) in enumerate(zip(grid, plans)):
        rec = cell_record(cell, pl.reasons, pl.feasible, physics.get(i))
        if i in base:
            rec["baseline_peak_accel_g_max"] = max(s["peak_accel_g"] for s in base[i])
            rec["baseline_completed"] = sum(1 for s in base[i] if completed(s))
            baseline_peaks[(cell.direction.value, cell.incline_deg, cell.pitch_mm)] = rec["baseline_peak_accel_g_max"]
        records.append(rec)
    rtfs = [r["realtime_factor"] for r in results]
    return {
        "target": "envelope",
        "robot": robot.name,
        "steps": steps,
        "seeds": list(seeds),
        "noise": noise,
        "shock_mitigation": mitigation,
        "inclines_deg": sorted({c.incline_deg for c in grid}),
        "pitches_mm": sorted({c.pitch_mm for c in grid}),
        "directions": sorted({c.direction.value for c in grid}),
        "min_clearance_mm": MIN_CLEARANCE_MM,
        "missions_run": len(results),
        "summary": summarise(records, baseline_peaks if with_baseline else None),
        "cells": records,
        "jobs": None if scheduler else jobs,
        "executor": executor,
        "realtime_factor_median": round(statistics.median(rtfs), 1) if rtfs else None,
        "wall_s": round(time.perf_counter() - wall0, 1),
        # the floor: the missions' own times added up over the workers (perfect scaling)
        **scaling_floor([r["wall_s"] for r in results], workers, campaign_wall),
    }


# ---------------------------------------------------------------- table and picture

_SHORT = {
    "accepted_completed": "ok", "accepted_failed": "FAIL", "refused_physics_fails": "ref",
    "refused_physics_completes": "REF!", "refused_unplannable": "ref-",
}


def table(result: dict[str, Any]) -> str:
    """Rows θs, columns p, per direction: verdict, worst 20 ms peak (g), least clearance (mm)."""
    lines: list[str] = []
    pitches = result["pitches_mm"]
    by_key = {(r["direction"], r["incline_deg"], r["pitch_mm"]): r for r in result["cells"]}
    for d in result["directions"]:
        lines.append(f"{result['robot']} {d} (n {result['steps']}, seeds {len(result['seeds'])}): "
                     "verdict peak-g/clearance-mm  [ok accepted+completed, FAIL accepted+failed, "
                     "ref refused+physics fails, REF! refused+physics completes, ref- refused, no plan]")
        lines.append("θs \\ p  " + "".join(f"{p:>17g}" for p in pitches))
        for t in result["inclines_deg"]:
            row = f"{t:>5g}°  "
            for p in pitches:
                r = by_key.get((d, t, p))
                if r is None:
                    row += f"{'':>17}"
                    continue
                txt = _SHORT[r["verdict"]]
                if "peak_accel_g_max" in r:
                    c = r["min_clearance_mm"]
                    txt += f" {r['peak_accel_g_max']:.2f}/{'-' if c is None else f'{c:.0f}'}"
                row += f"{txt:>17}"
            lines.append(row)
        lines.append("")
    s = result["summary"]
    lines.append(f"cells {s['cells']}: " + ", ".join(f"{VERDICTS[k]} {v}" for k, v in s["verdicts"].items()))
    lines.append(f"false refusals {s['false_refusals']} ({100 * s['false_refusal_share']:.1f} %, budget "
                 f"{100 * FALSE_REFUSAL_BUDGET:.0f} %); accepted cells that fail {s['accepted_cells_that_fail']}")
    lines.append("worst peak on accepted cells: " + ", ".join(
        f"{d} {s.get(f'peak_accel_g_max_{d}')}" for d in result["directions"]) + " g")
    if s["accepted_cells_over_shock_goal"]:
        lines.append(f"over {SHOCK_GOAL_G:g} g: " + "; ".join(s["accepted_cells_over_shock_goal"]))
    if "shock_reduction_min_where_baseline_over_1_5_g" in s:
        lines.append(f"baseline over 1.5 g on {s['baseline_over_1_5_g_cells']} accepted cells; least reduction "
                     f"there {s['shock_reduction_min_where_baseline_over_1_5_g']}x")
    return "\n".join(lines)


_COLOURS = {
    "accepted_completed": "#5cb85c", "accepted_failed": "#d9322b", "refused_physics_fails": "#9e9e9e",
    "refused_physics_completes": "#f0a030", "refused_unplannable": "#dddddd",
}


def picture(result: dict[str, Any], path: Path) -> None:
    """One PNG, a heat map per direction: colour = verdict; text = worst 20 ms peak (g) and
    least clearance (mm) over the seeds, or the failure mode."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    dirs, inclines, pitches = result["directions"], result["inclines_deg"], result["pitches_mm"]
    by_key = {(r["direction"], r["incline_deg"], r["pitch_mm"]): r for r in result["cells"]}
    width = max(9.0, 0.95 * len(pitches) * len(dirs) + 1.5)
    fig, axes = plt.subplots(1, len(dirs), figsize=(width, 0.75 * len(inclines) + 2.6), squeeze=False)
    for ax, d in zip(axes[0], dirs):
        for yi, t in enumerate(inclines):
            for xi, p in enumerate(pitches):
                r = by_key.get((d, t, p))
                if r is None:
                    continue
                ax.add_patch(plt.Rectangle((xi - 0.5, yi - 0.5), 1, 1, color=_COLOURS[r["verdict"]], ec="white"))
                if "peak_accel_g_max" in r:
                    if r["failures"] and r["completed"] < r["missions"]:
                        body = "\n".join(f.replace("_", " ") for f in r["failures"][:2])
                    else:
                        c = r["min_clearance_mm"]
                        body = f"{r['peak_accel_g_max']:.2f} g\n{'—' if c is None else f'{c:.0f} mm'}"
                    if r["completed"] < r["missions"]:
                        body += f"\n{r['completed']}/{r['missions']} completed"
                    weight = "bold" if r["plan"] == "accepted" and r["peak_accel_g_max"] > SHOCK_GOAL_G else "normal"
                    ax.text(xi, yi, body, ha="center", va="center", fontsize=7, weight=weight)
        ax.set_xlim(-0.5, len(pitches) - 0.5)
        ax.set_ylim(-0.5, len(inclines) - 0.5)
        ax.set_xticks(range(len(pitches)), [f"{p:g}" for p in pitches])
        ax.set_yticks(range(len(inclines)), [f"{t:g}°" for t in inclines])
        ax.set_xlabel("pitch p (mm)")
        ax.set_ylabel("inclination θs")
        ax.set_title(f"{result['robot']}: {d}")
        ax.set_aspect("equal")
    handles = [Patch(color=_COLOURS[k], label=v) for k, v in VERDICTS.items()]
    fig.legend(handles=handles, loc="lower center", ncol=3, fontsize=8, frameon=False)
    fig.suptitle(f"plan vs physics: n = {result['steps']}, {len(result['seeds'])} seeds per cell, "
                 f"noise {result['noise']}; worst 20 ms peak / least clearance past the last edge", fontsize=9)
    fig.tight_layout(rect=(0, 0.12, 1, 0.94))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ---------------------------------------------------------------- the bench target


def add_flags(p: argparse.ArgumentParser) -> None:
    """The flags of ``stairpilot bench envelope``."""
    p.add_argument("--inclines", default="20-45:5", metavar="DEG",
                   help="inclinations, from-to:step or a list (default 20-45:5)")
    p.add_argument("--pitches", default="150-400:50", metavar="MM",
                   help="pitches, from-to:step or a list (default 150-400:50)")
    p.add_argument("--directions", default="both", metavar="ascend|descend|both", help="directions (default both)")
    p.add_argument("--steps", type=int, default=None, metavar="N", help=f"steps per flight (default {DEFAULT_STEPS})")
    p.add_argument("--seeds", default=DEFAULT_SEEDS, metavar="LIST",
                   help=f"seeds of every cell, e.g. 0-4 or 0,3,5-7 (default {DEFAULT_SEEDS})")
    p.add_argument("--noise", default="default", choices=("none", "default", "harsh"),
                   help="sensor noise preset (default: default)")
    p.add_argument("--no-shock-mitigation", action="store_true",
                   help="keep eq. (5) through the pitch-down phases (the paper's baseline)")
    p.add_argument("--baseline", action="store_true",
                   help="also run the accepted cells without shock mitigation, for the shock ratio")
    add_pool_flags(p)
    p.add_argument("--out", default=None, metavar="FILE.json",
                   help="where to write the JSON (default envelope-ROBOT.json)")
    p.add_argument("--png", default=None, metavar="FILE.png",
                   help="where to write the heat map (default: the JSON's name, .png)")


def bench_envelope(args: argparse.Namespace) -> dict[str, Any]:
    from robot_agent.bench.missions import parse_seeds

    robot = load_robot(args.robot)
    inclines = parse_values("--inclines", args.inclines)
    pitches = parse_values("--pitches", args.pitches)
    directions = parse_directions(args.directions)
    seeds = parse_seeds(args.seeds or DEFAULT_SEEDS)
    steps = DEFAULT_STEPS if args.steps is None else args.steps
    if steps < 1:
        raise UserError(f"--steps {steps} is not allowed; expected a whole number ≥ 1")
    jobs = parse_jobs(args.jobs)
    scheduler = parse_scheduler(getattr(args, "scheduler", None))
    result = run_campaign(robot, cells(inclines, pitches, directions), seeds, steps=steps, noise=args.noise,
                          mitigation=not args.no_shock_mitigation, with_baseline=args.baseline, jobs=jobs,
                          scheduler=scheduler)
    out = Path(args.out) if args.out else Path(f"envelope-{robot.name}.json")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=1) + "\n", encoding="utf-8")
    png = Path(args.png) if args.png else out.with_suffix(".png")
    picture(result, png)
    result["files"] = {"json": str(out), "png": str(png)}
    result["text"] = table(result) + f"\nwrote {out} and {png}"  # printed instead of key: value lines
    return result
