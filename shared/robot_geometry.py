"""Geometry of the 4-DOF tracked robot in its body frame (docs/conventions.md).

Body frame B (sagittal plane, metres): origin midway between the front and rear
main axles, on the axle line; x forward, z up (normal to the main track's
ground line, which is z = −r_m). Flipper angles θf, θr in rad: 0 = straight
out along ±x, positive = rotated upward (paper §2.1).
"""

from __future__ import annotations

import math
from typing import NamedTuple

from shared.profiles import RobotProfile

Point = tuple[float, float]


class Pulleys(NamedTuple):
    """Centres (body frame, m) of the four pulley axes that define the outline."""

    front_axle: Point
    rear_axle: Point
    front_tip: Point
    rear_tip: Point


def pulley_centres(robot: RobotProfile, theta_f_rad: float, theta_r_rad: float) -> Pulleys:
    g = robot.geometry
    fx, rx = g.l_m / 2.0, -g.l_m / 2.0
    front_tip = (fx + g.l_f * math.cos(theta_f_rad), g.l_f * math.sin(theta_f_rad))
    rear_tip = (rx - g.l_r * math.cos(theta_r_rad), g.l_r * math.sin(theta_r_rad))
    return Pulleys((fx, 0.0), (rx, 0.0), front_tip, rear_tip)


def front_flipper_centroid(robot: RobotProfile, theta_f_rad: float) -> Point:
    """Front flipper pair's centroid: (x_f along the flipper, y_f normal to it, up at θf = 0)."""
    g, c = robot.geometry, robot.centroids
    ux, uz = math.cos(theta_f_rad), math.sin(theta_f_rad)
    nx, nz = -uz, ux
    return (g.l_m / 2.0 + c.x_f * ux + c.y_f * nx, c.x_f * uz + c.y_f * nz)


def rear_flipper_centroid(robot: RobotProfile, theta_r_rad: float) -> Point:
    """Rear flipper pair's centroid: (x_r along the flipper toward its tip, y_r normal, up at θr = 0)."""
    g, c = robot.geometry, robot.centroids
    ux, uz = -math.cos(theta_r_rad), math.sin(theta_r_rad)
    nx, nz = math.sin(theta_r_rad), math.cos(theta_r_rad)
    return (-g.l_m / 2.0 + c.x_r * ux + c.y_r * nx, c.x_r * uz + c.y_r * nz)


def main_body_centroid(robot: RobotProfile) -> Point:
    c = robot.centroids
    return (c.x_m, c.y_m)


def longest_pitch(robot: RobotProfile) -> float:
    """The longest step pitch p (m) the robot spans: its flat length L = l_f + l_m + l_r
    must be at least 2p (paper §2.2, docs/conventions.md), so p ≤ L / 2."""
    g = robot.geometry
    return (g.l_f + g.l_m + g.l_r) / 2.0


def total_mass(robot: RobotProfile) -> float:
    m = robot.masses
    return m.m_f + m.m_m + m.m_r


def centre_of_gravity(robot: RobotProfile, theta_f_rad: float, theta_r_rad: float) -> Point:
    """Whole robot's centre of gravity in the body frame (m), Table 1 masses and centroids."""
    m = robot.masses
    f = front_flipper_centroid(robot, theta_f_rad)
    r = rear_flipper_centroid(robot, theta_r_rad)
    b = main_body_centroid(robot)
    total = total_mass(robot)
    return (
        (m.m_f * f[0] + m.m_m * b[0] + m.m_r * r[0]) / total,
        (m.m_f * f[1] + m.m_m * b[1] + m.m_r * r[1]) / total,
    )


# ---------------------------------------------------------------- taper angles (eq. 1)


class Tapers(NamedTuple):
    """Taper angle Δ (rad) of each flipper: half the angle between its belts."""

    front: float
    rear: float


def taper_angles(robot: RobotProfile) -> Tapers:
    """Δf, Δr (rad) that put each flipper's lower belt exactly on the main track's ground line.

    The lower belt is the common tangent of the pivot pulley (r_m) and the tip
    pulley (r); it leaves the flipper axis at arcsin((r − r_m)/l). Eq. (1)
    prints arctan, which is the same to first order (0.17° less for Kenaf);
    the laws use this exact value so that eq. (5) really is "all contacts in
    one plane" (docs/conventions.md).
    """
    g = robot.geometry
    return Tapers(math.asin((g.r_f - g.r_m) / g.l_f), math.asin((g.r_r - g.r_m) / g.l_r))


