"""The ROS 2 driver's mapping, against values worked out by hand.

Kenaf's [ros2] table: tread 330 mm, sprocket radius 56 mm, signs +1, offsets 0,
joint states older than 20 ms count as missing. Variants change one line of
the real kenaf.toml, so the degrees and millimetres go through the loader.
"""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path

import pytest

from robot_agent.drivers.ros2 import mapping as M
from shared import profiles
from shared.messages import ActuatorCommand, SensorFrame
from shared.profiles import ProfileError, load_robot
from shared.ros2 import cdr
from shared.ros2 import types as T

MS = 1_000_000  # ns
T0 = 1_700_000_000 * 1_000_000_000  # an epoch-like ROS stamp, ns


def kenaf_variant(tmp_path: Path, **literals: str):
    """kenaf.toml with [ros2] keys set to TOML literals, loaded."""
    text = (profiles.profiles_root() / "robots" / "kenaf.toml").read_text(encoding="utf-8")
    head, ros2 = text.split("\n[ros2]", 1)
    for key, literal in literals.items():
        ros2, n = re.subn(rf"(?m)^{key}\s*=.*$", f"{key} = {literal}", ros2)
        assert n == 1, f"test setup: no key {key} in [ros2]"
    path = tmp_path / "variant.toml"
    path.write_text(head + "\n[ros2]" + ros2, encoding="utf-8")
    return load_robot(path)


@pytest.fixture(scope="module")
def kenaf():
    return M.require_mapping(load_robot("kenaf"))


def command(left=0.0, right=0.0, front=0.0, rear=0.0) -> ActuatorCommand:
    return ActuatorCommand(
        seq=3, stamp_s=1.0, track_left_mps=left, track_right_mps=right, flipper_front_rad=front, flipper_rear_rad=rear
    )


# ---------------------------------------------------------------- the driver needs [ros2]


def test_driver_refuses_a_profile_without_ros2(tmp_path):
    text = (profiles.profiles_root() / "robots" / "kenaf.toml").read_text(encoding="utf-8")
    path = tmp_path / "bare.toml"
    path.write_text(text.split("\n[ros2]", 1)[0] + "\n", encoding="utf-8")
    with pytest.raises(ProfileError) as err:
        M.require_mapping(load_robot(path))
    msg = str(err.value)
    assert "\n" not in msg
    assert "robot profile 'kenaf' has no [ros2] table; the ROS 2 driver needs one" in msg


# ---------------------------------------------------------------- commands: tracks


def test_tracks_004_006_become_twist_005_and_002_over_tread(kenaf):
    out = M.command_messages(command(left=0.04, right=0.06), kenaf)
    assert out.cmd_vel_type == "geometry_msgs/msg/Twist" and out.cmd_vel_topic == "/cmd_vel"
    tw = out.cmd_vel
    assert tw.linear.x == pytest.approx(0.05, rel=1e-12)  # (0.04 + 0.06) / 2
    assert tw.angular.z == pytest.approx(0.02 / 0.330, rel=1e-12)  # (0.06 − 0.04) / 0.330 m = 0.0606 rad/s
    assert (tw.linear.y, tw.linear.z, tw.angular.x, tw.angular.y) == (0.0, 0.0, 0.0, 0.0)


def test_turning_on_the_spot_and_reversing(kenaf):
    tw = M.command_messages(command(left=-0.1, right=0.1), kenaf).cmd_vel
    assert tw.linear.x == pytest.approx(0.0, abs=1e-15)
    assert tw.angular.z == pytest.approx(0.2 / 0.33, rel=1e-12)  # + = turning left
    tw = M.command_messages(command(left=-0.05, right=-0.05), kenaf).cmd_vel
    assert tw.linear.x == pytest.approx(-0.05, rel=1e-12) and tw.angular.z == 0.0


def test_tread_comes_from_the_profile(tmp_path):
    m = M.require_mapping(kenaf_variant(tmp_path, tread_mm="500.0"))
    tw = M.command_messages(command(left=0.04, right=0.06), m).cmd_vel
    assert tw.angular.z == pytest.approx(0.02 / 0.5, rel=1e-12)  # 0.04 rad/s


