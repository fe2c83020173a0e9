"""Level calibration: the accelerometer bias learnt on the level floor at arming."""

import math

from robot_agent.estimation import Estimator
from shared.messages import SensorFrame
from shared.profiles import load_robot
from shared.units import G_MPS2

ROBOT = load_robot("kenaf")
DT = 1.0 / ROBOT.imu.rate
BIAS = (0.15, -0.1, 0.08)  # m/s², ≈ 15 mg, 10 mg, 8 mg


def frame(k, pitch_rad, bias=BIAS, gyro=(0.0, 0.0, 0.0)):
    f = (G_MPS2 * math.sin(pitch_rad), 0.0, G_MPS2 * math.cos(pitch_rad))
    return SensorFrame(seq=k, stamp_s=k * DT, accel_mps2=tuple(a + b for a, b in zip(f, bias)),
                       gyro_radps=gyro, track_left_m=0.0, track_right_m=0.0,
                       flipper_front_rad=0.0, flipper_rear_rad=0.0)


def stand(est, n, pitch_rad=0.0, **kw):
    for k in range(n):
        est.update(frame(k, pitch_rad, **kw))


def test_bias_learnt_on_the_level_floor_removes_the_tilt_error_on_the_slope():
    est = Estimator(ROBOT)
    stand(est, 400)
    assert math.degrees(abs(est.last.pitch_rad)) > 0.7  # the bias tilts the reference (15 mg ≈ 0.9°)
    assert est.calibrate_level(ROBOT.supervisor.level_tolerance) is None
    assert all(abs(a - b) < 0.01 for a, b in zip(est.accel_bias, BIAS))
    # pitch up to 30° in 3 s (body y points left: a nose-up rate reads negative on gyro y),
    # then stand on the slope; the bias rides along in the body frame
    rate = math.radians(30.0) / 3.0
    k0, n_ramp = 400, int(round(3.0 / DT))
    for i in range(n_ramp):
        est.update(frame(k0 + i, rate * (i + 1) * DT, gyro=(0.0, -rate, 0.0)))
    for k in range(k0 + n_ramp, k0 + n_ramp + 1000):
        est.update(frame(k, math.radians(30.0)))
    assert abs(math.degrees(est.last.pitch_rad) - 30.0) < 0.15


def test_refused_when_not_level_and_nothing_changes():
    est = Estimator(ROBOT)
    stand(est, 400, pitch_rad=math.radians(8.0))
    before = est.last
    reason = est.calibrate_level(ROBOT.supervisor.level_tolerance)
    assert reason is not None and "not level" in reason
    assert est.accel_bias == (0.0, 0.0, 0.0)
    assert est.last == before


def test_refused_while_moving():
    est = Estimator(ROBOT)
    stand(est, 400, gyro=(0.0, 0.2, 0.0))
    assert est.calibrate_level(ROBOT.supervisor.level_tolerance) == "robot not still"
    assert est.accel_bias == (0.0, 0.0, 0.0)


def test_refused_before_any_frame():
    assert Estimator(ROBOT).calibrate_level(0.1) == "no IMU data yet"
