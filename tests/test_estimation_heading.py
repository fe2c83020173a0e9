"""Heading error ϕ from roll on the slope (eq. 8 with our sign), tested against
the geometry of a body lying on an inclined plane, built here from its axes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robot_agent.estimation.heading import body_tilt, heading_error

TOL = math.radians(5.8)


def on_slope(theta_s, phi):
    """(pitch, roll) of a body lying on a plane rising at θs along world x,
    yawed by ϕ (+ = left) from the uphill fall line. Built from the axes:
    u = uphill fall line, v = level across the flight (left), body x = cos ϕ u
    + sin ϕ v, body y = −sin ϕ u + cos ϕ v; pitch/roll = angle of x/y above
    the horizontal."""
    u = np.array([math.cos(theta_s), 0.0, math.sin(theta_s)])
    v = np.array([0.0, 1.0, 0.0])
    x_b = math.cos(phi) * u + math.sin(phi) * v
    y_b = -math.sin(phi) * u + math.cos(phi) * v
    return math.asin(x_b[2]), math.asin(y_b[2])


def test_yawed_left_on_the_slope_is_positive():
    pitch, roll = on_slope(math.radians(30), math.radians(10))
    assert roll < 0  # yawed left going uphill, the right side is the high side
    phi = heading_error(pitch, roll, math.radians(30), TOL)
    assert phi is not None and phi > 0
    assert math.degrees(phi) == pytest.approx(10.0, abs=1e-9)


@pytest.mark.parametrize("theta_s_deg", [20.0, 30.0, 45.0])
@pytest.mark.parametrize("phi_deg", [-25.0, -8.0, -1.0, 0.0, 3.0, 15.0, 25.0])
def test_recovers_the_heading_of_a_body_on_the_slope(theta_s_deg, phi_deg):
    theta_s = math.radians(theta_s_deg)
    pitch, roll = on_slope(theta_s, math.radians(phi_deg))
    # the body's tilt is θs whatever its heading: that is what makes ϕ observable
    assert body_tilt(pitch, roll) == pytest.approx(theta_s, abs=1e-12)
    phi = heading_error(pitch, roll, theta_s, TOL)
    assert math.degrees(phi) == pytest.approx(phi_deg, abs=1e-9)


def test_off_the_slope_it_is_not_observable():
    theta_s = math.radians(30)
    assert heading_error(0.0, math.radians(3), theta_s, TOL) is None  # level floor, rolled
    assert heading_error(math.radians(12), 0.0, theta_s, TOL) is None  # pitching up, not yet on
    assert heading_error(-math.radians(30), 0.0, theta_s, TOL) is None  # nose down
    pitch, roll = on_slope(theta_s, 0.1)
    assert heading_error(pitch, roll, 0.0, TOL) is None  # no stairs known


def test_near_the_slope_it_is_clipped_not_an_error():
    # roll a little beyond what the incline allows: ϕ saturates at ±90°, stays finite
    phi = heading_error(math.radians(2.0), math.radians(-30.5), math.radians(30), TOL)
    assert phi == pytest.approx(math.pi / 2)
    phi = heading_error(math.radians(2.0), math.radians(30.5), math.radians(30), TOL)
    assert phi == pytest.approx(-math.pi / 2)
