"""The estimator against the pymunk simulator's ground truth (robot_agent/drivers/sim).

An open-loop climb: flippers held at 0 rad, both belts at 0.05 m/s, on the
paper's 30° / 200 mm flight, until the robot has tipped onto the upper floor
(t ≈ 32 s). Metric: RMS and max error of pitch and roll against truth().

Truth pitch and roll are the elevations of body x and body y above the
horizontal (robot_agent/drivers/sim/truth.py), the same quantities the estimator gives.

The accelerometer bias (10 mg 1σ per axis) tilts the gravity reference by
≈0.57° 1σ, constantly, and no IMU-only filter can see it on the move. As the
agent does at arming, the robot first stands 2 s on the level lower floor and
the estimator learns the bias there (Estimator.calibrate_level); without that
step a large bias draw (seed 3) is a near-constant offset, checked as such.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from robot_agent.drivers.sim import Simulator
from robot_agent.estimation import Estimator
from shared.messages import ActuatorCommand
from shared.profiles import load_robot, load_stairs

ROBOT = load_robot("kenaf")
STAIRS = load_stairs("paper-30-200")
CLIMB_S = 36.0  # the robot is on the upper floor by ~32.5 s
SPEED = 0.05


STAND_S = 2.0  # standing still on the lower floor before the climb


def climb(seed, noise, heading_error_rad=0.0, calibrate=True):
    sim = Simulator(ROBOT, STAIRS, seed=seed, noise=noise)
    frame = sim.reset(seed, placement="ascend", flipper_rad=0.0, heading_error_rad=heading_error_rad)
    est = Estimator(ROBOT)
    est.set_stairs_incline(STAIRS.incline)
    still = ActuatorCommand(seq=0, stamp_s=0.0, track_left_mps=0.0, track_right_mps=0.0,
                            flipper_front_rad=0.0, flipper_rear_rad=0.0)
    for _ in range(int(round(STAND_S / sim.dt))):
        est.update(frame)
        frame = sim.step(still)
    if calibrate:
        assert est.calibrate_level(ROBOT.supervisor.level_tolerance) is None
    rows = []
    for k in range(int(round(CLIMB_S / sim.dt))):
        e = est.update(frame)
        tr = sim.truth()
        rows.append((
            e.pitch_rad, e.roll_rad, tr.pitch_rad,
            tr.roll_rad,
            math.nan if e.heading_error_rad is None else e.heading_error_rad, tr.heading_rad,
            tr.region == "flight", e.distance_m, tr.travel_m,
        ))
        cmd = ActuatorCommand(seq=k, stamp_s=sim.t, track_left_mps=SPEED, track_right_mps=SPEED,
                              flipper_front_rad=0.0, flipper_rear_rad=0.0)
        frame = sim.step(cmd)
    r = np.array(rows, dtype=float)
    assert sim.truth().region == "upper_floor"  # the climb happened
    assert np.degrees(r[:, 2]).max() > 28.0
    return {
        "pitch_err": np.degrees(r[:, 0] - r[:, 2]),
        "roll_err": np.degrees(r[:, 1] - r[:, 3]),
        "phi_est": r[:, 4], "phi_true": r[:, 5], "on_flight": r[:, 6] > 0,
        "distance": r[-1, 7], "travel": r[-1, 8],
    }


def rms(e):
    return float(np.sqrt(np.mean(e**2)))


def test_without_sensor_noise_the_filter_adds_little():
    # including the tip onto the upper floor (≈ 100 °/s, > 5 g spikes at touch-down)
    out = climb(3, "none")
    for e in (out["pitch_err"], out["roll_err"]):
        assert rms(e) <= 0.3 and np.abs(e).max() <= 1.0


@pytest.mark.parametrize("seed", [0, 3, 4, 5])
def test_default_noise_meets_the_acceptance_figures(seed):
    out = climb(seed, "default")
    e_p = math.degrees(ROBOT.controller.e_p)
    for e in (out["pitch_err"], out["roll_err"]):
        assert rms(e) <= 1.0 and np.abs(e).max() <= e_p
    # odometry counts belt travel: it overstates progress by the slip (up to ~15 % on the nosings)
    assert out["travel"] * 0.98 <= out["distance"] <= out["travel"] * 1.2


def test_without_level_calibration_a_large_accelerometer_bias_is_a_constant_offset():
    out = climb(3, "default", calibrate=False)
    for e in (out["pitch_err"], out["roll_err"]):
        assert float(np.std(e)) <= 0.3  # the filter's own error
        assert abs(float(np.mean(e))) <= 3 * math.degrees(ROBOT.imu.accel_bias / 9.80665)


def test_heading_error_on_the_flight_has_the_right_sign():
    # start yawed 6° left; open loop, the heading drifts but stays left
    out = climb(4, "default", heading_error_rad=math.radians(6.0))
    seen = out["on_flight"] & np.isfinite(out["phi_est"])
    assert seen.sum() > 0.8 * out["on_flight"].sum()  # observable on most of the flight
    est, true = np.degrees(out["phi_est"][seen]), np.degrees(out["phi_true"][seen])
    assert np.all(true > 0) and np.mean(est) > 0
    assert abs(np.mean(est) - np.mean(true)) < 0.3 * np.mean(true) + 1.0
