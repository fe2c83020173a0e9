"""On the flight: the heading error relative to the stairs, and why turning there is dangerous (pure).

The agent reports the heading error ϕ (eq. 8, from roll and θs) whenever the
body lies on the slope of the stairs it was given (telemetry
``heading_error_rad``; robot_agent.estimation.heading). The console shows the
figure whenever there is one, in every phase, manual included; when there is
none it says why instead of guessing: level (no flight to measure against),
no stairs given to the robot, or a tilt that is not the stairs' θs.

A turn on the flight swings the robot off the fall line: beyond the robot's
``failures.heading_limit`` (Kenaf 20°) it is the paper's direction failure,
and the robot may slide sideways or tip. A manual turn commanded on the slope
gets a loud warning (:func:`turn_warning`).
"""

from __future__ import annotations

import math

from console import format as fmt
from robot_agent.estimation.heading import body_tilt
from shared.messages import Telemetry

WARN_SHARE = 0.5  # |ϕ| from this share of the failure limit: yellow
DANGER_SHARE = 0.75  # and from this share: red, with ⚠


def on_slope(t: Telemetry, level_tolerance_rad: float) -> bool:
    """The robot is not level: on the flight, or on its edge (the agent's heading, or the tilt)."""
    return t.heading_error_rad is not None or body_tilt(t.pitch_rad, t.roll_rad) > level_tolerance_rad


def heading_style(heading_rad: float, limit_rad: float) -> str:
    share = abs(heading_rad) / limit_rad
    return "bold white on red" if share >= DANGER_SHARE else "bold yellow" if share >= WARN_SHARE else "bold cyan"


def heading_text(t: Telemetry, stairs_incline_rad: float | None, level_tolerance_rad: float,
                 limit_rad: float, compact: bool = False) -> tuple[str, str]:
    """(text, style) of the heading error line's value (``compact``: at most 26 cells)."""
    phi = t.heading_error_rad
    limit = f"±{math.degrees(limit_rad):.0f}°"
    if phi is not None:
        mark = "⚠ " if abs(phi) >= DANGER_SHARE * limit_rad else ""
        words = f"(fails {limit})" if compact else f"to the fall line (fails at {limit})"
        return f"{mark}{fmt.deg(phi)} {words}", heading_style(phi, limit_rad)
    if not on_slope(t, level_tolerance_rad):
        return ("— level" if compact else "— level: no flight to measure against"), "dim"
    if stairs_incline_rad is None:
        return ("— no stairs sent [s]" if compact else "— not reported: the robot has no stairs [s]"), "yellow"
    tilt, theta = fmt.deg(body_tilt(t.pitch_rad, t.roll_rad), signed=False), fmt.deg(stairs_incline_rad, signed=False)
    return (f"— tilt {tilt} ≠ θs {theta}" if compact else f"— not measurable: tilt {tilt} is not θs {theta}"), "yellow"


def turn_warning(t: Telemetry, level_tolerance_rad: float, limit_rad: float) -> str:
    """The warning for a manual turn commanded now, or "" when the robot is level."""
    if not on_slope(t, level_tolerance_rad):
        return ""
    phi = t.heading_error_rad
    now = f"heading error {fmt.deg(phi)}" if phi is not None else "heading error not measurable"
    return (f"⚠ TURNING ON THE SLOPE: {now}, a direction failure at ±{math.degrees(limit_rad):.0f}°; "
            "the robot may slide sideways or tip. Square up to the fall line.")
