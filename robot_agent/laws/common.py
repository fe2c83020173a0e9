"""The paper's control laws shared by both directions: eqs. (2)–(9), plus the
track-speed mapping and the flipper reference limits.

Pure functions, SI units (rad, m, s). Frames and signs: docs/conventions.md;
the phase → law table: docs/laws.md. Eq. (1), the flipper taper angles Δf, Δr,
is :func:`shared.robot_geometry.taper_angles` (exact arcsin form). Ascend-only
laws (10)–(15) are in :mod:`robot_agent.laws.ascend`, descend-only laws
(16)–(29) in :mod:`robot_agent.laws.descend`.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from shared.profiles import FlipperLimits


class FlipperRefs(NamedTuple):
    """Flipper joint references (rad): 0 = straight out, + = rotated up."""

    front: float
    rear: float


class TrackSpeeds(NamedTuple):
    """Main track belt speeds (m/s), + = forward."""

    left: float
    right: float


# ---------------------------------------------------------------- pitch-up ascend / pitch-down descend


def grouser_equivalent_friction(theta_f: float, theta_p: float, delta_f: float, mu: float) -> float:
    """Equivalent friction φ_A (dimensionless) at a step edge hooked by the front flipper's grousers.

    θf, θp, Δf in rad; μ the grouser–stair friction coefficient. Infinite (the
    grousers hook) when the denominator vanishes, which eq. (3) arranges.
    """
    a = theta_f + theta_p - delta_f  # world rise of the front lower belt
    den = math.cos(a) - mu * math.sin(a)
    num = math.sin(a) + mu * math.cos(a)
    return math.copysign(math.inf, num) if den == 0.0 else num / den  # eq. (2)


def pitch_up_front_angle(theta_p: float, mu: float, delta_f: float) -> float:
    """Front flipper reference (rad) that sets its lower belt arctan(1/μ) above the
    horizontal whatever the pitch θp (rad): the step edge then meets the belt where
    the grousers hook (eq. 2's denominator is zero), so the robot does not slip."""
    return math.atan(1.0 / mu) - theta_p + delta_f  # eq. (3)


def pitch_up_rear_angle(theta_p: float, delta_r: float, delta: float) -> float:
    """Rear flipper reference (rad) that holds its lower belt δ (rad) above the floor
    behind for any pitch θp (rad): close enough to catch a backward tip, never dragging."""
    return theta_p + delta_r + delta  # eq. (4)


# ---------------------------------------------------------------- normal climbing (both directions)


def normal_flipper_angles(delta_f: float, delta_r: float) -> FlipperRefs:
    """Both flippers in line with the main track (rad): their lower belts on the
    track's ground line, so all contacts lie in one plane — longest support,
    lowest centre of gravity, no backward fall."""
    return FlipperRefs(delta_f, delta_r)  # eq. (5)


def roll_on_slope(phi: float, theta_s: float) -> float:
    """Roll θR (rad, + = left side up) of a robot lying on a slope of θs (rad)
    with heading error ϕ (rad, + = yawed left): sin θR = −sin ϕ sin θs.

    Eq. (7) written in our axes: the body's left axis is −sin ϕ u + cos ϕ w with u
    the slope's uphill fall line and w its level left direction; its height is the
    sine of the roll. (The paper's eq. 7 axes give the opposite sign of ϕ.)
    """
    return math.asin(-math.sin(phi) * math.sin(theta_s))  # eq. (7)


def heading_error_from_roll(roll: float, theta_s: float) -> float:
    """Heading error ϕ (rad, + = yawed left from the fall line) from the roll θR (rad,
    + = left side up) and the stair inclination θs (rad): ϕ = −arcsin(sin θR / sin θs).

    Eq. (8) with our sign of ϕ (see :func:`roll_on_slope`); no gyro, so no drift.
    The ratio is clamped to [−1, 1] so that IMU noise near |ϕ| = 90° cannot leave
    the arcsin's domain.
    """
    ratio = math.sin(roll) / math.sin(theta_s)
    return -math.asin(max(-1.0, min(1.0, ratio)))  # eq. (8)


def yaw_rate_command(phi: float, k_phi: float, max_yaw_rate: float = math.inf) -> float:
    """Yaw rate reference Ω (rad/s, + = turn left) that turns the robot back onto
    the fall line: Ω = −k_φ ϕ, with k_φ in (rad/s)/rad, limited to ±max_yaw_rate."""
    omega = -k_phi * phi  # eq. (6)
    return max(-max_yaw_rate, min(max_yaw_rate, omega))


def track_speeds(speed: float, yaw_rate: float, tread: float) -> TrackSpeeds:
    """Skid-steer belt speeds (m/s) for a body speed (m/s, + = forward) and a yaw
    rate (rad/s, + = left) with the tracks ``tread`` (m) apart; right = v + Ω t/2."""
    half = yaw_rate * tread / 2.0
    return TrackSpeeds(speed - half, speed + half)


def saturate_track_speeds(speeds: TrackSpeeds, max_speed: float) -> TrackSpeeds:
    """Scale both belt speeds (m/s) down together so neither exceeds max_speed (m/s);
    keeping their ratio keeps the turn's curvature."""
    worst = max(abs(speeds.left), abs(speeds.right))
    if worst <= max_speed or worst == 0.0:
        return speeds
    k = max_speed / worst
    return TrackSpeeds(speeds.left * k, speeds.right * k)


def rear_foot_to_first_edge(pitch: float, theta_s: float, r_m: float) -> float:
    """z (m): along the stair line, from the rear foot of a body lying on the line
    with its rear main pulley also on the lower floor, up to edge 1.

    That pulley sits in the corner between the floor and the stair line at the
    virtual edge 0; its tangent points are r_m tan(θs/2) = r_m (1 − cos θs)/sin θs
    from the corner, and edge 1 is p (m) further up. Used by eqs. (15) and (28).
    """
    return pitch - r_m * (1.0 - math.cos(theta_s)) / math.sin(theta_s)  # eq. (27)


# ---------------------------------------------------------------- transition (9)


def pitch_up_ascend_done(theta_p: float, theta_s: float, e_p: float) -> bool:
    """Pitch-up ascend → normal climbing-up: the pitch θp (rad) has reached the
    stair inclination θs (rad) within the pitch detection error e_p (rad)."""
    return theta_p >= theta_s - e_p  # eq. (9)


def level_reached(theta_p: float, e_p: float) -> bool:
    """|θp| ≤ e_p (rad): the body is level within the pitch detection error.
    Not in the paper: the end of both pitch-down phases (docs/laws.md)."""
    return abs(theta_p) <= e_p


# ---------------------------------------------------------------- reference limits


def clamp_flipper(angle: float, limits: FlipperLimits) -> float:
    """A flipper reference (rad) clamped to the joint range of the profile."""
    return max(limits.angle_min, min(limits.angle_max, angle))


def rate_limit(previous: float, target: float, max_rate: float, dt: float) -> float:
    """Move from ``previous`` toward ``target`` (rad) by at most max_rate (rad/s) × dt (s)."""
    step = max_rate * dt
    return previous + max(-step, min(step, target - previous))


def limit_flipper_refs(previous: FlipperRefs, target: FlipperRefs, limits: FlipperLimits, dt: float) -> FlipperRefs:
    """Flipper references (rad) clamped to the joint range, then rate limited to the
    profile's max_rate (rad/s) over one control period dt (s)."""
    return FlipperRefs(
        rate_limit(previous.front, clamp_flipper(target.front, limits), limits.max_rate, dt),
        rate_limit(previous.rear, clamp_flipper(target.rear, limits), limits.max_rate, dt),
    )
