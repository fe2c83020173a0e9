"""Track odometry against belt motion built in the test: quantised encoder
counts of a known speed profile, with and without slip."""

from __future__ import annotations

import math

import numpy as np
import pytest

from shared.profiles import load_robot
from robot_agent.estimation import TrackOdometry

ROBOT = load_robot("kenaf")
TREAD = ROBOT.geometry.tread
RES = ROBOT.encoders.track_resolution
RATE = ROBOT.encoders.rate
DT = 1.0 / RATE


def counts(travel_m):
    """What an encoder reports: whole counts of the belt travel."""
    return np.floor(np.asarray(travel_m) / RES) * RES


def run(odo, t, left, right):
    return np.array([odo.update(float(a), float(b), float(c)) for a, b, c in zip(t, left, right)])


def drive(duration_s, speed_of_t, yaw_rate_of_t=lambda t: 0.0 * t, slip=(0.0, 0.0)):
    """Belt counts for a body moving at speed_of_t (m/s) turning at yaw_rate_of_t
    (rad/s); each belt's count overstates its ground travel by its slip share."""
    t = np.arange(int(round(duration_s * RATE)) + 1) * DT
    v = speed_of_t(t)
    w = yaw_rate_of_t(t)
    s_true = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * DT)])
    heading = np.concatenate([[0.0], np.cumsum(0.5 * (w[1:] + w[:-1]) * DT)])
    left_ground = s_true - 0.5 * TREAD * heading
    right_ground = s_true + 0.5 * TREAD * heading
    left = counts(left_ground * (1 + slip[0]) + 0.123)  # encoders do not start at zero
    right = counts(right_ground * (1 + slip[1]) - 0.456)
    return t, left, right, s_true, v


def test_constant_speed_distance_and_speed():
    t, left, right, s_true, v = drive(20.0, lambda t: np.full_like(t, 0.05))
    out = run(TrackOdometry(TREAD, RES), t, left, right)
    assert out[-1, 0] == pytest.approx(s_true[-1], abs=0.5e-3)  # 1 m travelled, within half a mm
    settled = t > 1.0
    assert np.abs(out[settled, 1] - 0.05).max() < 0.005  # speed within 5 mm/s
    assert np.abs(out[settled, 2]).max() < 0.01  # no turning seen


def test_speed_follows_a_step_within_half_a_second():
    t, left, right, s_true, v = drive(4.0, lambda t: np.where(t < 1.0, 0.0, 0.05))
    out = run(TrackOdometry(TREAD, RES), t, left, right)
    assert abs(out[t.searchsorted(0.95), 1]) < 0.005  # still at rest before the step
    late = t >= 1.5
    assert np.abs(out[late, 1] - 0.05).max() < 0.0025
    assert np.abs(out[:, 0] - s_true).max() < 2e-3


def test_slip_makes_distance_overstate_travel_by_the_slip_share():
    # 4 % belt slip on both tracks: odometry measures belt travel, not ground travel
    slip = 0.04
    t, left, right, s_true, v = drive(20.0, lambda t: np.full_like(t, 0.05), slip=(slip, slip))
    out = run(TrackOdometry(TREAD, RES), t, left, right)
    assert out[-1, 0] == pytest.approx((1 + slip) * s_true[-1], abs=0.5e-3)
    assert out[-1, 0] - s_true[-1] > 0.9 * slip * s_true[-1]  # what it cannot know
    assert out[-1, 1] == pytest.approx((1 + slip) * 0.05, abs=0.003)


def test_yaw_rate_from_the_belt_difference_is_positive_turning_left():
    w = math.radians(5.0)  # turning left: the right belt runs faster
    t, left, right, _, _ = drive(5.0, lambda t: np.full_like(t, 0.05), lambda t: np.full_like(t, w))
    assert right[-1] - right[0] > left[-1] - left[0]
    out = run(TrackOdometry(TREAD, RES), t, left, right)
    assert np.abs(out[t > 0.2, 2] - w).max() < 0.005
    t, left, right, _, _ = drive(5.0, lambda t: np.full_like(t, 0.05), lambda t: np.full_like(t, -w))
    out = run(TrackOdometry(TREAD, RES), t, left, right)
    assert out[-1, 2] == pytest.approx(-w, abs=0.005)


def test_backward_driving_gives_negative_distance_and_speed():
    t, left, right, s_true, _ = drive(10.0, lambda t: np.full_like(t, -0.05))
    out = run(TrackOdometry(TREAD, RES), t, left, right)
    assert out[-1, 0] == pytest.approx(-0.5, abs=1e-3)
    assert out[-1, 1] == pytest.approx(-0.05, abs=0.003)


def test_bad_samples_are_ignored():
    odo = TrackOdometry(TREAD, RES)
    odo.update(0.0, 1.0, 1.0)
    odo.update(0.005, 1.0005, 1.0005)
    before = (odo.distance_m(), odo.speed_mps(), odo.yaw_rate_radps)
    assert odo.update(0.010, math.nan, 1.0) == before
    assert odo.update(0.010, 1.0, math.inf) == before
    assert odo.update(0.005, 5.0, 5.0) == before  # stamp did not advance
    d, s, _ = odo.update(0.010, 1.001, 1.001)
    assert d == pytest.approx(0.001, abs=1e-4)


def test_float_filter_is_the_filterpy_filter_through_jitter_and_a_dropout():
    # the documented model run the plain way (tests/estimation_reference.py: filterpy's predict
    # + update every frame, Q_discrete_white_noise for each frame's own period)
    from estimation_reference import ReferenceOdometry

    t, left, right, _, _ = drive(6.0, lambda t: 0.05 + 0.03 * np.sin(2 * np.pi * 0.5 * t))
    t = t + np.random.default_rng(7).uniform(-50e-6, 50e-6, len(t))  # a driver's own clock
    keep = np.ones(len(t), bool)
    keep[400:410] = False  # a 50 ms dropout: one longer frame period, then back
    t, left, right = t[keep], left[keep], right[keep]
    odo = TrackOdometry(TREAD, RES, accel_sigma_mps2=0.2)
    ref = ReferenceOdometry(TREAD, RES, accel_sigma_mps2=0.2)
    for a, b, c in zip(t, left, right):
        odo.update(float(a), float(b), float(c))
        ref.update(float(a), float(b), float(c))
        assert np.abs(np.array(odo.state()) - ref.state()).max() < 1e-9  # m, m/s
        P = ref.covariance()
        sd = np.sqrt(np.diag(P))
        assert (np.abs(np.array(odo.covariance()) - P) / np.outer(sd, sd)).max() < 1e-9  # relative to σ