def taper_angles_printed(robot: RobotProfile) -> Tapers:
    """Δf, Δr (rad) as eq. (1) prints them, arctan((r − r_m)/l); for comparison only."""
    g = robot.geometry
    return Tapers(math.atan((g.r_f - g.r_m) / g.l_f), math.atan((g.r_r - g.r_m) / g.l_r))


# ---------------------------------------------------------------- centre of gravity offsets


class CogOffsets(NamedTuple):
    """C_L: distance (m) along body x from the front axle back to the CoG;
    C_H: height (m) of the CoG above the main track's ground line (z = −r_m)."""

    c_l: float
    c_h: float


def cog_offsets(robot: RobotProfile, theta_f_rad: float, theta_r_rad: float) -> CogOffsets:
    """C_L and C_H (m) of eqs. (11), (15), (21) for the given flipper angles (rad)."""
    g = robot.geometry
    x, z = centre_of_gravity(robot, theta_f_rad, theta_r_rad)
    return CogOffsets(g.l_m / 2.0 - x, z + g.r_m)


# ---------------------------------------------------------------- body -> world


class Pose(NamedTuple):
    """Body pose in the world's sagittal plane: origin (x, z) in m, pitch in rad (nose-up +)."""

    x: float
    z: float
    pitch: float


def body_to_world(pose: Pose, point: Point) -> Point:
    """A body-frame point (m) in the world frame (m): rotate by the pitch, then translate."""
    c, s = math.cos(pose.pitch), math.sin(pose.pitch)
    return (pose.x + c * point[0] - s * point[1], pose.z + s * point[0] + c * point[1])


def world_to_body(pose: Pose, point: Point) -> Point:
    """A world point (m) in the body frame (m); the inverse of :func:`body_to_world`."""
    c, s = math.cos(pose.pitch), math.sin(pose.pitch)
    dx, dz = point[0] - pose.x, point[1] - pose.z
    return (c * dx + s * dz, -s * dx + c * dz)


def pose_with_body_point_at(body_point: Point, world_point: Point, pitch_rad: float) -> Pose:
    """The pose (pitch in rad) that puts a given body-frame point (m) on a given world point (m)."""
    moved = body_to_world(Pose(0.0, 0.0, pitch_rad), body_point)
    return Pose(world_point[0] - moved[0], world_point[1] - moved[1], pitch_rad)


# ---------------------------------------------------------------- circles, belts, outline


class Circle(NamedTuple):
    centre: Point
    radius: float


def pulley_circles(robot: RobotProfile, theta_f_rad: float, theta_r_rad: float) -> tuple[Circle, ...]:
    """The four pulley circles (body frame, m): front axle, rear axle, front tip, rear tip."""
    g = robot.geometry
    p = pulley_centres(robot, theta_f_rad, theta_r_rad)
    return (
        Circle(p.front_axle, g.r_m),
        Circle(p.rear_axle, g.r_m),
        Circle(p.front_tip, g.r_f),
        Circle(p.rear_tip, g.r_r),
    )


def _convex_hull(points: list[Point]) -> list[Point]:
    """Andrew's monotone chain; counter-clockwise, no repeated first point."""
    pts = sorted(set(points))
    if len(pts) <= 2:
        return pts

    def cross(o: Point, a: Point, b: Point) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[Point] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list[Point] = []
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return lower[:-1] + upper[:-1]


def hull_of_circles(circles: tuple[Circle, ...] | list[Circle], points_per_circle: int = 48) -> list[Point]:
    """Convex hull (counter-clockwise polygon, m) of circles, each sampled at
    ``points_per_circle`` points on its rim (inscribed: at most r(1 − cos(π/N)) inside)."""
    rim: list[Point] = []
    for (cx, cz), r in circles:
        for i in range(points_per_circle):
            a = 2.0 * math.pi * i / points_per_circle
            rim.append((cx + r * math.cos(a), cz + r * math.sin(a)))
    return _convex_hull(rim)


def outline(robot: RobotProfile, theta_f_rad: float, theta_r_rad: float, points_per_circle: int = 48) -> list[Point]:
    """The robot's side outline (body frame, m): convex hull of its four pulley circles.

    The envelope for drawing and clearance at a glance; for contacts use
    :func:`part_outlines` (the robot is three rigid parts, not one convex body).
    """
    return hull_of_circles(pulley_circles(robot, theta_f_rad, theta_r_rad), points_per_circle)


def outline_world(
    robot: RobotProfile, theta_f_rad: float, theta_r_rad: float, pose: Pose, points_per_circle: int = 48
) -> list[Point]:
    """The outline in the world frame (m) for a body pose."""
    return [body_to_world(pose, p) for p in outline(robot, theta_f_rad, theta_r_rad, points_per_circle)]