def test_twist_stamped_carries_the_stamp_and_base_link(tmp_path):
    m = M.require_mapping(kenaf_variant(tmp_path, cmd_vel_type='"twist_stamped"'))
    out = M.command_messages(command(left=0.04, right=0.06), m, stamp_ns=T0 + 5 * MS)
    assert out.cmd_vel_type == "geometry_msgs/msg/TwistStamped"
    assert out.cmd_vel.header.frame_id == "base_link"
    assert (out.cmd_vel.header.stamp.sec, out.cmd_vel.header.stamp.nanosec) == (1_700_000_000, 5_000_000)
    assert out.cmd_vel.twist.linear.x == pytest.approx(0.05, rel=1e-12)


def test_track_speeds_invert_the_twist():
    left, right = M.track_speeds(0.05, 0.02 / 0.33, 0.33)
    assert left == pytest.approx(0.04, rel=1e-12) and right == pytest.approx(0.06, rel=1e-12)


# ---------------------------------------------------------------- commands: flippers


def test_flipper_targets_with_kenaf_identity_convention(kenaf):
    out = M.command_messages(command(front=0.5, rear=-0.2), kenaf)
    assert out.flipper_type == "std_msgs/msg/Float64MultiArray"
    assert out.flipper_topic == "/flipper_position_controller/commands"
    assert list(out.flipper.data) == [0.5, -0.2]  # sign +1, offset 0: the same numbers, [front, rear]
    assert list(out.flipper.layout.dim) == [] and out.flipper.layout.data_offset == 0


def test_flipper_target_in_the_robots_joint_convention(tmp_path):
    # rear: sign -1, offset 90°: contract = −joint + 90°, so joint = −(contract − 90°)
    #   contract 30° -> joint −(30° − 90°) = +60° = π/3
    # front: sign +1, offset −10°: contract 0.5 rad -> joint 0.5 rad + 10°
    m = M.require_mapping(kenaf_variant(
        tmp_path, flipper_rear_sign="-1", flipper_rear_offset_deg="90.0", flipper_front_offset_deg="-10.0"
    ))
    out = M.command_messages(command(front=0.5, rear=math.radians(30.0)), m)
    front, rear = out.flipper.data
    assert front == pytest.approx(0.5 + 10 * math.pi / 180, rel=1e-12)
    assert rear == pytest.approx(math.pi / 3, rel=1e-12)


def test_joint_trajectory_names_the_joints_and_the_time(tmp_path):
    m = M.require_mapping(kenaf_variant(
        tmp_path, flipper_command_type='"joint_trajectory"', trajectory_time_from_start_s="0.1",
        flipper_front_sign="-1",
    ))
    out = M.command_messages(command(front=0.25, rear=-0.75), m)
    assert out.flipper_type == "trajectory_msgs/msg/JointTrajectory"
    jt = out.flipper
    assert list(jt.joint_names) == ["front_flipper_joint", "rear_flipper_joint"]
    (point,) = jt.points
    assert list(point.positions) == [-0.25, -0.75]  # front sign −1: joint = −0.25
    assert (point.time_from_start.sec, point.time_from_start.nanosec) == (0, 100_000_000)
    assert len(point.velocities) == 0  # positions only: the controller interpolates


@pytest.mark.parametrize("kind", ['"float64_multi_array"', '"joint_trajectory"'])
def test_flipper_messages_decode_back_to_the_contract_targets(tmp_path, kind):
    m = M.require_mapping(kenaf_variant(
        tmp_path, flipper_command_type=kind, flipper_rear_sign="-1", flipper_rear_offset_deg="45.0",
    ))
    out = M.command_messages(command(front=1.2, rear=-0.3), m)
    wire = cdr.deserialize(cdr.serialize(out.flipper), out.flipper_type)  # as a mock robot receives it
    front, rear = M.flipper_targets(wire, m)
    assert front == pytest.approx(1.2, rel=1e-12) and rear == pytest.approx(-0.3, rel=1e-12)


