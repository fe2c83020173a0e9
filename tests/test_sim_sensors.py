"""Sensor models against ground truth and physics: the accelerometer's specific force,
the gyroscope's body rates, encoder counts and slip, noise figures, determinism and the
fault-injection hooks."""

from __future__ import annotations

import math
import statistics

import msgspec
import pytest

from robot_agent.drivers.sim import Simulator
from robot_agent.drivers.sim import openloop as ol
from shared.messages import ActuatorCommand, SensorFrame
from shared.profiles import load_robot, load_stairs
from shared.units import G_MPS2

ROBOT = load_robot("kenaf")
STAIRS = load_stairs("paper-30-200")
IN_LINE = ol.in_line_angles(ROBOT)


def command(v_left: float, v_right: float, theta_f: float = IN_LINE[0], theta_r: float = IN_LINE[1]) -> ActuatorCommand:
    return ActuatorCommand(
        seq=0,
        stamp_s=0.0,
        track_left_mps=v_left,
        track_right_mps=v_right,
        flipper_front_rad=theta_f,
        flipper_rear_rad=theta_r,
    )


def frames_for(sim: Simulator, cmd: ActuatorCommand, seconds: float) -> list[SensorFrame | None]:
    return [sim.step(cmd) for _ in range(round(seconds / sim.dt))]


def mean_axis(frames: list[SensorFrame], field: str, i: int) -> float:
    return statistics.fmean(getattr(f, field)[i] for f in frames)


# ------------------------------------------------------------ IMU


def test_standing_still_the_accelerometer_reads_plus_g_on_body_z():
    sim = Simulator(ROBOT, STAIRS, seed=3, noise="default")
    sim.reset(gap_m=1.0, flipper_rad=IN_LINE)
    frames = frames_for(sim, command(0.0, 0.0), 1.0)
    bias_3sigma = 3 * ROBOT.imu.accel_bias + 0.01  # the mean keeps the constant bias
    assert mean_axis(frames, "accel_mps2", 2) == pytest.approx(G_MPS2, abs=bias_3sigma)
    assert mean_axis(frames, "accel_mps2", 0) == pytest.approx(0.0, abs=bias_3sigma)
    assert mean_axis(frames, "accel_mps2", 1) == pytest.approx(0.0, abs=bias_3sigma)
    for i in range(3):
        assert mean_axis(frames, "gyro_radps", i) == pytest.approx(0.0, abs=3 * ROBOT.imu.gyro_bias + 1e-3)


def test_without_noise_the_imu_at_rest_is_exactly_gravity_and_no_rotation():
    sim = Simulator(ROBOT, STAIRS, seed=3, noise="none")
    sim.reset(gap_m=1.0, flipper_rad=IN_LINE)
    frames = frames_for(sim, command(0.0, 0.0), 1.0)
    for f in frames:
        assert f.accel_mps2 == pytest.approx((0.0, 0.0, G_MPS2), abs=0.02)
        assert f.gyro_radps == pytest.approx((0.0, 0.0, 0.0), abs=1e-3)


def test_white_noise_has_the_profile_density_times_root_rate():
    sim = Simulator(ROBOT, STAIRS, seed=4, noise="default")
    sim.reset(gap_m=1.0, flipper_rad=IN_LINE)
    frames = frames_for(sim, command(0.0, 0.0), 4.0)
    expected_accel = ROBOT.imu.accel_noise_density * math.sqrt(ROBOT.imu.rate)
    expected_gyro = ROBOT.imu.gyro_noise_density * math.sqrt(ROBOT.imu.rate)
    for i in range(3):
        assert statistics.stdev(f.accel_mps2[i] for f in frames) == pytest.approx(expected_accel, rel=0.15)
        assert statistics.stdev(f.gyro_radps[i] for f in frames) == pytest.approx(expected_gyro, rel=0.15)


def test_harsh_noise_is_three_times_the_default_error_for_the_same_seed():
    truths, errors = {}, {}
    for preset in ("none", "default", "harsh"):
        sim = Simulator(ROBOT, STAIRS, seed=11, noise=preset)
        sim.reset(gap_m=1.0, flipper_rad=IN_LINE)
        truths[preset] = frames_for(sim, command(0.0, 0.0), 0.5)
    for preset in ("default", "harsh"):
        errors[preset] = [
            a - b for f, g in zip(truths[preset], truths["none"]) for a, b in zip(f.accel_mps2 + f.gyro_radps, g.accel_mps2 + g.gyro_radps)
        ]
    for d, h in zip(errors["default"], errors["harsh"]):
        assert h == pytest.approx(3.0 * d, rel=1e-6, abs=1e-12)
    assert max(abs(d) for d in errors["default"]) > 0.0


def test_unknown_noise_preset_is_refused_with_the_allowed_ones():
    with pytest.raises(ValueError, match="'none', 'default', 'harsh'"):
        Simulator(ROBOT, STAIRS, noise="loud")


