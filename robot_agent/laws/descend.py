"""Climbing down: the paper's eqs. (16)–(29), with the signs fixed by intent
where the printed ones depend on the paper's lost figures (docs/conventions.md).

Pure functions, SI (rad, m, s). Descending, the robot drives backward: its
rear is downhill, its pitch is nose-up positive (≈ +θs on the flight).
"""

from __future__ import annotations

import math
from typing import NamedTuple

from shared.profiles import Geometry, RobotProfile
from robot_agent.laws.common import rear_foot_to_first_edge
from shared.robot_geometry import Circle, external_tangent, pulley_centres

# ---------------------------------------------------------------- descend-ready (16), (17), (20)


def descend_ready_front_angle(theta_p: float, delta_f: float, delta: float) -> float:
    """Front flipper reference (rad) holding its lower belt δ (rad) above the upper
    floor for any pitch θp (rad). The paper prints Δp; only Δf makes the belt's
    world angle θf − Δf + θp equal δ."""
    return -theta_p + delta_f + delta  # eq. (16), Δp read as Δf


def descend_ready_rear_angle(theta_de: float) -> float:
    """Rear flipper reference (rad): pushed down to θde so the body tilts nose-down."""
    return theta_de  # eq. (17)


def descend_ready_pitch(robot: RobotProfile, theta_de: float) -> float:
    """Expected pitch (rad, negative) on a level floor with the rear flipper at θde
    (rad): the body rests on its front main pulley and the rear tip pulley, so the
    pitch is minus the rise of their common lower tangent in the body frame.
    (Not a paper equation: the plan checks it exceeds e_p, as §5.4 asks.)"""
    g = robot.geometry
    p = pulley_centres(robot, 0.0, theta_de)
    rear_tip, front = Circle(p.rear_tip, g.r_r), Circle(p.front_axle, g.r_m)
    (ax, az), (bx, bz) = external_tangent(rear_tip, front, right_side=True)
    return -math.atan2(bz - az, bx - ax)


def descend_ready_tilted(theta_p: float, e_p: float) -> bool:
    """The body has tilted nose-down beyond the pitch detection error e_p (rad)."""
    return theta_p < -e_p


def descend_ready_done(theta_p: float, e_p: float, was_tilted: bool) -> bool:
    """Descend-ready → pitch-up descend: level again (θp ≥ −e_p, rad) after having
    been tilted — the rear flipper has dropped past the top edge (Fig. 12).
    Without ``was_tilted`` the condition would already hold at the start."""
    return was_tilted and theta_p >= -e_p  # eq. (20)


# ---------------------------------------------------------------- pitch-up descend (18), (19)


class PIState(NamedTuple):
    """State of eq. (18)'s PI controller: ∫(θs − θp) dt in rad·s."""

    integral: float = 0.0


def front_flipper_lowest_reach(theta_p: float) -> float:
    """Lowest useful front flipper reference (rad): pointing straight down in the
    world, θf + θp = −π/2. Beyond it the flipper would push the body forward
    instead of up (the paper's limit θf ≤ π/2 + θp, in its sign of θf)."""
    return -(math.pi / 2.0 + theta_p)


def pitch_up_descend_front_angle(
    state: PIState,
    theta_p: float,
    theta_s: float,
    dt: float,
    k_p: float,
    k_i: float,
    angle_min: float = -math.inf,
    angle_max: float = math.inf,
) -> tuple[float, PIState]:
    """One step of the PI that raises the pitch θp (rad) to θs (rad) with the front
    flipper: returns (front reference in rad, next state). dt in s; K_p in
    rad/rad, K_I in rad/(rad·s); angle_min/max (rad) the joint range.

    Sign by intent: pushing the front flipper down (θf < 0) onto the upper floor
    lifts the nose, so a pitch below θs must drive θf negative:
    θf = −(K_p e + K_I ∫e dt), e = θs − θp (the paper's eq. 18 measures θf the
    other way). Limited to θf ≥ −(π/2 + θp) and to the joint range; the
    integral stops growing while the output is held at a limit (anti-windup).
    """
    error = theta_s - theta_p
    low = max(front_flipper_lowest_reach(theta_p), angle_min)
    integral = state.integral + error * dt
    raw = -(k_p * error + k_i * integral)  # eq. (18), sign by intent
    if (raw < low and error > 0.0) or (raw > angle_max and error < 0.0):
        integral = state.integral  # held at a limit and pushing further: do not wind up
        raw = -(k_p * error + k_i * integral)
    return max(low, min(angle_max, raw)), PIState(integral)