def external_tangent(a: Circle, b: Circle, right_side: bool) -> tuple[Point, Point]:
    """Tangent points (on a, on b) of the outer common tangent of two circles,
    on the right of the direction a → b (``right_side``) or on its left.

    With a unit normal n on that side, the tangent line is n·p = n·c + r for
    both circles, so n·(c_b − c_a) = r_a − r_b fixes n.
    """
    (ax, az), ra = a
    (bx, bz), rb = b
    dx, dz = bx - ax, bz - az
    dist = math.hypot(dx, dz)
    base = math.atan2(dz, dx)
    # n = (sin α, −cos α) is the right-hand normal of direction α; sin(α − base) = (ra − rb)/dist.
    off = math.asin(max(-1.0, min(1.0, (ra - rb) / dist)))
    alpha = base + off if right_side else base - off
    n = (math.sin(alpha), -math.cos(alpha)) if right_side else (-math.sin(alpha), math.cos(alpha))
    return ((ax + ra * n[0], az + ra * n[1]), (bx + rb * n[0], bz + rb * n[1]))


class FlipperBelts(NamedTuple):
    """Lower belt of each flipper as its two tangent points (pivot pulley, tip pulley), m."""

    front: tuple[Point, Point]
    rear: tuple[Point, Point]


def lower_belts(robot: RobotProfile, theta_f_rad: float, theta_r_rad: float, pose: Pose | None = None) -> FlipperBelts:
    """Each flipper's lower belt (the ground-side common tangent of its pivot
    and tip pulleys), in the body frame or, given a pose, in the world frame."""
    fa, ra, ft, rt = pulley_circles(robot, theta_f_rad, theta_r_rad)
    if pose is not None:
        fa, ra, ft, rt = (Circle(body_to_world(pose, c.centre), c.radius) for c in (fa, ra, ft, rt))
    # Going forward from the front axle, the ground side is on the right;
    # going backward from the rear axle, it is on the left.
    return FlipperBelts(external_tangent(fa, ft, right_side=True), external_tangent(ra, rt, right_side=False))


class BeltAngles(NamedTuple):
    """Rise (rad) of each flipper's lower belt above the world horizontal, going
    away from the body: front = going forward, rear = going backward; + = tip end higher."""

    front: float
    rear: float


def belt_angles(robot: RobotProfile, theta_f_rad: float, theta_r_rad: float, pitch_rad: float) -> BeltAngles:
    """World angles (rad) of the two lower belts for a body pitch (rad)."""
    belts = lower_belts(robot, theta_f_rad, theta_r_rad, Pose(0.0, 0.0, pitch_rad))
    (f0, f1), (r0, r1) = belts
    return BeltAngles(
        math.atan2(f1[1] - f0[1], f1[0] - f0[0]),
        math.atan2(r1[1] - r0[1], -(r1[0] - r0[0])),
    )


class TipLowestPoints(NamedTuple):
    front: Point
    rear: Point


def tip_lowest_points(robot: RobotProfile, theta_f_rad: float, theta_r_rad: float, pose: Pose) -> TipLowestPoints:
    """Lowest point (world, m) of each flipper's tip pulley for a body pose."""
    g = robot.geometry
    p = pulley_centres(robot, theta_f_rad, theta_r_rad)
    fx, fz = body_to_world(pose, p.front_tip)
    rx, rz = body_to_world(pose, p.rear_tip)
    return TipLowestPoints((fx, fz - g.r_f), (rx, rz - g.r_r))


class PartOutlines(NamedTuple):
    """Side outlines (polygons, m) of the three rigid parts: main track (both r_m
    pulleys) and each flipper (its pivot pulley and its tip pulley)."""

    main: list[Point]
    front: list[Point]
    rear: list[Point]


def part_outlines(
    robot: RobotProfile, theta_f_rad: float, theta_r_rad: float, pose: Pose | None = None, points_per_circle: int = 48
) -> PartOutlines:
    """Each part's convex outline, in the body frame or, given a pose, the world frame.

    Use these, not :func:`outline`, for contacts: when a flipper points below
    the ground line, the hull of all four pulleys bridges from one end of the
    robot to that flipper's tip and swallows what lies under the main track.
    """
    fa, ra, ft, rt = pulley_circles(robot, theta_f_rad, theta_r_rad)
    if pose is not None:
        fa, ra, ft, rt = (Circle(body_to_world(pose, c.centre), c.radius) for c in (fa, ra, ft, rt))
    return PartOutlines(
        hull_of_circles([fa, ra], points_per_circle),
        hull_of_circles([fa, ft], points_per_circle),
        hull_of_circles([ra, rt], points_per_circle),
    )