def test_conversions_one_number_at_a_time():
    # joint 60° on a sign −1, offset 90° flipper -> contract −60° + 90° = 30°
    assert M.contract_flipper_angle(math.radians(60), -1, math.radians(90)) == pytest.approx(math.radians(30))
    assert M.joint_flipper_angle(math.radians(30), -1, math.radians(90)) == pytest.approx(math.radians(60))
    # wheel from 2 rad to 10 rad, radius 56 mm, sign −1: −(8 rad × 0.056 m) = −0.448 m
    assert M.belt_m(10.0, 2.0, 0.056, -1) == pytest.approx(-0.448, rel=1e-12)
    assert M.body_twist(0.04, 0.06, 0.33) == pytest.approx((0.05, 0.02 / 0.33), rel=1e-12)


# ---------------------------------------------------------------- sensors


def imu_at(ns: int, accel=(0.0, 0.0, 9.81), gyro=(0.0, 0.0, 0.0)):
    return T.imu(ns, accel, gyro)


def joints_at(ns: int, left=0.0, right=0.0, front=0.0, rear=0.0, names=None):
    names = names or ["left_sprocket_joint", "right_sprocket_joint", "front_flipper_joint", "rear_flipper_joint"]
    values = dict(zip(
        ["left_sprocket_joint", "right_sprocket_joint", "front_flipper_joint", "rear_flipper_joint"],
        [left, right, front, rear],
    ))
    return T.joint_state(ns, names, [values.get(n, 0.0) for n in names])


def wire(msg):
    """Through CDR, as the driver will receive it."""
    return cdr.deserialize(cdr.serialize(msg), cdr.typename_of(msg))


def test_sensor_frame_by_hand(kenaf):
    imu = wire(imu_at(T0 + 5 * MS, accel=(0.1, -0.2, 9.8), gyro=(0.01, 0.02, 0.03)))
    js = wire(joints_at(T0, left=12.0, right=-4.0, front=0.7, rear=-0.1))
    f = M.sensor_frame(9, imu, js, kenaf, track_origin_rad=(2.0, 1.0))
    assert isinstance(f, SensorFrame) and f.seq == 9
    assert f.stamp_s == pytest.approx(1_700_000_000.005, abs=1e-6)
    assert f.accel_mps2 == (0.1, -0.2, 9.8) and f.gyro_radps == (0.01, 0.02, 0.03)
    assert f.track_left_m == pytest.approx((12.0 - 2.0) * 0.056, rel=1e-12)  # 0.56 m
    assert f.track_right_m == pytest.approx((-4.0 - 1.0) * 0.056, rel=1e-12)  # −0.28 m
    assert f.flipper_front_rad == pytest.approx(0.7) and f.flipper_rear_rad == pytest.approx(-0.1)


def test_sensor_frame_applies_signs_and_offsets(tmp_path):
    m = M.require_mapping(kenaf_variant(
        tmp_path, track_right_sign="-1", flipper_front_sign="-1", flipper_front_offset_deg="90.0",
        sprocket_radius_mm="100.0",
    ))
    js = joints_at(T0, left=1.0, right=1.0, front=math.radians(60), rear=0.2)
    f = M.sensor_frame(0, imu_at(T0), js, m)
    assert f.track_left_m == pytest.approx(0.1, rel=1e-12)  # 1 rad × 100 mm
    assert f.track_right_m == pytest.approx(-0.1, rel=1e-12)  # sign −1: this belt runs backward
    assert f.flipper_front_rad == pytest.approx(math.radians(30), rel=1e-12)  # −60° + 90°
    assert f.flipper_rear_rad == pytest.approx(0.2, rel=1e-12)


def test_missing_or_stale_joint_readings_are_nan_not_made_up(kenaf):
    imu = imu_at(T0 + 30 * MS)
    for js in (None, joints_at(T0 + 5 * MS), joints_at(T0 + 31 * MS)):  # none, 25 ms old (> 20), later than the IMU
        f = M.sensor_frame(0, imu, js, kenaf)
        assert all(math.isnan(v) for v in (f.track_left_m, f.track_right_m, f.flipper_front_rad, f.flipper_rear_rad))
        assert f.accel_mps2 == (0.0, 0.0, 9.81)  # the IMU part is real
    f = M.sensor_frame(0, imu, joints_at(T0 + 10 * MS, front=0.3), kenaf)  # 20 ms old: still fresh
    assert f.flipper_front_rad == pytest.approx(0.3)
    f = M.sensor_frame(0, imu, joints_at(T0 + 29 * MS, names=["left_sprocket_joint", "front_flipper_joint"]), kenaf)
    assert math.isnan(f.track_right_m) and math.isnan(f.flipper_rear_rad)
    assert f.track_left_m == 0.0 and f.flipper_front_rad == 0.0