@pytest.fixture(scope="module")
def yawed_climb():
    """Open-loop climb, noise off, yawed 6° left: frames and truth side by side."""
    sim = Simulator(ROBOT, STAIRS, seed=5, noise="none")
    sim.reset(heading_error_rad=math.radians(6.0))
    fn = ol.ascent_script(ROBOT, IN_LINE)
    pairs = []
    for _ in range(round(30.0 / sim.dt)):
        speed, tf, tr = fn(sim.t, sim.truth())
        frame = sim.step(command(speed, speed, tf, tr))
        pairs.append((frame, sim.truth()))
    return pairs


def normal_climbing(pairs):
    return [(f, t) for f, t in pairs if t.region == "flight" and t.steps_passed >= 2]


def test_accelerometer_gives_the_true_pitch_on_the_flight(yawed_climb):
    window = normal_climbing(yawed_climb)
    assert len(window) > 200
    errors = []
    for f, t in window:
        ax, ay, az = f.accel_mps2
        errors.append(math.asin(ax / math.sqrt(ax * ax + ay * ay + az * az)) - t.pitch_rad)
    assert abs(statistics.fmean(errors)) < math.radians(0.3)
    # Body x rises asin(sin θs cos ϕ): a yawed robot climbs the fall line's component only.
    pitch = statistics.fmean(t.pitch_rad for _f, t in window)
    expected = math.asin(math.sin(STAIRS.incline) * math.cos(statistics.fmean(t.heading_rad for _f, t in window)))
    assert pitch == pytest.approx(expected, abs=math.radians(1.0))


def test_yawed_left_on_the_slope_the_left_side_is_low(yawed_climb):
    window = normal_climbing(yawed_climb)
    for _f, t in window:
        assert t.heading_rad > 0.0  # still yawed left (no controller)
        assert t.roll_rad < 0.0  # left side down: the body's left axis points a little downhill
    f_roll = [math.asin(f.accel_mps2[1] / math.dist((0, 0, 0), f.accel_mps2)) for f, _t in window]
    t_roll = [t.roll_rad for _f, t in window]
    assert statistics.fmean(f_roll) == pytest.approx(statistics.fmean(t_roll), abs=math.radians(0.2))
    # geometry.md: sin θR = −sin ϕ sin θs on the slope.
    heading = statistics.fmean(t.heading_rad for _f, t in window)
    expected = math.asin(-math.sin(heading) * math.sin(STAIRS.incline))
    assert statistics.fmean(t_roll) == pytest.approx(expected, abs=math.radians(0.3))


def test_yawed_climb_drifts_left_by_travel_times_tan_heading(yawed_climb):
    final = yawed_climb[-1][1]
    assert final.lateral_m > 0.05  # about 1.3 m of travel at 6° to the left
    assert final.lateral_m == pytest.approx(final.travel_m * math.tan(math.radians(6.0)), rel=0.02)


def test_gyro_integrates_to_the_pitch_change_while_pitching_up(yawed_climb):
    # Nose-up reads as negative gyro y (right-hand rule about the left-pointing axis); with a
    # heading ϕ the pitch rate splits into −θ̇p (sin ϕ, cos ϕ, 0) in the body frame.
    start = next(i for i, (_f, t) in enumerate(yawed_climb) if t.pitch_rad > math.radians(2.0))
    end = next(i for i, (_f, t) in enumerate(yawed_climb) if t.pitch_rad > math.radians(25.0))
    dt = 1.0 / ROBOT.imu.rate
    integral = sum(
        -(f.gyro_radps[1] * math.cos(t.heading_rad) + f.gyro_radps[0] * math.sin(t.heading_rad)) * dt
        for f, t in yawed_climb[start + 1 : end + 1]
    )
    sagittal = [math.asin(math.sin(t.pitch_rad) / math.cos(t.heading_rad)) for _f, t in (yawed_climb[start], yawed_climb[end])]
    assert integral == pytest.approx(sagittal[1] - sagittal[0], abs=math.radians(0.5))


def test_gyro_z_reads_the_turn_rate():
    sim = Simulator(ROBOT, STAIRS, seed=6, noise="none")
    sim.reset(gap_m=2.0, flipper_rad=IN_LINE)
    frames = frames_for(sim, command(0.05, -0.05), 1.0)[40:]  # turning right, after the ramp
    assert mean_axis(frames, "gyro_radps", 2) == pytest.approx(-0.1 / ROBOT.geometry.tread, rel=0.01)


# ------------------------------------------------------------ encoders


def test_track_encoders_count_the_belt_travel_in_whole_counts():
    sim = Simulator(ROBOT, STAIRS, seed=2, noise="none")
    sim.reset(gap_m=3.0, flipper_rad=IN_LINE)
    frames = frames_for(sim, command(0.05, 0.05), 5.0)
    res = ROBOT.encoders.track_resolution
    last = frames[-1]
    belt = sim.truth().belt_travel_m
    for reading in (last.track_left_m, last.track_right_m):
        assert reading / res == pytest.approx(round(reading / res), abs=1e-6)
        assert belt - res - 1e-9 <= reading <= belt + 1e-9
    assert sim.truth().travel_m == pytest.approx(belt, rel=0.02)  # flat floor: hardly any slip


