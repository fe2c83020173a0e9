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


def test_refused_while_turning_steadily():
    est = Estimator(ROBOT)
    stand(est, 400, gyro=(0.0, 0.2, 0.0))  # 11.5°/s: no believable gyro bias (1σ 0.3°/s)
    reason = est.calibrate_level(ROBOT.supervisor.level_tolerance)
    assert reason is not None and reason.startswith("robot not still: gyro y reads 11.46°/s")
    assert est.accel_bias == (0.0, 0.0, 0.0)


def test_refused_while_pitching_slowly_with_the_tracks_still():
    # a robot rocked nose-up at 1°/s (a person lifting it): gravity turns under the IMU
    est = Estimator(ROBOT)
    rate = math.radians(1.0)
    for k in range(400):
        est.update(frame(k, rate * k * DT, gyro=(0.0, -rate, 0.0)))
    reason = est.calibrate_level(ROBOT.supervisor.level_tolerance)
    assert reason is not None and reason.startswith("robot not still: accelerometer x drifted")
    assert est.accel_bias == (0.0, 0.0, 0.0)


def test_refused_too_early():
    est = Estimator(ROBOT)
    stand(est, 10)  # 50 ms of samples
    reason = est.calibrate_level(ROBOT.supervisor.level_tolerance)
    assert reason is not None and reason.startswith("too few IMU samples")


# ------------------------------------------------------------ against the simulator's sensor models


def _sim_frames(noise: str, seed: int, seconds: float, speed_mps: float = 0.0):
    from robot_agent.drivers.sim import Simulator
    from robot_agent.drivers.sim import openloop as ol
    from shared.messages import ActuatorCommand
    from shared.profiles import load_stairs

    sim = Simulator(ROBOT, load_stairs("paper-30-200"), seed=seed, noise=noise)
    first = sim.reset(gap_m=1.0, flipper_rad=ol.in_line_angles(ROBOT))
    front, rear = ol.in_line_angles(ROBOT)
    cmd = ActuatorCommand(seq=0, stamp_s=0.0, track_left_mps=speed_mps, track_right_mps=speed_mps,
                          flipper_front_rad=front, flipper_rear_rad=rear)
    return [first] + [sim.step(cmd) for _ in range(round(seconds / sim.dt))]


def test_a_still_robot_calibrates_under_harsh_noise_on_every_seed():
    # harsh = 3x every noise figure of the profile (white, biases, walks): the thresholds
    # come from the profile's figures with factors that leave a 3x sensor 5σ from a refusal
    for seed in range(20):
        est = Estimator(ROBOT)
        for f in _sim_frames("harsh", seed, 0.5):  # the lockstep operator arms at 0.5 s
            est.update(f)
        assert est.calibrate_level(ROBOT.arming_tilt_limit()) is None, seed
        assert abs(math.degrees(est.last.pitch_rad)) < 1e-9


def test_a_robot_driving_slowly_on_the_floor_is_refused_even_with_a_quiet_imu():
    # 1 cm/s, steady: the IMU barely sees it, the track encoders do
    est = Estimator(ROBOT)
    for f in _sim_frames("none", 0, 1.5, speed_mps=0.01):
        est.update(f)
    reason = est.calibrate_level(ROBOT.supervisor.level_tolerance)
    assert reason is not None and reason.startswith("robot not still: left track moved")
    assert est.accel_bias == (0.0, 0.0, 0.0)


def test_a_robot_vibrating_on_its_tracks_is_refused():
    # shaking at 8 Hz with 0.4 m/s² on x (driving over grating, a running engine next to it)
    est = Estimator(ROBOT)
    for k in range(400):
        shake = 0.4 * math.sin(2.0 * math.pi * 8.0 * k * DT)
        est.update(frame(k, 0.0, bias=(BIAS[0] + shake, BIAS[1], BIAS[2])))
    reason = est.calibrate_level(ROBOT.supervisor.level_tolerance)
    assert reason is not None and reason.startswith("robot not still: accelerometer x varies")


def test_refused_before_any_frame():
    assert Estimator(ROBOT).calibrate_level(0.1) == "no IMU data yet"