def pitch_up_descend_rear_angle(theta_p: float, theta_s: float, delta_r: float) -> float:
    """Rear flipper reference (rad) laying its lower belt along the slope below:
    its world descent going backward, θp + Δr − θr, equals θs, so the body lands
    aligned with the flight. Printed as θs − θp + Δr, which points the flipper
    up by the same amount; the sign here follows the stated intent."""
    return theta_p - theta_s + delta_r  # eq. (19), sign by intent


# ---------------------------------------------------------------- pitch-up → normal descend (21)–(26)


class CogOverEdge(NamedTuple):
    """Front axle relative to the top edge when the CoG is over it, body on the
    stair line at θs: x ahead of the edge, y above the upper floor (m)."""

    x: float
    y: float


def front_axle_when_cog_over_edge(c_l: float, c_h: float, theta_s: float, r_m: float) -> CogOverEdge:
    """Eqs. (21)–(22) (m): x = C_L cos θs + (C_H − r_m) sin θs; y = x tan θs + r_m / cos θs."""
    x = c_l * math.cos(theta_s) + (c_h - r_m) * math.sin(theta_s)  # eq. (21)
    y = x * math.tan(theta_s) + r_m / math.cos(theta_s)  # eq. (22)
    return CogOverEdge(x, y)


def normal_descend_front_threshold(c_l: float, c_h: float, theta_s: float, g: Geometry) -> float | None:
    """θf* (rad): the front flipper angle that just reaches the upper floor when the
    CoG is over the top edge, body at θs (rad) on the stair line (eq. 24).

    Eq. (23) as printed, y = r + l_f sin(θf − θs), has lost its signs; from the
    tip's lowest point y + l_f sin(θf + θs) − r_f = 0 follows eq. (24) exactly as
    printed. None — "not applicable", the paper's rule for eq. (25) — when the
    flipper cannot reach the floor there, |r_f − y| > l_f.
    """
    y = front_axle_when_cog_over_edge(c_l, c_h, theta_s, g.r_m).y
    arg = (g.r_f - y) / g.l_f
    if abs(arg) > 1.0:
        return None
    return -theta_s + math.asin(arg)  # eq. (24)


def normal_descend_front_threshold_at_pitch(c_l: float, c_h: float, theta_p: float, g: Geometry) -> float | None:
    """θf*(θp) (rad): eq. (24) evaluated at the measured pitch θp (rad) instead of θs — the
    front flipper angle that just reaches the upper floor when the CoG's vertical passes the
    top edge with the body pivoted on it at θp. C_L, C_H in m. (Eq. 25*, not in the paper.)

    Eq. (24) assumes the body already lies at θs when the CoG passes the edge. When the
    PI of eq. (18) has not quite got there, or the front flipper is too short to lift the
    body that far (Kenaf above ≈ 39°), the body pivots on the edge at a lower θp and its
    front axle stands lower, y(θp) = (C_L + C_H tan θp) sin θp + r_m cos θp (eqs. 21–22 at
    θp). The printed threshold is then passed before the CoG reaches the edge: with the
    flipper near vertical, each degree of pitch short of θs moves θf* by about 5°. At
    θp = θs this is eq. (24) exactly. None where the flipper cannot reach the floor (the
    paper's rule for eq. 25).
    """
    return normal_descend_front_threshold(c_l, c_h, theta_p, g)  # eq. (24) at θp: eq. (25*)


def pitch_up_descend_done(
    theta_f: float, theta_p: float, front_threshold: float | None, theta_s: float, e_p: float
) -> bool:
    """Pitch-up descend → normal climbing-down. While the PI keeps the front flipper
    on the upper floor, θf (rad) rises as the robot backs down, and passes θf* once
    the CoG is past the top edge (eq. 25); and the pitch is on the slope (eq. 26).
    With θf* = None (eq. 25 not applicable) the pitch alone decides."""
    past_edge = front_threshold is None or theta_f > front_threshold  # eq. (25)
    return past_edge and theta_p > theta_s - e_p  # eq. (26)


