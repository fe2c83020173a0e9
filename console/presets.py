"""The stair profiles the form can be filled from (profiles/stairs/), as the form's texts (pure once loaded).

A preset only fills the fields: nothing is sent until [s], and the agent checks
the values as it checks typed ones. Editing a field afterwards makes the form
free values again (:func:`matching`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from shared.profiles import StairProfile, available, load_stairs


@dataclass(frozen=True)
class Preset:
    name: str
    incline_deg: float
    pitch_mm: float
    steps: int

    @classmethod
    def of(cls, name: str, stairs: StairProfile) -> Preset:
        return cls(name, math.degrees(stairs.incline), stairs.pitch * 1000.0, stairs.steps)

    def texts(self) -> dict[str, str]:
        """The form's field texts (degrees, millimetres, a count), as ``--stairs`` fills them."""
        return {"incline": f"{self.incline_deg:.4g}", "pitch": f"{self.pitch_mm:.4g}", "steps": str(self.steps)}

    @property
    def label(self) -> str:
        """``paper-30-200 · 30°, 200 mm, 4 steps``"""
        return f"{self.name} · {self.incline_deg:g}°, {self.pitch_mm:g} mm, {self.steps} steps"


def stair_presets() -> list[Preset]:
    """Every stair profile shipped (shared.profiles.available("stairs")), by name."""
    return [Preset.of(name, load_stairs(name)) for name in available("stairs")]


def matching(presets: list[Preset], texts: dict[str, str]) -> Preset | None:
    """The preset whose values the fields hold (as numbers: "30.0" is 30), or None."""
    try:
        values = float(texts["incline"]), float(texts["pitch"]), int(texts["steps"].strip())
    except (KeyError, ValueError):
        return None
    for p in presets:
        if (math.isclose(values[0], p.incline_deg, abs_tol=1e-6) and math.isclose(values[1], p.pitch_mm, abs_tol=1e-6)
                and values[2] == p.steps):
            return p
    return None
