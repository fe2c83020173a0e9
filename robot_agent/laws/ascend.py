"""Pitch-down ascend: the paper's eqs. (10)–(15), re-derived where the printed
ones contradict their own intent (docs/conventions.md, "Deviations").

Pure functions, SI (rad, m). The configuration behind eqs. (10)–(11) (the
paper's Fig. 10(a)): the body lies on the stair line at pitch θs, the ground
line through the top edge E, and the centre of gravity's vertical passes
through E. With C_L, C_H of :func:`shared.robot_geometry.cog_offsets`, the
CoG's vertical meets the ground line C_H tan θs behind the CoG, so E sits at
body x = −d0 with d0 = C_L + C_H tan θs − l_m/2 (eq. 11, as printed).
"""

from __future__ import annotations

import math

from robot_agent.laws.common import rear_foot_to_first_edge
from shared.profiles import Geometry, RobotProfile, StairProfile
from shared.robot_geometry import Pose, body_to_world, pose_with_body_point_at, pulley_centres
from shared.stair_geometry import Disc, edge, tapered_clearance, top_edge

_SCAN_STEP_RAD = math.radians(0.5)  # coarse scan before bisection, finer than any feature
_BISECT_ITERATIONS = 60


def edge_offset_behind_centre(c_l: float, c_h: float, theta_p: float, l_m: float) -> float:
    """d0 (m): how far behind the body origin the top edge lies, along body x, when
    the CoG's vertical passes through it at pitch θp (rad); C_L, C_H, l_m in m."""
    return c_h * math.tan(theta_p) + c_l - l_m / 2.0  # eq. (11)


def front_axle_height_over_edge(d0: float, theta_s: float, g: Geometry) -> float:
    """H_F (m): height of the front axle above the upper floor in Fig. 10(a) — the
    body on the stair line at θs (rad), top edge at body (−d0, −r_m).

    H_F = (l_m/2 + d0) sin θs + r_m cos θs = (C_L + C_H tan θs) sin θs + r_m cos θs.
    """
    return (g.l_m / 2.0 + d0) * math.sin(theta_s) + g.r_m * math.cos(theta_s)


def pitch_down_ascend_front_angle(h: float, d0: float, theta_s: float, g: Geometry) -> float | None:
    """Front flipper reference (rad) that leaves the front tip's lowest point h (m)
    above the upper floor at the moment the CoG's vertical passes the top edge.

    Derivation (corrects the sign inside eq. 10's arcsin): the tip pulley centre
    is l_f sin(θf + θs) above the front axle, so its lowest point is
    H_F + l_f sin(θf + θs) − r_f = h, i.e. θf = arcsin((h + r_f − H_F)/l_f) − θs.
    The printed (H_F − r_f − h) contradicts eq. (13), which uses the same
    geometry with h = 0 and the sign used here. None when no flipper angle
    reaches (|argument| > 1).
    """
    arg = (h + g.r_f - front_axle_height_over_edge(d0, theta_s, g)) / g.l_f
    if abs(arg) > 1.0:
        return None
    return math.asin(arg) - theta_s  # eq. (10), sign corrected


def pitch_down_ascend_front_angle_as_printed(h: float, d0: float, theta_s: float, g: Geometry) -> float | None:
    """Eq. (10) exactly as printed (rad), for comparison only: it leaves the tip's
    lowest point 2(H_F − r_f − h) away from h (docs/conventions.md)."""
    arg = ((d0 + g.l_m / 2.0) * math.sin(theta_s) + g.r_m * math.cos(theta_s) - g.r_f - h) / g.l_f
    return None if abs(arg) > 1.0 else math.asin(arg) - theta_s


def _front_lowest_above_floor(theta: float, theta_f: float, d0: float, g: Geometry) -> float:
    """Lowest point (m) of the front pulleys above the upper floor, body pivoted
    on the top edge at body (−d0, −r_m) with pitch θ (rad)."""
    axle = (g.l_m / 2.0 + d0) * math.sin(theta) + g.r_m * math.cos(theta)
    tip = axle + g.l_f * math.sin(theta_f + theta) - g.r_f
    return min(axle - g.r_m, tip)


