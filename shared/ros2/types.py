"""ROS 2 message types, from rosbags' typestore for ROS 2 Jazzy, plus the
stairpilot_msgs definitions (``stairpilot_msgs/msg/*.msg`` beside this file).

Type hashes (RIHS01, REP-2011) are computed by rosbags from the definitions,
never typed in: for the standard types they equal what a Jazzy system reports
(`ros2 topic info -v`), which tests/test_ros2_codec.py checks against published
values. Message objects are rosbags' dataclasses: construct them with the
helpers below (SI units in, ROS fields out) or ``msg_class(name)(...)``.
"""

from __future__ import annotations

import functools
import math
from importlib import resources
from typing import Any, Sequence

import numpy as np

__all__ = [
    "DISTRO",
    "TWIST",
    "TWIST_STAMPED",
    "IMU",
    "JOINT_STATE",
    "FLOAT64_MULTI_ARRAY",
    "JOINT_TRAJECTORY",
    "SENSOR_FRAME",
    "ACTUATOR_COMMAND",
    "TELEMETRY",
    "EVENT",
    "STAIRPILOT_TYPES",
    "typestore",
    "msg_class",
    "type_hash",
    "msgdef",
    "stamp_to_ns",
    "ns_to_stamp",
    "seconds_to_duration",
    "header",
    "vector3",
    "twist",
    "twist_stamped",
    "imu",
    "joint_state",
    "float64_multi_array",
    "joint_trajectory",
]

DISTRO = "jazzy"  # rosbags Stores.ROS2_JAZZY; rmw_zenoh_cpp 0.2.x is the Jazzy release

TWIST = "geometry_msgs/msg/Twist"
TWIST_STAMPED = "geometry_msgs/msg/TwistStamped"
IMU = "sensor_msgs/msg/Imu"
JOINT_STATE = "sensor_msgs/msg/JointState"
FLOAT64_MULTI_ARRAY = "std_msgs/msg/Float64MultiArray"
JOINT_TRAJECTORY = "trajectory_msgs/msg/JointTrajectory"

SENSOR_FRAME = "stairpilot_msgs/msg/SensorFrame"
ACTUATOR_COMMAND = "stairpilot_msgs/msg/ActuatorCommand"
TELEMETRY = "stairpilot_msgs/msg/Telemetry"
EVENT = "stairpilot_msgs/msg/Event"
STAIRPILOT_TYPES = (SENSOR_FRAME, ACTUATOR_COMMAND, TELEMETRY, EVENT)

_NS_PER_S = 1_000_000_000
# ROS covariance convention (sensor_msgs/Imu): element 0 = -1 means "no estimate of this quantity"
_NO_COVARIANCE = np.zeros(9, dtype=np.float64)


def _stairpilot_definitions() -> dict[str, str]:
    folder = resources.files("shared.ros2").joinpath("stairpilot_msgs", "msg")
    out = {}
    for typename in STAIRPILOT_TYPES:
        name = typename.rsplit("/", 1)[1]
        out[typename] = folder.joinpath(f"{name}.msg").read_text(encoding="utf-8")
    return out


