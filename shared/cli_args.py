"""Parsing of the values a person types on the command line: one clear line when wrong.

Shared by the subcommands that take numbers and stairs (mission, plan, sim);
light on imports so that parsing never pulls in the estimator or rerun.
"""

from __future__ import annotations

import argparse
import math

from shared import profiles
from shared.errors import UserError


def number(option: str, raw: str, unit: str) -> float:
    try:
        value = float(raw)
    except ValueError:
        raise UserError(f"{option} must be a number of {unit}, got {raw!r}") from None
    if not math.isfinite(value):
        raise UserError(f"{option} must be a finite number of {unit}, got {raw!r}")
    return value


def whole(option: str, raw: str, lo: int | None = None) -> int:
    try:
        value = int(raw)
    except ValueError:
        raise UserError(f"{option} must be a whole number, got {raw!r}") from None
    if lo is not None and value < lo:
        raise UserError(f"{option} must be a whole number ≥ {lo}, got {raw!r}")
    return value


def seed(raw: str) -> int:
    """--seed: a whole number ≥ 0 (one message whatever was wrong with it)."""
    try:
        value = int(raw)
    except ValueError:
        value = -1
    if value < 0:
        raise UserError(f"--seed must be a whole number ≥ 0, got {raw!r}")
    return value


def stairs_from_args(args: argparse.Namespace) -> profiles.StairProfile:
    """--stairs NAME|PATH, or all of --incline/--pitch/--steps (checked against the field ranges)."""
    typed = [name for name in ("incline", "pitch", "steps") if getattr(args, name) is not None]
    if args.stairs and typed:
        raise UserError("give either --stairs or --incline/--pitch/--steps, not both")
    if args.stairs:
        return profiles.load_stairs(args.stairs)
    if len(typed) != 3:
        missing = ", ".join(f"--{n}" for n in ("incline", "pitch", "steps") if n not in typed)
        raise UserError(f"give --stairs NAME, or all of --incline, --pitch and --steps (missing: {missing})")
    return profiles.stairs_from_values(
        number("--incline", args.incline, "degrees"),
        number("--pitch", args.pitch, "millimetres"),
        whole("--steps", args.steps),
    )