def pitch_after_forward_fall(theta_f: float, d0: float, theta_s: float, g: Geometry) -> float | None:
    """θp0 (rad): the pitch at which the body, tipping forward about the top edge
    from θs (rad), first touches the upper floor with its front.

    Eq. (13) is this for the flipper tip: (l_m/2 + d0) sin θp0 + r_m cos θp0 +
    l_f sin(θf + θp0) − r_f = 0; the front main pulley is checked too, since on a
    flat floor the convex outline's lowest point is one of its pulleys' bottoms.
    Solved by scanning down from θs and bisecting; None if nothing touches
    before the body would pass −90°.
    """
    hi = theta_s
    if _front_lowest_above_floor(hi, theta_f, d0, g) <= 0.0:
        return hi
    lo = hi
    while lo > -math.pi / 2.0:
        lo = hi - _SCAN_STEP_RAD
        if _front_lowest_above_floor(lo, theta_f, d0, g) <= 0.0:
            break
        hi = lo
    else:
        return None
    for _ in range(_BISECT_ITERATIONS):
        mid = 0.5 * (lo + hi)
        if _front_lowest_above_floor(mid, theta_f, d0, g) <= 0.0:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)  # eq. (13)


def pose_after_forward_fall(robot: RobotProfile, stairs: StairProfile, d0: float, theta_p0: float) -> Pose:
    """Body pose (m, rad) of Fig. 10(b): pivoted on the top edge, which sits at body (−d0, −r_m)."""
    return pose_with_body_point_at((-d0, -robot.geometry.r_m), top_edge(stairs), theta_p0)


def _rear_flipper_gap(robot: RobotProfile, stairs: StairProfile, pose: Pose, theta_r: float) -> float:
    g = robot.geometry
    p = pulley_centres(robot, 0.0, theta_r)
    return tapered_clearance(
        stairs, Disc(body_to_world(pose, p.rear_axle), g.r_m), Disc(body_to_world(pose, p.rear_tip), g.r_r)
    )


def pitch_down_ascend_rear_angle(
    robot: RobotProfile, stairs: StairProfile, d0: float, theta_p0: float, theta_r_in_line: float
) -> float:
    """Rear flipper reference (rad) for pitch-down ascend: the angle at which the
    rear flipper just touches the stairs once the body has tipped forward to θp0.

    The paper's intent (§5.3, Fig. 10(b)): three contacts — front tip on the
    upper floor, main track on the top edge, rear flipper on the flight — that
    "do not generate internal force", i.e. the rear flipper touches without
    pressing. Eq. (12) encodes this by aiming the rear belt from the rear axle's
    foot at edge n−1; for Kenaf that edge lies almost straight below the rear
    axle, so the printed form asks for the belt at ≈ −86° (a flipper pointing
    into the tread). Here the touch is found in the geometry instead: starting
    in line with the body (``theta_r_in_line``, = Δr) and rotating down, the
    first angle whose outline gap to the stair profile is zero. If the flipper
    already touches in line, that in-line angle is kept; if it touches nothing
    before pointing straight down, straight down is returned.
    """
    pose = pose_after_forward_fall(robot, stairs, d0, theta_p0)
    hi = theta_r_in_line
    if _rear_flipper_gap(robot, stairs, pose, hi) <= 0.0:
        return hi
    straight_down = theta_p0 - math.pi / 2.0  # rear flipper axis vertical in the world
    lo = hi
    while True:
        lo = max(straight_down, hi - _SCAN_STEP_RAD)
        if _rear_flipper_gap(robot, stairs, pose, lo) <= 0.0:
            break
        if lo <= straight_down:
            return straight_down
        hi = lo
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if _rear_flipper_gap(robot, stairs, pose, mid) <= 0.0:
            lo = mid
        else:
            hi = mid
    return hi  # eq. (12), re-derived: the last angle that still has a (zero) gap


def pitch_down_ascend_rear_angle_as_printed(
    d0: float, theta_p0: float, theta_s: float, pitch: float, delta_r: float, g: Geometry
) -> float:
    """Eq. (12) exactly as printed (rad), for comparison only."""
    a = g.l_m / 2.0 - d0
    return (
        -math.atan2(pitch * math.sin(theta_s) - a * math.sin(theta_p0), pitch * math.cos(theta_s) - a * math.cos(theta_p0))
        + theta_p0
        + delta_r
    )