def test_merger_pairs_each_imu_sample_with_the_newest_joint_state_at_or_before_it(kenaf):
    merger = M.SensorMerger(kenaf)
    merger.on_joint_state(joints_at(T0 - 5 * MS, front=0.10))
    merger.on_joint_state(joints_at(T0, front=0.20))  # same stamp as the IMU: counts
    merger.on_joint_state(joints_at(T0 + 5 * MS, front=0.30))  # later than the IMU: not yet
    f = merger.on_imu(imu_at(T0))
    assert f.seq == 0 and f.flipper_front_rad == pytest.approx(0.20)
    f = merger.on_imu(imu_at(T0 + 4 * MS))  # 5 ms joint state is still in the future
    assert f.seq == 1 and f.flipper_front_rad == pytest.approx(0.20)
    f = merger.on_imu(imu_at(T0 + 6 * MS))
    assert f.seq == 2 and f.flipper_front_rad == pytest.approx(0.30)


def test_merger_counts_belt_travel_from_the_first_frame(kenaf):
    merger = M.SensorMerger(kenaf)
    merger.on_joint_state(joints_at(T0, left=100.0, right=-50.0))
    f = merger.on_imu(imu_at(T0))
    assert (f.track_left_m, f.track_right_m) == (0.0, 0.0)  # since the driver started
    merger.on_joint_state(joints_at(T0 + 5 * MS, left=101.0, right=-49.5))
    f = merger.on_imu(imu_at(T0 + 5 * MS))
    assert f.track_left_m == pytest.approx(0.056, rel=1e-9)  # +1 rad × 56 mm
    assert f.track_right_m == pytest.approx(0.028, rel=1e-9)  # +0.5 rad × 56 mm


def test_merger_drops_imu_samples_whose_stamp_does_not_advance(kenaf):
    merger = M.SensorMerger(kenaf)
    assert merger.on_imu(imu_at(T0 + 10 * MS)).seq == 0
    assert merger.on_imu(imu_at(T0 + 10 * MS)) is None
    assert merger.on_imu(imu_at(T0 + 5 * MS)) is None
    assert merger.dropped_imu == 2
    assert merger.on_imu(imu_at(T0 + 15 * MS)).seq == 1  # seq counts frames sent, no gaps


def test_merger_drops_out_of_order_joint_states(kenaf):
    merger = M.SensorMerger(kenaf)
    merger.on_joint_state(joints_at(T0, front=0.2))
    merger.on_joint_state(joints_at(T0 - 1 * MS, front=0.9))
    assert merger.dropped_joint_states == 1
    assert merger.on_imu(imu_at(T0)).flipper_front_rad == pytest.approx(0.2)


def test_merger_before_any_joint_state_sends_nan_joint_fields(kenaf):
    merger = M.SensorMerger(kenaf)
    f = merger.on_imu(imu_at(T0))
    assert math.isnan(f.track_left_m) and math.isnan(f.flipper_rear_rad)
    merger.on_joint_state(joints_at(T0 + 1 * MS, left=7.0))
    f = merger.on_imu(imu_at(T0 + 5 * MS))
    assert f.track_left_m == 0.0  # the origin is the first angle seen, not 0 rad


def test_merger_holds_a_bounded_number_of_joint_states(kenaf):
    merger = M.SensorMerger(kenaf)
    for k in range(1000):  # joint states and no IMU: memory stays bounded
        merger.on_joint_state(joints_at(T0 + k * MS))
    assert len(merger._held) == M.SensorMerger.MAX_HELD
    f = merger.on_imu(imu_at(T0 + 999 * MS))
    assert f.flipper_front_rad == 0.0


def test_mapping_is_frozen(kenaf):
    with pytest.raises(dataclasses.FrozenInstanceError):
        kenaf.tread = 1.0  # type: ignore[misc]
