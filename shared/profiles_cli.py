"""``stairpilot profiles``: what robot and stair profiles there are, and what is in one."""

from __future__ import annotations

import argparse
import dataclasses
import math

from shared import profiles
from shared.units import TO_SI


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--robot", help="show this robot profile (name or path)")
    p.add_argument("--stairs", help="show this stair profile (name or path)")


def _show(obj: object, indent: str = "") -> list[str]:
    out: list[str] = []
    for f in dataclasses.fields(obj):  # type: ignore[arg-type]
        v = getattr(obj, f.name)
        unit = f.metadata.get("unit")
        if dataclasses.is_dataclass(v):
            out.append(f"{indent}[{f.name}]")
            out += _show(v, indent + "  ")
        elif isinstance(v, tuple):
            for i, item in enumerate(v):
                out.append(f"{indent}{f.name}[{i}]:")
                out += _show(item, indent + "  ")
        elif unit and isinstance(v, float):
            shown = v / TO_SI[unit]
            suffix = "" if unit in ("1", "count") else f" {unit.replace('_', '/')}"
            out.append(f"{indent}{f.name:<24} {shown:g}{suffix}")
        else:
            out.append(f"{indent}{f.name:<24} {v}")
    return out


def run(args: argparse.Namespace) -> int:
    if args.robot:
        print("\n".join(_show(profiles.load_robot(args.robot))))
    if args.stairs:
        print("\n".join(_show(profiles.load_stairs(args.stairs))))
    if not args.robot and not args.stairs:
        print("robots: " + ", ".join(profiles.available("robots")))
        print("stairs: " + ", ".join(profiles.available("stairs")))
        print(f"(in {profiles.profiles_root()})")
    return 0