def cog_over_top_edge_travel(c_l: float, c_h: float, theta_s: float, pitch: float, steps: int, g: Geometry) -> float:
    """D* (m): travel in normal climbing-up, from its start, until the CoG's vertical
    passes the top edge (eqs. 14–15 re-derived).

    Normal climbing starts when the body reaches θs: its ground line on the stair
    line and its rear main pulley in the corner with the lower floor, so the rear
    foot (body x = −l_m/2) is z = p − r_m tan(θs/2) below edge 1 along the line
    (eq. 27's z). The CoG's vertical meets the line l_m − C_L − C_H tan θs ahead
    of the rear foot; edge n is (n − 1)p above edge 1. Hence D* = d + (n − 1)p with
    d = C_L + C_H tan θs + z − l_m. The printed eq. (15) swaps C_L and C_H and has
    p tan θs for p sin θs: −0.22 m for Kenaf at 30°/200 mm, where this gives 0.
    """
    z = rear_foot_to_first_edge(pitch, theta_s, g.r_m)
    d = c_l + c_h * math.tan(theta_s) + z - g.l_m  # eq. (15), re-derived
    return d + (steps - 1) * pitch  # eq. (14)


def cog_over_top_edge_travel_as_printed(c_l: float, c_h: float, theta_s: float, pitch: float, steps: int, g: Geometry) -> float:
    """Eqs. (14)–(15) exactly as printed (m), for comparison only."""
    d = (
        c_l * math.tan(theta_s)
        + (pitch * math.tan(theta_s) - g.r_m * (1.0 - math.cos(theta_s))) / math.sin(theta_s)
        - g.l_m
        - c_h
    )
    return d + (steps - 1) * pitch


def rear_axle_x_at_entry(theta_p: float, stairs: StairProfile, g: Geometry) -> float | None:
    """World x (m) of the rear axle when the body, rear main pulley on the lower floor,
    rests on the flight's edges at pitch θp (rad) ≤ θs; None if no edge is under it.

    With the pulley centre at (c, r_m), the ground line at θp passes r_m below it;
    edge k (x_k, z_k) lies on that line when c = x_k − ((z_k − r_m) cos θp + r_m)/sin θp.
    The body rests on the edge that binds first (smallest c) among those under
    its main track.
    """
    s_t, c_t = math.sin(theta_p), math.cos(theta_p)
    best: float | None = None
    for k in range(1, stairs.steps + 1):
        xk, zk = edge(stairs, k)
        c = xk - ((zk - g.r_m) * c_t + g.r_m) / s_t
        foot = (c + g.r_m * s_t, g.r_m - g.r_m * c_t)  # ground line's tangent point on the rear pulley
        along = (xk - foot[0]) * c_t + (zk - foot[1]) * s_t
        if 0.0 <= along <= g.l_m and (best is None or c < best):
            best = c
    return best


def normal_climb_entry_offset(theta_entry: float, stairs: StairProfile, g: Geometry) -> float:
    """Travel (m) still to go, when eq. (9) fires at θs − e_p, before the body lies
    on the stair line (the start that eqs. 14–15 assume).

    Below θs the rear main pulley still rolls on the lower floor while the body
    rests on the farthest edge under it; the offset is how far the rear axle has
    yet to roll to reach its position at θs. Belt odometry counts that roll, so
    it is added to D*. 0 if the geometry has no such configuration.
    """
    at_entry = rear_axle_x_at_entry(theta_entry, stairs, g)
    on_line = rear_axle_x_at_entry(stairs.incline, stairs, g)
    if at_entry is None or on_line is None:
        return 0.0
    return max(0.0, on_line - at_entry)


def pitch_down_switch_lead(h: float, theta_s: float) -> float:
    """How much earlier (m of travel) than D* to switch to pitch-down ascend.

    On the stair line the robot rises sin θs per metre, so h / sin θs before the
    CoG passes the edge the front tip set by eq. (10) is exactly level with the
    upper floor: switching later gives the flipper less time to swing down,
    switching earlier points it into the floor.
    """
    return h / math.sin(theta_s)


def pitch_down_ascend_due(distance: float, switch_distance: float) -> bool:
    """Normal climbing-up → pitch-down ascend: the travel (m) since normal climbing
    began has reached the switch distance (m), D* − lead."""
    return distance >= switch_distance  # eq. (14)
