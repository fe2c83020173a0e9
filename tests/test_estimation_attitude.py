"""Attitude filters (Madgwick IMU, filterpy Kalman) against first-principles data.

Metric: RMS and max error of pitch and roll over a synthetic climb (see
test_estimation_synth.py). Acceptance (issue "Autonomy"): RMS ≤ 1°, max ≤
e_p = 2.9° under the kenaf profile's noise model, with step-edge impacts.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from shared.messages import SensorFrame
from shared.profiles import load_robot
from robot_agent.estimation import DEFAULT_ATTITUDE_FILTER, KalmanAttitude, MadgwickAttitude
from robot_agent.estimation.madgwick import madgwick_imu_step, quat_from_tilt, tilt_from_quat
from robot_agent.estimation.tilt import accel_trust, tilt_from_specific_force

from test_estimation_synth import G, make_trajectory

ROBOT = load_robot("kenaf")
IMU = ROBOT.imu
E_P_DEG = math.degrees(ROBOT.controller.e_p)
FILTERS = {"madgwick": lambda imu=IMU: MadgwickAttitude(), "kalman": lambda imu=IMU: KalmanAttitude(imu)}


def frame(t, accel, gyro=(0.0, 0.0, 0.0), seq=0):
    return SensorFrame(
        seq=seq, stamp_s=t, accel_mps2=tuple(accel), gyro_radps=tuple(gyro),
        track_left_m=0.0, track_right_m=0.0, flipper_front_rad=0.0, flipper_rear_rad=0.0,
    )


def errors_deg(filt, tr):
    out = np.array([filt.update(f) for f in tr.frames()])
    return np.degrees(out[:, 0] - tr.pitch), np.degrees(out[:, 1] - tr.roll)


def rms(e):
    return float(np.sqrt(np.mean(e**2)))


# ---------------------------------------------------------------- signs and initialisation


@pytest.mark.parametrize("name", FILTERS)
def test_nose_up_is_positive_pitch_left_up_is_positive_roll(name):
    # at rest nose up by 20°: the reaction to gravity has +x component g sin 20°
    p = math.radians(20.0)
    pitch, roll = FILTERS[name]().update(frame(0.0, (G * math.sin(p), 0.0, G * math.cos(p))))
    assert pitch == pytest.approx(p, abs=1e-9) and roll == pytest.approx(0.0, abs=1e-9)
    # left side up by 10°: +y reads +g sin 10°
    r = math.radians(10.0)
    pitch, roll = FILTERS[name]().update(frame(0.0, (0.0, G * math.sin(r), G * math.cos(r))))
    assert roll == pytest.approx(r, abs=1e-9) and pitch == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("name", FILTERS)
def test_first_sample_sets_the_attitude_at_once(name):
    # robot starts on the slope (30° up, 5° left up): no convergence from level
    up = np.array([math.sin(math.radians(30.0)), math.sin(math.radians(5.0))])
    up = np.append(up, math.sqrt(1.0 - up @ up))
    f = G * up + np.array([0.05, -0.03, 0.02])  # + a realistic accelerometer error
    pitch, roll = FILTERS[name]().update(frame(0.0, f))
    assert math.degrees(pitch) == pytest.approx(30.0, abs=0.5)
    assert math.degrees(roll) == pytest.approx(5.0, abs=0.5)


def test_gyro_only_step_integrates_the_rate():
    # 10°/s about −y (nose up) for 1 s with no accelerometer pull: +10° pitch
    q = quat_from_tilt(0.0, 0.0)
    for _ in range(200):
        q = madgwick_imu_step(q, (0.0, -math.radians(10.0), 0.0), (0.0, 0.0, G), beta=0.0, dt=0.005)
    pitch, roll = tilt_from_quat(q)
    assert math.degrees(pitch) == pytest.approx(10.0, abs=1e-6)
    assert roll == pytest.approx(0.0, abs=1e-9)


def test_gradient_step_pulls_towards_the_accelerometer():
    # estimate level, accelerometer says nose up 5°: one step moves pitch up by ≤ 2β·dt
    beta, dt = 0.02, 0.005
    q = madgwick_imu_step(quat_from_tilt(0.0, 0.0), (0.0, 0.0, 0.0),
                          (G * math.sin(0.0873), 0.0, G * math.cos(0.0873)), beta, dt)
    pitch, _ = tilt_from_quat(q)
    assert 0.0 < pitch <= 2 * beta * dt + 1e-12


def test_tilt_needs_gravity_and_trust_halves_at_the_tolerance():
    assert tilt_from_specific_force((0.0, 0.0, 0.1)) is None  # free fall
    assert accel_trust((0.0, 0.0, G), G, 0.5) == pytest.approx(1.0)
    assert accel_trust((0.0, 0.0, G + 0.5), G, 0.5) == pytest.approx(0.5)
    assert accel_trust((0.0, 0.0, G + 5.0), G, 0.5) < 0.01


@pytest.mark.parametrize("name", FILTERS)
def test_non_finite_or_stale_samples_change_nothing(name):
    filt = FILTERS[name]()
    level = (0.0, 0.0, G)
    filt.update(frame(0.0, level))
    filt.update(frame(0.005, level, (0.01, -0.02, 0.0)))
    before = filt.attitude()
    assert filt.update(frame(0.010, (math.nan, 0.0, G))) == before
    assert filt.update(frame(0.010, level, (math.inf, 0.0, 0.0))) == before
    assert filt.update(frame(0.005, (5.0, 0.0, 8.0))) == before  # stamp did not advance


# ---------------------------------------------------------------- accuracy on synthetic climbs

SEEDS = range(5)


@pytest.mark.parametrize("name", FILTERS)
@pytest.mark.parametrize("seed", SEEDS)
def test_climb_with_bumps_meets_the_acceptance_figures(name, seed):
    tr = make_trajectory(seed, IMU, n_bumps=25, bump_mps2=(2.0, 5.0))
    ep, er = errors_deg(FILTERS[name](), tr)
    assert rms(ep) <= 1.0 and rms(er) <= 1.0, (rms(ep), rms(er))
    assert np.abs(ep).max() <= E_P_DEG and np.abs(er).max() <= E_P_DEG


@pytest.mark.parametrize("name", FILTERS)
def test_an_impact_across_gravity_barely_moves_the_attitude(name):
    # standing level, a 5 m/s² forward jolt for 0.1 s (‖f‖ changes by only ~1.2 m/s²):
    # the raw accelerometer tilt is off by 27°, the filter by well under a degree
    filt = FILTERS[name]()
    worst = 0.0
    for k in range(400):
        t = k * 0.005
        a = 5.0 * math.sin(math.pi * (t - 1.0) / 0.1) if 1.0 <= t <= 1.1 else 0.0
        pitch, roll = filt.update(frame(t, (a, 0.0, G)))
        worst = max(worst, abs(math.degrees(pitch)))
    assert worst < 0.5


def test_kalman_learns_the_gyro_bias():
    errs = []
    for seed in range(3):
        tr = make_trajectory(200 + seed, IMU)
        kf = KalmanAttitude(IMU)
        for f in tr.frames():
            kf.update(f)
        errs.append(np.degrees(np.array(kf.gyro_bias()) - tr.gyro_bias[-1]))
        # x and y are observed through pitch and roll all the time
        assert abs(errs[-1][0]) < 0.1 and abs(errs[-1][1]) < 0.05  # °/s, vs 0.3 °/s 1σ
    # z only once tilted (yaw turns pitch into roll on the slope): partly learnt
    assert np.sqrt(np.mean(np.array(errs)[:, 2] ** 2)) < math.degrees(IMU.gyro_bias)


def _mean_rms(name, imu_data, seeds):
    out = []
    for seed in seeds:
        tr = make_trajectory(seed, imu_data)
        ep, er = errors_deg(FILTERS[name](), tr)
        out.append(rms(np.concatenate([ep, er])))
    return float(np.mean(out))


def test_default_filter_is_the_better_one_on_the_same_data():
    # docs/estimation.md: Kalman is the default. With the profile's noise both are
    # limited by the accelerometer bias (no tilt filter can see it), so they tie;
    # without it, what the filter itself adds is clearly smaller for the Kalman one
    assert DEFAULT_ATTITUDE_FILTER == "kalman"
    seeds = range(100, 104)
    assert _mean_rms("kalman", IMU, seeds) <= 1.05 * _mean_rms("madgwick", IMU, seeds)
    unbiased = dataclasses.replace(IMU, accel_bias=0.0)
    assert _mean_rms("kalman", unbiased, seeds) < 0.85 * _mean_rms("madgwick", unbiased, seeds)


def test_windowed_correction_is_the_same_filter_as_one_update_per_frame():
    # docs: updating at 50 Hz with the window's fused innovation changes nothing that
    # matters (the gate sees the fused innovation, so bumps are handled a little differently)
    tr = make_trajectory(21, IMU)
    per_frame = np.array([errors_deg(KalmanAttitude(IMU, correct_every=1), tr)]).squeeze()
    windowed = np.array([errors_deg(KalmanAttitude(IMU), tr)]).squeeze()
    assert np.abs(per_frame - windowed).max() < 0.25  # °
    for axis in range(2):
        assert rms(windowed[axis]) == pytest.approx(rms(per_frame[axis]), abs=0.03)
