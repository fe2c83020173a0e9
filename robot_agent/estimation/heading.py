"""Heading error ϕ from roll and the known stair inclination (paper eq. 8).

ϕ is the angle between body x and the stairs' fall line, positive = yawed
left (geometry.md). On the slope, body y = −sin ϕ·u + cos ϕ·v with u the
uphill fall line (rising at θs) and v the level direction across the flight,
so sin θR = y_b·up = −sin ϕ sin θs. The paper's eq. (8), ϕ = arcsin(sin θR /
sin θs), has the opposite sign because its eq. (7) axes differ; ours is
ϕ = −arcsin(sin θR / sin θs).

Observable only with the body lying on the stair slope: there the tilt of body
z from the vertical equals θs whatever the heading (sin²θp + sin²θR =
sin²θs), which is the test used here; on a floor (tilt ≈ 0) roll says nothing
about heading. Pitch must be positive (facing up or backing down the flight).
"""

from __future__ import annotations

import math


def body_tilt(pitch: float, roll: float) -> float:
    """Angle (rad) of body z from the vertical: asin(√(sin²θp + sin²θR))."""
    s2 = math.sin(pitch) ** 2 + math.sin(roll) ** 2
    return math.asin(min(1.0, math.sqrt(s2)))


def heading_error(
    pitch: float, roll: float, theta_s: float, tolerance_rad: float
) -> float | None:
    """ϕ (rad, + = yawed left) from pitch θp, roll θR and stair inclination θs
    (rad), or None where it is not observable: θs unset (≤ 0), pitch not
    positive, or the body tilt more than tolerance_rad away from θs."""
    if theta_s <= 0.0 or pitch <= 0.0:
        return None
    if abs(body_tilt(pitch, roll) - theta_s) > tolerance_rad:
        return None
    ratio = math.sin(roll) / math.sin(theta_s)
    return -math.asin(max(-1.0, min(1.0, ratio)))  # eq. (8), our sign convention
