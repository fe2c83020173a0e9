"""The Estimator as the agent uses it: one SensorFrame in, one Estimate out."""

from __future__ import annotations

import math

import msgspec
import numpy as np
import pytest

from shared.messages import SensorFrame
from shared.profiles import load_robot
from robot_agent.estimation import Estimate, Estimator

from test_estimation_synth import G, make_trajectory, slope_profile

ROBOT = load_robot("kenaf")
THETA_S = math.radians(30.0)
SPEED = 0.05


def belts(t):
    """Both belts at 0.05 m/s from t = 1 s, quantised like the encoders (m)."""
    res = ROBOT.encoders.track_resolution
    s = np.clip(t - 1.0, 0.0, None) * SPEED
    return np.floor(s / res) * res, np.floor(s / res) * res


def frames_for(tr):
    return tr.frames(tracks=belts(tr.t))


def run(est, frames):
    return [est.update(f) for f in frames]


def level_frame(t, seq=0, **changes):
    f = SensorFrame(
        seq=seq, stamp_s=t, accel_mps2=(0.0, 0.0, G), gyro_radps=(0.0, 0.0, 0.0),
        track_left_m=0.0, track_right_m=0.0, flipper_front_rad=0.1, flipper_rear_rad=-0.2,
    )
    return msgspec.structs.replace(f, **changes) if changes else f


@pytest.mark.parametrize("attitude", ["kalman", "madgwick"])
def test_a_climb_is_tracked(attitude):
    tr = make_trajectory(11, ROBOT.imu)
    out = run(Estimator(ROBOT, attitude=attitude), frames_for(tr))
    assert all(e.valid for e in out)
    ep = np.degrees([e.pitch_rad for e in out] - tr.pitch)
    er = np.degrees([e.roll_rad for e in out] - tr.roll)
    assert np.sqrt(np.mean(ep**2)) <= 1.0 and np.sqrt(np.mean(er**2)) <= 1.0
    assert np.abs(ep).max() <= 2.9 and np.abs(er).max() <= 2.9
    # pitch rate: the derivative of the true pitch (peaks near 16 °/s on the ramps)
    rate_err = np.degrees(np.array([e.pitch_rate_radps for e in out]) - np.gradient(tr.pitch, tr.t))
    assert np.sqrt(np.mean(rate_err**2)) < 0.5  # °/s
    # 32 s of belt travel at 0.05 m/s
    assert out[-1].distance_m == pytest.approx(SPEED * (tr.t[-1] - 1.0), abs=1e-3)
    assert out[-1].speed_mps == pytest.approx(SPEED, abs=0.004)
    assert out[-1].t_s == tr.t[-1]


def test_heading_error_is_reported_on_the_slope_only():
    # a body lying on a 30° flight, yawed 8° left the whole time
    tr = make_trajectory(12, ROBOT.imu, profile=slope_profile(30.0, 8.0), n_bumps=15)
    est = Estimator(ROBOT)
    est.set_stairs_incline(THETA_S)
    out = run(est, frames_for(tr))
    phi = [e.heading_error_rad for e in out]
    on_slope = (tr.t > 7.0) & (tr.t < 25.0)
    level = (tr.t < 2.5) | (tr.t > 30.0)
    assert all(phi[i] is None for i in np.flatnonzero(level))
    vals = np.degrees([phi[i] for i in np.flatnonzero(on_slope)])
    assert np.all(vals > 0)  # yawed left → positive
    assert abs(np.mean(vals) - 8.0) < 2.0  # error ≈ roll error / sin θs
    assert np.abs(vals - 8.0).max() < 4.0


def test_first_frame_sets_the_attitude():
    p = math.radians(25.0)
    e = Estimator(ROBOT).update(level_frame(0.0, accel_mps2=(G * math.sin(p), 0.0, G * math.cos(p))))
    assert e.valid and e.pitch_rad == pytest.approx(p, abs=1e-9)
    assert e.flipper_front_rad == 0.1 and e.flipper_rear_rad == -0.2


def test_mark_distance_zeroes_the_phase_distance():
    tr = make_trajectory(13, ROBOT.imu, duration_s=10.0, n_bumps=0)
    frames = frames_for(tr)
    est = Estimator(ROBOT)
    run(est, frames[:1000])  # 5 s: 4 s of travel = 0.2 m
    assert est.last.distance_m == pytest.approx(0.2, abs=1e-3)
    est.mark_distance()
    assert est.last.distance_m == 0.0
    run(est, frames[1000:1400])  # 2 s more
    assert est.last.distance_m == pytest.approx(0.1, abs=1e-3)


def test_bad_frames_change_nothing_and_are_flagged():
    tr = make_trajectory(14, ROBOT.imu, duration_s=6.0)
    frames = frames_for(tr)
    clean = run(Estimator(ROBOT), frames)[-1]
    est = Estimator(ROBOT)
    nan3 = (math.nan, 0.0, G)
    for i, f in enumerate(frames):
        if i % 50 == 25:
            bad = [
                None,
                msgspec.structs.replace(f, accel_mps2=nan3),
                msgspec.structs.replace(f, gyro_radps=(0.0, math.inf, 0.0)),
                msgspec.structs.replace(f, track_left_m=math.nan),
                msgspec.structs.replace(f, flipper_rear_rad=-math.inf),
                msgspec.structs.replace(f, stamp_s=math.nan),
            ][(i // 50) % 6]
            before = est.last
            e = est.update(bad)
            assert not e.valid
            assert msgspec.structs.replace(e, valid=before.valid) == before
        good = est.update(f)
        if i > 0:
            assert not est.update(f).valid  # the same stamp again: stale, skipped
    assert good == clean  # as if the bad frames had never come


def test_reset_forgets_frames_but_keeps_the_incline():
    est = Estimator(ROBOT)
    est.set_stairs_incline(THETA_S)
    tr = make_trajectory(15, ROBOT.imu, duration_s=4.0)
    run(est, frames_for(tr))
    est.reset()
    assert not est.last.valid and est.theta_s_rad == THETA_S
    e = est.update(level_frame(100.0))  # a stamp from before would be fine too: all forgotten
    assert e.valid and e.distance_m == 0.0 and e.pitch_rad == pytest.approx(0.0, abs=1e-12)


def test_bad_configuration_says_what_is_allowed():
    with pytest.raises(ValueError, match="allowed: kalman, madgwick"):
        Estimator(ROBOT, attitude="ekf")
    est = Estimator(ROBOT)
    for bad in (-0.1, math.pi / 2, math.nan):
        with pytest.raises(ValueError, match="expected 0 <= θs < π/2"):
            est.set_stairs_incline(bad)


def test_estimate_defaults_are_a_level_robot_at_rest():
    e = Estimate(pitch_rad=0.5)
    assert e.valid and e.heading_error_rad is None and e.distance_m == 0.0
    with pytest.raises(AttributeError):
        e.pitch_rad = 0.0


def test_no_attitude_until_a_frame_shows_gravity():
    est = Estimator(ROBOT)
    assert not est.update(level_frame(0.0, accel_mps2=(0.0, 0.0, 0.2))).valid  # free fall
    e = est.update(level_frame(0.005, accel_mps2=(0.0, G * math.sin(0.1), G * math.cos(0.1))))
    assert e.valid and e.roll_rad == pytest.approx(0.1, abs=1e-9)