@functools.cache
def typestore() -> Any:
    """The Jazzy typestore with stairpilot_msgs registered (built once, on first use)."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    types: dict[str, Any] = {}
    for typename, text in _stairpilot_definitions().items():
        types.update(get_types_from_msg(text, typename))
    store.register(types)
    return store


def msg_class(typename: str) -> type:
    try:
        return typestore().types[typename]
    except KeyError:
        raise KeyError(f"no ROS 2 {DISTRO} message type {typename!r}") from None


@functools.cache
def type_hash(typename: str) -> str:
    """``RIHS01_<64 hex>`` of a message type, computed by rosbags."""
    msg_class(typename)  # a clear error for an unknown name
    return typestore().hash_rihs01(typename)


@functools.cache
def msgdef(typename: str) -> str:
    """The full ros2msg text (the type, then each dependency after a ``MSG:``
    separator line), as rosbag2 stores it in an MCAP schema record."""
    msg_class(typename)
    text, _md5 = typestore().generate_msgdef(typename, ros_version=2)
    return text


# ---------------------------------------------------------------- time


def stamp_to_ns(stamp: Any) -> int:
    """builtin_interfaces/Time -> ns."""
    return int(stamp.sec) * _NS_PER_S + int(stamp.nanosec)


def ns_to_stamp(ns: int) -> Any:
    """ns -> builtin_interfaces/Time (floor division: a negative time keeps 0 <= nanosec < 1e9)."""
    sec, nanosec = divmod(int(ns), _NS_PER_S)
    return msg_class("builtin_interfaces/msg/Time")(sec=sec, nanosec=nanosec)


def seconds_to_duration(seconds: float) -> Any:
    if not math.isfinite(seconds):
        raise ValueError(f"duration {seconds!r} s is not finite")
    sec, nanosec = divmod(round(seconds * _NS_PER_S), _NS_PER_S)
    return msg_class("builtin_interfaces/msg/Duration")(sec=sec, nanosec=nanosec)


# ---------------------------------------------------------------- constructors (SI in)


def header(stamp_ns: int = 0, frame_id: str = "") -> Any:
    return msg_class("std_msgs/msg/Header")(stamp=ns_to_stamp(stamp_ns), frame_id=frame_id)


def vector3(x: float, y: float, z: float) -> Any:
    return msg_class("geometry_msgs/msg/Vector3")(x=float(x), y=float(y), z=float(z))


def twist(linear_x_mps: float, angular_z_radps: float) -> Any:
    """A planar Twist: forward speed (m/s) and yaw rate (rad/s, + = turning left)."""
    return msg_class(TWIST)(linear=vector3(linear_x_mps, 0.0, 0.0), angular=vector3(0.0, 0.0, angular_z_radps))


def twist_stamped(linear_x_mps: float, angular_z_radps: float, stamp_ns: int = 0, frame_id: str = "") -> Any:
    return msg_class(TWIST_STAMPED)(header=header(stamp_ns, frame_id), twist=twist(linear_x_mps, angular_z_radps))


def imu(
    stamp_ns: int,
    accel_mps2: Sequence[float],
    gyro_radps: Sequence[float],
    frame_id: str = "imu_link",
    orientation_xyzw: Sequence[float] | None = None,
) -> Any:
    """An Imu sample; without an orientation, orientation_covariance[0] = -1
    ("no orientation estimate", sensor_msgs/Imu's own convention)."""
    orient_cov = _NO_COVARIANCE.copy()
    if orientation_xyzw is None:
        orientation_xyzw = (0.0, 0.0, 0.0, 1.0)
        orient_cov[0] = -1.0
    qx, qy, qz, qw = (float(v) for v in orientation_xyzw)
    return msg_class(IMU)(
        header=header(stamp_ns, frame_id),
        orientation=msg_class("geometry_msgs/msg/Quaternion")(x=qx, y=qy, z=qz, w=qw),
        orientation_covariance=orient_cov,
        angular_velocity=vector3(*gyro_radps),
        angular_velocity_covariance=_NO_COVARIANCE.copy(),
        linear_acceleration=vector3(*accel_mps2),
        linear_acceleration_covariance=_NO_COVARIANCE.copy(),
    )


def _f64(values: Sequence[float]) -> np.ndarray:
    return np.asarray(values, dtype=np.float64).reshape(-1)


def joint_state(
    stamp_ns: int,
    names: Sequence[str],
    position: Sequence[float],
    velocity: Sequence[float] = (),
    effort: Sequence[float] = (),
    frame_id: str = "",
) -> Any:
    return msg_class(JOINT_STATE)(
        header=header(stamp_ns, frame_id),
        name=list(names),
        position=_f64(position),
        velocity=_f64(velocity),
        effort=_f64(effort),
    )


def float64_multi_array(values: Sequence[float]) -> Any:
    """With an empty layout, as ros2_control's forward command controllers expect."""
    layout = msg_class("std_msgs/msg/MultiArrayLayout")(dim=[], data_offset=0)
    return msg_class(FLOAT64_MULTI_ARRAY)(layout=layout, data=_f64(values))


def joint_trajectory(names: Sequence[str], positions: Sequence[float], time_from_start_s: float) -> Any:
    """One point, stamp 0 ("start now" for joint_trajectory_controller)."""
    point = msg_class("trajectory_msgs/msg/JointTrajectoryPoint")(
        positions=_f64(positions),
        velocities=_f64(()),
        accelerations=_f64(()),
        effort=_f64(()),
        time_from_start=seconds_to_duration(time_from_start_s),
    )
    return msg_class(JOINT_TRAJECTORY)(header=header(0, ""), joint_names=list(names), points=[point])
