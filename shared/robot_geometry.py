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
