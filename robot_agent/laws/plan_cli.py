"""``stairpilot plan``: check stairs against a robot and show the plan (degrees/mm, or JSON in SI).

Exit 0 when feasible, 2 when refused (the reasons are printed) or on bad input.
"""

from __future__ import annotations

import argparse
import math

import msgspec

from robot_agent.laws.plan import Plan, plan
from shared import profiles
from shared.cli_args import number, stairs_from_args, whole
from shared.errors import UserError
from shared.messages import Direction

# (label, attribute, kind, equation); kind: "deg", "mm", "s", "1"
_COMMON = (
    ("taper angle Δf", "delta_f", "deg", "1, exact"),
    ("taper angle Δr", "delta_r", "deg", "1, exact"),
    ("C_L (flippers in line)", "c_l", "mm", ""),
    ("C_H (flippers in line)", "c_h", "mm", ""),
    ("track speed", "speed", "mm/s", ""),
    ("normal climbing front flipper", "normal_front", "deg", "5"),
    ("normal climbing rear flipper", "normal_rear", "deg", "5"),
)
_ASCEND = (
    ("pitch-up → normal at pitch ≥", "pitch_up_exit_pitch", "deg", "9"),
    ("free-fall margin h", "h", "mm", "10"),
    ("top edge behind body origin d0", "edge_offset", "mm", "11"),
    ("pitch-down front flipper", "pitch_down_front", "deg", "10*"),
    ("pitch after tipping forward θp0", "fall_pitch", "deg", "13"),
    ("pitch-down rear flipper", "pitch_down_rear", "deg", "12*"),
    ("travel until CoG over top edge D*", "cog_over_edge_travel", "mm", "14–15*"),
    ("entry offset (eq. 9 fires early)", "normal_entry_offset", "mm", ""),
    ("switch lead h / sin θs", "switch_lead", "mm", ""),
    ("switch to pitch-down at D ≥", "switch_distance", "mm", "14*"),
    ("front flipper swing time", "front_swing_time", "s", ""),
)
_DESCEND = (
    ("descend-ready rear flipper θde", "ready_rear", "deg", "17"),
    ("expected descend-ready tilt", "ready_pitch", "deg", ""),
    ("ready → pitch-up at pitch ≥", "ready_level_pitch", "deg", "20"),
    ("PI gain K_p", "k_p", "1", "18"),
    ("PI gain K_I (1/s)", "k_i", "1", "18"),
    ("pitch-up → normal: front flipper >", "normal_entry_front", "deg", "24–25"),
    ("pitch-up → normal: pitch >", "normal_entry_pitch", "deg", "26"),
    ("critical pitch", "critical_pitch", "deg", "28"),
    ("normal → pitch-down at pitch <", "pitch_down_pitch", "deg", "29"),
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--robot", default="kenaf", help="robot profile name or path (default: kenaf)")
    p.add_argument("--stairs", help="stair profile name or path (or give --incline, --pitch, --steps)")
    p.add_argument("--incline", metavar="DEG", help="stair inclination θs in degrees")
    p.add_argument("--pitch", metavar="MM", help="distance between step edges p in millimetres")
    p.add_argument("--steps", metavar="N", help="number of steps n")
    p.add_argument("--direction", default="ascend", help="ascend (default) or descend")
    p.add_argument("--json", action="store_true", help="print the plan preview as JSON (SI units)")


def _direction(raw: str) -> Direction:
    try:
        return Direction(raw)
    except ValueError:
        raise UserError(f"--direction must be ascend or descend, got {raw!r}") from None


def _show(value: float | None, kind: str) -> str:
    if value is None:
        return "not applicable"
    if kind == "deg":
        return f"{math.degrees(value):8.1f} °"
    if kind in ("mm", "mm/s"):
        return f"{value * 1000.0:8.0f} {kind}"
    if kind == "s":
        return f"{value:8.2f} s"
    return f"{value:8.3g}"


def format_plan(result: Plan, robot_name: str, stairs_name: str) -> str:
    """The plan as text for a person: degrees and millimetres, with equation numbers."""
    head = (
        f"{robot_name} {result.direction.value} on {stairs_name}: θs {math.degrees(result.incline):.1f}°, "
        f"p {result.pitch * 1000.0:.0f} mm, n {result.steps}"
    )
    if not result.feasible:
        return "\n".join([head, "REFUSED:"] + [f"  - {r}" for r in result.reasons])
    lines = [head, "feasible.", ""]
    rows = list(_COMMON)
    part = result.ascend if result.ascend is not None else result.descend
    rows_part = _ASCEND if result.ascend is not None else _DESCEND
    for label, attr, kind, eq in rows:
        lines.append(f"  {label:<38} {_show(getattr(result, attr), kind):>16}  {('eq. ' + eq) if eq else ''}")
    for label, attr, kind, eq in rows_part:
        lines.append(f"  {label:<38} {_show(getattr(part, attr), kind):>16}  {('eq. ' + eq) if eq else ''}")
    lines.append("")
    lines.append("  * re-derived from the paper's intent: see docs/laws.md")
    lines += [f"  note: {n}" for n in result.notes]
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    direction = _direction(args.direction)
    robot = profiles.load_robot(args.robot)
    stairs = stairs_from_args(args)
    result = plan(robot, stairs, direction)
    if args.json:
        print(msgspec.json.encode(result.preview()).decode())
    else:
        print(format_plan(result, robot.name, stairs.name))
    return 0 if result.feasible else 2
