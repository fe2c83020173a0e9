"""The ROS 2 driver's mapping between the hardware contract and a robot's
ROS 2 topics (pure: no zenoh, no clocks, no I/O).

Directions, with the profile's ``[ros2]`` table (:class:`Ros2Mapping`, SI):

* sensors: ``sensor_msgs/Imu`` + the newest ``sensor_msgs/JointState`` at or
  before the IMU stamp -> one :class:`SensorFrame` per IMU sample
  (:class:`SensorMerger`);
* commands: :class:`ActuatorCommand` -> a ``geometry_msgs/Twist`` (or
  ``TwistStamped``) for the tracks and a ``std_msgs/Float64MultiArray`` or
  ``trajectory_msgs/JointTrajectory`` for the flipper position targets
  (:func:`command_messages`);
* and back, for a mock robot: :func:`track_speeds`, :func:`twist_track_speeds`,
  :func:`flipper_targets` (commands in), :func:`robot_messages` (a frame out as
  the robot's Imu and JointState).

Conventions (docs/hardware-contract.md, docs/ros2.md):

* belt travel (m) = track sign × (joint angle − its angle at the first frame) × sprocket radius;
* contract flipper angle = flipper sign × joint angle + offset; the inverse,
  for targets: joint angle = sign × (contract angle − offset) (sign is ±1);
* skid steer: linear.x = (left + right) / 2, angular.z = (right − left) / tread
  (+z = turning left, REP-103);
* the IMU message is taken as already in the body frame B (x forward, y left,
  z up: REP-103 base_link), specific force in ``linear_acceleration``.

A reading the robot did not give (no joint state yet, one older than
``joint_state_max_age``, or a joint missing from it) becomes NaN in the frame:
the contract's "never send a made-up value".
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any

from shared.messages import ActuatorCommand, SensorFrame
from shared.profiles import ProfileError, RobotProfile, Ros2Mapping
from shared.ros2 import types as T

__all__ = [
    "BASE_FRAME",
    "require_mapping",
    "cmd_vel_typename",
    "flipper_command_typename",
    "belt_m",
    "contract_flipper_angle",
    "joint_flipper_angle",
    "body_twist",
    "track_speeds",
    "CommandMessages",
    "command_messages",
    "flipper_targets",
    "twist_track_speeds",
    "joint_names",
    "robot_messages",
    "joint_positions",
    "warm_up",
    "sensor_frame",
    "SensorMerger",
]

BASE_FRAME = "base_link"  # frame_id of a TwistStamped (REP-105)
_NS_PER_S = 1e9


def require_mapping(profile: RobotProfile) -> Ros2Mapping:
    """The ``[ros2]`` table, or a one-line :class:`ProfileError`: the driver does not start without it."""
    if profile.ros2 is None:
        raise ProfileError(
            f"robot profile '{profile.name}' has no [ros2] table; the ROS 2 driver needs one "
            "(topics, joint names, signs, offsets, sprocket radius, tread: docs/ros2.md)"
        )
    return profile.ros2


def cmd_vel_typename(m: Ros2Mapping) -> str:
    return {"twist": T.TWIST, "twist_stamped": T.TWIST_STAMPED}[m.cmd_vel_type]


def flipper_command_typename(m: Ros2Mapping) -> str:
    return {"float64_multi_array": T.FLOAT64_MULTI_ARRAY, "joint_trajectory": T.JOINT_TRAJECTORY}[
        m.flipper_command_type
    ]


# ---------------------------------------------------------------- one number at a time


def belt_m(joint_rad: float, origin_rad: float, sprocket_radius_m: float, sign: int) -> float:
    """Belt travel (m, + = forward) of a track whose sprocket joint reads ``joint_rad``."""
    return sign * (joint_rad - origin_rad) * sprocket_radius_m


def contract_flipper_angle(joint_rad: float, sign: int, offset_rad: float) -> float:
    """The robot's flipper joint angle -> the contract's (0 = straight out, + = up)."""
    return sign * joint_rad + offset_rad


def joint_flipper_angle(contract_rad: float, sign: int, offset_rad: float) -> float:
    """The contract's flipper angle -> the robot's joint angle (inverse of the above; sign = ±1)."""
    return sign * (contract_rad - offset_rad)


def body_twist(left_mps: float, right_mps: float, tread_m: float) -> tuple[float, float]:
    """Belt speeds (m/s) -> (linear.x m/s, angular.z rad/s) of a skid-steer base."""
    return (left_mps + right_mps) / 2.0, (right_mps - left_mps) / tread_m


def track_speeds(linear_x_mps: float, angular_z_radps: float, tread_m: float) -> tuple[float, float]:
    """(linear.x, angular.z) -> (left, right) belt speeds (m/s): the inverse of :func:`body_twist`."""
    half = angular_z_radps * tread_m / 2.0
    return linear_x_mps - half, linear_x_mps + half


# ---------------------------------------------------------------- commands


@dataclass(frozen=True)
class CommandMessages:
    """What one ActuatorCommand becomes: messages, their type names and topics."""

    cmd_vel: Any
    cmd_vel_type: str
    cmd_vel_topic: str
    flipper: Any
    flipper_type: str
    flipper_topic: str


def command_messages(cmd: ActuatorCommand, m: Ros2Mapping, stamp_ns: int = 0) -> CommandMessages:
    """The track and flipper messages for one command. ``stamp_ns`` stamps a
    TwistStamped (the driver's clock at publishing); a JointTrajectory keeps
    stamp 0, "start now". Range checks are the caller's (the command gate)."""
    linear_x, angular_z = body_twist(cmd.track_left_mps, cmd.track_right_mps, m.tread)
    if m.cmd_vel_type == "twist_stamped":
        vel = T.twist_stamped(linear_x, angular_z, stamp_ns=stamp_ns, frame_id=BASE_FRAME)
    else:
        vel = T.twist(linear_x, angular_z)
    targets = [
        joint_flipper_angle(cmd.flipper_front_rad, m.flipper_front_sign, m.flipper_front_offset),
        joint_flipper_angle(cmd.flipper_rear_rad, m.flipper_rear_sign, m.flipper_rear_offset),
    ]
    if m.flipper_command_type == "joint_trajectory":
        flip = T.joint_trajectory([m.flipper_front_joint, m.flipper_rear_joint], targets, m.trajectory_time_from_start)
    else:  # forward position controller: data in its `joints` order, [front, rear]
        flip = T.float64_multi_array(targets)
    return CommandMessages(
        cmd_vel=vel,
        cmd_vel_type=cmd_vel_typename(m),
        cmd_vel_topic=m.cmd_vel_topic,
        flipper=flip,
        flipper_type=flipper_command_typename(m),
        flipper_topic=m.flipper_command_topic,
    )


def flipper_targets(msg: Any, m: Ros2Mapping) -> tuple[float, float]:
    """A flipper command message -> contract (front, rear) targets (rad): what a mock robot obeys.
    A JointTrajectory's last point is the target; joints are found by name."""
    if _typename(msg) == T.JOINT_TRAJECTORY:
        names = list(msg.joint_names)
        positions = list(msg.points[-1].positions)
        front = positions[names.index(m.flipper_front_joint)]
        rear = positions[names.index(m.flipper_rear_joint)]
    else:
        front, rear = (float(v) for v in msg.data[:2])
    return (
        contract_flipper_angle(front, m.flipper_front_sign, m.flipper_front_offset),
        contract_flipper_angle(rear, m.flipper_rear_sign, m.flipper_rear_offset),
    )


def twist_track_speeds(msg: Any, m: Ros2Mapping) -> tuple[float, float]:
    """A Twist or TwistStamped -> (left, right) belt speeds (m/s): what a mock robot's base does."""
    tw = msg.twist if _typename(msg) == T.TWIST_STAMPED else msg
    return track_speeds(float(tw.linear.x), float(tw.angular.z), m.tread)


def _typename(msg: Any) -> str:
    return type(msg).__msgtype__


# ---------------------------------------------------------------- a mock robot's sensors


def joint_names(m: Ros2Mapping) -> tuple[str, str, str, str]:
    """The four joints in the order a mock robot's JointState lists them: left, right, front, rear."""
    return (m.track_left_joint, m.track_right_joint, m.flipper_front_joint, m.flipper_rear_joint)


def robot_messages(frame: SensorFrame, m: Ros2Mapping, stamp_ns: int, imu_frame_id: str = "imu_link") -> tuple[Any, Any]:
    """What a robot publishes for one sample: ``(Imu, JointState)``, both stamped ``stamp_ns``.

    The inverse of :func:`sensor_frame` with the track joints' origin at 0: joint
    angle = sign × belt / sprocket radius; flipper joint = sign × (contract − offset).
    A NaN reading stays NaN (CDR carries it): the driver passes it on as the contract says.
    """
    r = m.sprocket_radius
    positions = (
        m.track_left_sign * frame.track_left_m / r,
        m.track_right_sign * frame.track_right_m / r,
        joint_flipper_angle(frame.flipper_front_rad, m.flipper_front_sign, m.flipper_front_offset),
        joint_flipper_angle(frame.flipper_rear_rad, m.flipper_rear_sign, m.flipper_rear_offset),
    )
    imu = T.imu(stamp_ns, frame.accel_mps2, frame.gyro_radps, frame_id=imu_frame_id)
    return imu, T.joint_state(stamp_ns, joint_names(m), positions)


# ---------------------------------------------------------------- sensors


def joint_positions(js: Any) -> dict[str, float]:
    """name -> position of a JointState (names without a position are left out)."""
    return {name: float(pos) for name, pos in zip(js.name, js.position)}


def sensor_frame(
    seq: int,
    imu: Any,
    joints: Any | None,
    m: Ros2Mapping,
    track_origin_rad: tuple[float, float] = (0.0, 0.0),
) -> SensorFrame:
    """One frame from an IMU sample and the JointState to pair it with (None: none yet).
    The joint state counts only if it is at most ``joint_state_max_age`` older
    than the IMU sample and not later than it; otherwise its fields are NaN."""
    imu_ns = T.stamp_to_ns(imu.header.stamp)
    pos: dict[str, float] = {}
    if joints is not None:
        age_s = (imu_ns - T.stamp_to_ns(joints.header.stamp)) / _NS_PER_S
        if 0.0 <= age_s <= m.joint_state_max_age:
            pos = joint_positions(joints)
    nan = math.nan
    left = pos.get(m.track_left_joint, nan)
    right = pos.get(m.track_right_joint, nan)
    front = pos.get(m.flipper_front_joint, nan)
    rear = pos.get(m.flipper_rear_joint, nan)
    a, w = imu.linear_acceleration, imu.angular_velocity
    return SensorFrame(
        seq=seq,
        stamp_s=imu_ns / _NS_PER_S,
        accel_mps2=(float(a.x), float(a.y), float(a.z)),
        gyro_radps=(float(w.x), float(w.y), float(w.z)),
        track_left_m=belt_m(left, track_origin_rad[0], m.sprocket_radius, m.track_left_sign),
        track_right_m=belt_m(right, track_origin_rad[1], m.sprocket_radius, m.track_right_sign),
        flipper_front_rad=contract_flipper_angle(front, m.flipper_front_sign, m.flipper_front_offset),
        flipper_rear_rad=contract_flipper_angle(rear, m.flipper_rear_sign, m.flipper_rear_offset),
    )


class SensorMerger:
    """Pairs each IMU sample with the newest JointState at or before its stamp.

    Feed it messages in arrival order; :meth:`on_imu` returns the frame to
    publish, or None for an IMU sample whose stamp does not advance (the
    contract: stamps strictly increase; such a sample is counted and dropped).
    Belt travel counts from each track joint's angle in the first frame that
    has it. A JointState not later than the newest one held is dropped
    (counted): stamps of one source arrive in order.
    """

    MAX_HELD = 64  # joint states waiting for an IMU sample: 64 × 5 ms = 0.32 s at 200 Hz

    def __init__(self, mapping: Ros2Mapping) -> None:
        self._m = mapping
        self._held: deque[tuple[int, Any]] = deque(maxlen=self.MAX_HELD)  # (stamp ns, JointState)
        self._last_imu_ns: int | None = None
        self._origin: list[float | None] = [None, None]
        self.seq = 0  # the next frame's seq
        self.dropped_imu = 0
        self.dropped_joint_states = 0

    def on_joint_state(self, js: Any) -> None:
        ns = T.stamp_to_ns(js.header.stamp)
        if self._held and ns <= self._held[-1][0]:
            self.dropped_joint_states += 1
            return
        self._held.append((ns, js))

    def _paired(self, imu_ns: int) -> Any | None:
        # held stamps increase; keep the newest one at or before the IMU stamp
        # at the front: older ones are never needed again (IMU stamps increase too)
        while len(self._held) >= 2 and self._held[1][0] <= imu_ns:
            self._held.popleft()
        if self._held and self._held[0][0] <= imu_ns:
            return self._held[0][1]
        return None

    def on_imu(self, imu: Any) -> SensorFrame | None:
        imu_ns = T.stamp_to_ns(imu.header.stamp)
        if self._last_imu_ns is not None and imu_ns <= self._last_imu_ns:
            self.dropped_imu += 1
            return None
        self._last_imu_ns = imu_ns
        js = self._paired(imu_ns)
        m = self._m
        if js is not None and self._origin.count(None):
            pos = joint_positions(js)
            for i, name in enumerate((m.track_left_joint, m.track_right_joint)):
                if self._origin[i] is None and math.isfinite(pos.get(name, math.nan)):
                    self._origin[i] = pos[name]
        origin = (self._origin[0] or 0.0, self._origin[1] or 0.0)
        frame = sensor_frame(self.seq, imu, js, m, origin)
        self.seq += 1
        return frame


def warm_up(m: Ros2Mapping) -> None:
    """Build rosbags' codecs of the four message types now: each is generated on first use
    (≈ 10 ms per type here, more on a loaded machine), which would delay the first samples
    of a real-time stream past the agent's 15 ms stale limit."""
    from shared.ros2.cdr import deserialize, serialize

    zero = SensorFrame(seq=0, stamp_s=0.0, accel_mps2=(0.0, 0.0, 0.0), gyro_radps=(0.0, 0.0, 0.0),
                       track_left_m=0.0, track_right_m=0.0, flipper_front_rad=0.0, flipper_rear_rad=0.0)
    imu, js = robot_messages(zero, m, 0)
    out = command_messages(ActuatorCommand(seq=0, stamp_s=0.0, track_left_mps=0.0, track_right_mps=0.0,
                                           flipper_front_rad=0.0, flipper_rear_rad=0.0), m)
    for msg, typename in ((imu, T.IMU), (js, T.JOINT_STATE), (out.cmd_vel, out.cmd_vel_type),
                          (out.flipper, out.flipper_type)):
        deserialize(serialize(msg, typename), typename)