def test_track_slip_makes_odometry_disagree_with_the_true_travel():
    sim = Simulator(ROBOT, STAIRS, seed=9, noise="default")
    sim.reset(gap_m=3.0, flipper_rad=IN_LINE)
    frames = frames_for(sim, command(0.1, 0.1), 8.0)
    last, truth = frames[-1], sim.truth()
    assert last.track_left_m != pytest.approx(last.track_right_m, abs=2 * ROBOT.encoders.track_resolution)
    for reading in (last.track_left_m, last.track_right_m):
        factor = reading / truth.belt_travel_m - 1.0
        assert abs(factor) < 4 * ROBOT.encoders.track_slip
        assert abs(factor) > 0.0


def test_flipper_encoders_are_quantised_to_their_resolution():
    sim = Simulator(ROBOT, STAIRS, seed=2, noise="none")
    sim.reset(gap_m=1.0)
    frames = frames_for(sim, command(0.0, 0.0, 0.3, 0.7), 1.0)
    res = ROBOT.encoders.flipper_resolution
    truth = sim.truth()
    for reading, true in ((frames[-1].flipper_front_rad, truth.flipper_front_rad), (frames[-1].flipper_rear_rad, truth.flipper_rear_rad)):
        assert reading / res == pytest.approx(round(reading / res), abs=1e-6)
        assert abs(reading - true) <= res / 2 + 1e-9


# ------------------------------------------------------------ determinism


def stream(seed: int, noise: str = "default") -> list[SensorFrame]:
    sim = Simulator(ROBOT, STAIRS, seed=0, noise=noise)
    out = [sim.reset(seed, flipper_rad=IN_LINE)]
    cmds = [command(0.08, 0.05)] * 100 + [command(0.0, 0.0, 0.5, 0.2)] * 100
    out += [sim.step(c) for c in cmds]
    return out


def encoded(frames: list[SensorFrame]) -> list[bytes]:
    return [msgspec.msgpack.encode(f) for f in frames]


def test_same_seed_gives_a_bit_identical_sensor_stream():
    assert encoded(stream(42)) == encoded(stream(42))


def test_another_seed_gives_different_noise():
    a, b = encoded(stream(42)), encoded(stream(43))
    assert sum(x != y for x, y in zip(a, b)) > 190


def test_without_noise_the_seed_changes_no_value():
    # Every draw is scaled by the preset; only the sign of a zero may differ (0·(−n) = −0.0).
    assert stream(1, "none") == stream(2, "none")


def test_reset_rebuilds_the_same_episode():
    sim = Simulator(ROBOT, STAIRS, seed=5)
    first = [msgspec.msgpack.encode(f) for f in [sim.reset()] + frames_for(sim, command(0.05, 0.05), 0.5)]
    again = [msgspec.msgpack.encode(f) for f in [sim.reset(5)] + frames_for(sim, command(0.05, 0.05), 0.5)]
    assert first == again


# ------------------------------------------------------------ fault hooks


def test_imu_dropout_produces_no_frames_for_its_duration():
    sim = Simulator(ROBOT, STAIRS, seed=1, noise="none")
    sim.reset(gap_m=1.0)
    sim.inject_imu_dropout(0.1, 0.05)
    frames = frames_for(sim, command(0.0, 0.0), 0.3)
    missing = [i for i, f in enumerate(frames) if f is None]
    periods = round(0.05 / sim.dt)
    assert len(missing) == periods
    assert missing == list(range(missing[0], missing[0] + periods))
    before, after = frames[missing[0] - 1], frames[missing[-1] + 1]
    assert before.stamp_s < 0.1 <= after.stamp_s - 0.05 + 1e-9
    assert after.seq - before.seq == periods + 1  # the gap shows in seq


def test_latency_delivers_old_frames_with_their_own_stamps():
    sim = Simulator(ROBOT, STAIRS, seed=1, noise="none")
    sim.reset(gap_m=1.0)
    sim.inject_latency(0.02)
    frames = frames_for(sim, command(0.0, 0.0), 0.2)
    delay = round(0.02 / sim.dt)
    assert all(f is None for f in frames[: delay - 1])  # the pipe fills first
    for i, f in enumerate(frames[delay:], start=delay):
        assert f.stamp_s == pytest.approx((i + 1 - delay) * sim.dt)


def test_one_non_finite_frame_then_finite_again():
    sim = Simulator(ROBOT, STAIRS, seed=1, noise="default")
    sim.reset(gap_m=1.0)
    sim.inject_imu_nonfinite(0.1)
    frames = frames_for(sim, command(0.0, 0.0), 0.3)
    bad = [f for f in frames if not all(math.isfinite(v) for v in f.accel_mps2 + f.gyro_radps)]
    assert len(bad) == 1 and bad[0].stamp_s == pytest.approx(0.1)
    assert math.isfinite(bad[0].track_left_m)  # the encoders are unaffected


def test_fault_injections_are_refused_with_a_clear_message():
    sim = Simulator(ROBOT, STAIRS)
    sim.reset()
    with pytest.raises(ValueError, match="latency"):
        sim.inject_latency(-1.0)
    with pytest.raises(ValueError, match="dropout"):
        sim.inject_imu_dropout(0.0, math.nan)