# ---------------------------------------------------------------- normal → pitch-down descend (27)–(29)
# eq. (27) is robot_agent.laws.common.rear_foot_to_first_edge (eq. 15 needs it too).


def critical_descend_pitch(pitch: float, theta_s: float, delta_r: float, g: Geometry) -> float | None:
    """θp (rad) in normal climbing-down (flippers in line, eq. 5) at the moment when
    raising the rear flipper would land the main track at exactly θs (eq. 28).

    The body's ground line passes through edge 1 and is tangent to the rear tip
    pulley resting on the lower floor, z + l_r cos Δr (m) from edge 1:
    p sin θs = r_r (1 − cos θp) + (l_r cos Δr + z) sin θp. None if no such pitch.
    """
    z = rear_foot_to_first_edge(pitch, theta_s, g.r_m)
    a = g.l_r * math.cos(delta_r) + z
    arg = (pitch * math.sin(theta_s) - g.r_r) / math.hypot(a, g.r_r)
    if abs(arg) > 1.0:
        return None
    return math.asin(arg) + math.atan(g.r_r / a)  # eq. (28)


def pitch_down_descend_due(theta_p: float, critical_pitch: float, e_p: float) -> bool:
    """Normal climbing-down → pitch-down descend: the pitch (rad) is below the
    critical pitch of eq. (28) by the detection error e_p (rad), so after the
    switch the main track cannot land steeper than θs (no backward fall)."""
    return theta_p < critical_pitch - e_p  # eq. (29)


# ---------------------------------------------------------------- support hand-over rate (S1, not in the paper)


def support_handover_rate(speed: float, lever: float, lever_world_angle: float, max_rate: float) -> float:
    """Largest flipper rate (rad/s) at which a flipper whose tip bears the body may turn while
    the body's support passes from it to the main track (or back), so that the body part
    on its pivot rises or sinks no faster than the robot drives. (Eq. S1, not in the paper.)

    The tip rests on the stairs; turning the flipper by dθ moves its pivot vertically by
    l cos φ dθ, φ (rad) the flipper axis above the world horizontal (front: θf + θp; rear,
    going backward: θr − θp), l (m) the pivot-to-tip length. Holding that speed to the
    drive speed |v| (m/s) gives ω = |v| / (l |cos φ|), capped at the servo's max_rate
    (rad/s). Why |v|: the part then meets the surface below no faster than the robot
    already moves, a stop the 20 ms shock filter sees as ≤ |v| / 20 ms at the part
    (0.25 g at 50 mm/s), less at the centre of gravity; at the servo's full rate
    (60°/s) the same hand-over lands the body at 0.9–1.1 g (docs/laws.md). Near vertical
    (cos φ → 0) the pivot barely moves and the flipper may turn at the servo's rate.
    """
    c = abs(math.cos(lever_world_angle)) * lever
    if c <= abs(speed) / max_rate:
        return max_rate
    return abs(speed) / c  # eq. (S1)


def pitch_rate_limited_speed(speed: float, pitch_rate: float, max_pitch_rate: float, min_fraction: float) -> float:
    """Belt speed (m/s, the plan's sign) in pitch-down descend that keeps the body's pitch
    from falling faster than max_pitch_rate (rad/s). (Eq. S2, not in the paper.)

    Leaving the lowest edge, the body turns nose-down about its rear contact on the lower
    floor while the front slides down edge 1 and the riser; the pitch rate is the drive
    speed times a factor of the geometry that grows as the front flipper's tip rolls off
    the edge (Kenaf at 45°/400 mm: 29°/s at 50 mm/s just before the front main pulley
    lands, 0.9 g). With max_pitch_rate = |v| / l_m the main track's front end sinks no
    faster than the robot drives (the argument of eq. S1). The motion is quasi-static, so
    the pitch rate scales with the speed: v · max_rate / |θ̇p| brings it back to the limit.
    Never below min_fraction of the plan's speed, so that gyro noise cannot stall the robot.
    """
    rate = abs(pitch_rate)
    if rate <= max_pitch_rate:
        return speed
    return speed * max(min_fraction, max_pitch_rate / rate)  # eq. (S2)
