"""Recordings as ROS 2 MCAP (the ``ros2`` profile rosbag2 writes): telemetry,
events, sensor frames and actuator commands as stairpilot_msgs, plus any
standard message (Imu, JointState, Twist, ...) as it was seen on the robot.

What is in a file (docs/ros2.md, "Recordings"):

* profile ``ros2``; one schema per type, encoding ``ros2msg``: the type's
  definition followed by each dependency after a ``MSG:`` separator (rosbag2's
  layout), the stairpilot_msgs ones with their documenting comments;
* one channel per topic, message encoding ``cdr``, metadata
  ``topic_type_hash`` = the RIHS01 hash (as rosbag2 since Jazzy records it);
* message data: the CDR bytes :func:`shared.ros2.cdr.serialize` makes, the
  same bytes a ROS 2 node would have received.

Read it back with ``mcap_ros2.reader.read_ros2_messages(path)``, Foxglove,
``ros2 bag info/play FILE.mcap`` or ``rerun mcap convert``.
"""

from __future__ import annotations

from pathlib import Path
from typing import IO, Any

from shared.messages import (
    SCHEMA_VERSION,
    ActuatorCommand,
    Direction,
    Event,
    EventKind,
    HoldReason,
    Phase,
    SensorFrame,
    SupervisorState,
    Telemetry,
)
from shared.ros2 import types as T
from shared.ros2.cdr import serialize

__all__ = [
    "TOPICS",
    "schema_text",
    "to_ros",
    "from_ros",
    "McapRecorder",
]

# stairpilot message -> (topic, ROS 2 type)
TOPICS: dict[type, tuple[str, str]] = {
    Telemetry: ("/stairpilot/telemetry", T.TELEMETRY),
    Event: ("/stairpilot/events", T.EVENT),
    SensorFrame: ("/stairpilot/sensor_frames", T.SENSOR_FRAME),
    ActuatorCommand: ("/stairpilot/actuator_commands", T.ACTUATOR_COMMAND),
}

_SEPARATOR = "=" * 80 + "\n"
_LIBRARY = "stairpilot shared.ros2.mcap_record"


def schema_text(typename: str) -> str:
    """The ros2msg schema text; for stairpilot_msgs the documented .msg file
    (comments kept) with rosbags' dependency sections after it."""
    full = T.msgdef(typename)
    if typename not in T.STAIRPILOT_TYPES:
        return full
    own = T._stairpilot_definitions()[typename].rstrip("\n") + "\n"
    _, sep, deps = full.partition(_SEPARATOR)
    return own + (sep + deps if sep else "")


# ---------------------------------------------------------------- stairpilot <-> stairpilot_msgs


def _vec(v: tuple[float, float, float]) -> Any:
    return T.vector3(*v)


def to_ros(msg: Telemetry | Event | SensorFrame | ActuatorCommand) -> Any:
    """A stairpilot Struct as its stairpilot_msgs message (enums as their values)."""
    cls = T.msg_class(TOPICS[type(msg)][1])
    if isinstance(msg, SensorFrame):
        return cls(
            schema=msg.schema, seq=msg.seq, stamp_s=msg.stamp_s,
            accel_mps2=_vec(msg.accel_mps2), gyro_radps=_vec(msg.gyro_radps),
            track_left_m=msg.track_left_m, track_right_m=msg.track_right_m,
            flipper_front_rad=msg.flipper_front_rad, flipper_rear_rad=msg.flipper_rear_rad,
        )
    if isinstance(msg, ActuatorCommand):
        return cls(
            schema=msg.schema, seq=msg.seq, stamp_s=msg.stamp_s,
            track_left_mps=msg.track_left_mps, track_right_mps=msg.track_right_mps,
            flipper_front_rad=msg.flipper_front_rad, flipper_rear_rad=msg.flipper_rear_rad,
        )
    if isinstance(msg, Event):
        return cls(
            schema=msg.schema, robot_id=msg.robot_id, seq=msg.seq, stamp_s=msg.stamp_s,
            kind=msg.kind.value, phase=msg.phase.value, text=msg.text, code=msg.code,
        )
    t = msg
    return cls(
        schema=t.schema, robot_id=t.robot_id, seq=t.seq, stamp_s=t.stamp_s,
        phase=t.phase.value, direction="" if t.direction is None else t.direction.value,
        armed=t.armed, manual=t.manual, pitch_rad=t.pitch_rad, roll_rad=t.roll_rad,
        heading_error_valid=t.heading_error_rad is not None,
        heading_error_rad=0.0 if t.heading_error_rad is None else t.heading_error_rad,
        flipper_front_rad=t.flipper_front_rad, flipper_rear_rad=t.flipper_rear_rad,
        flipper_front_ref_rad=t.flipper_front_ref_rad, flipper_rear_ref_rad=t.flipper_rear_ref_rad,
        track_left_mps=t.track_left_mps, track_right_mps=t.track_right_mps, distance_m=t.distance_m,
        steps_passed=t.steps_passed, supervisor=t.supervisor.value, hold_reason=t.hold_reason.value,
        controller=t.controller, link_age_s=t.link_age_s,
    )


def _xyz(v: Any) -> tuple[float, float, float]:
    return (float(v.x), float(v.y), float(v.z))


def from_ros(typename: str, m: Any) -> Telemetry | Event | SensorFrame | ActuatorCommand:
    """A decoded stairpilot_msgs message (rosbags' or mcap_ros2's objects) as its Struct."""
    if m.schema != SCHEMA_VERSION:
        raise ValueError(f"{typename}: schema {m.schema}, this build reads {SCHEMA_VERSION}")
    if typename == T.SENSOR_FRAME:
        return SensorFrame(
            seq=m.seq, stamp_s=m.stamp_s, accel_mps2=_xyz(m.accel_mps2), gyro_radps=_xyz(m.gyro_radps),
            track_left_m=m.track_left_m, track_right_m=m.track_right_m,
            flipper_front_rad=m.flipper_front_rad, flipper_rear_rad=m.flipper_rear_rad,
        )
    if typename == T.ACTUATOR_COMMAND:
        return ActuatorCommand(
            seq=m.seq, stamp_s=m.stamp_s, track_left_mps=m.track_left_mps, track_right_mps=m.track_right_mps,
            flipper_front_rad=m.flipper_front_rad, flipper_rear_rad=m.flipper_rear_rad,
        )
    if typename == T.EVENT:
        return Event(
            robot_id=m.robot_id, seq=m.seq, stamp_s=m.stamp_s, kind=EventKind(m.kind), phase=Phase(m.phase),
            text=m.text, code=m.code,
        )
    if typename == T.TELEMETRY:
        return Telemetry(
            robot_id=m.robot_id, seq=m.seq, stamp_s=m.stamp_s, phase=Phase(m.phase),
            direction=Direction(m.direction) if m.direction else None, armed=bool(m.armed), manual=bool(m.manual),
            pitch_rad=m.pitch_rad, roll_rad=m.roll_rad,
            heading_error_rad=m.heading_error_rad if m.heading_error_valid else None,
            flipper_front_rad=m.flipper_front_rad, flipper_rear_rad=m.flipper_rear_rad,
            flipper_front_ref_rad=m.flipper_front_ref_rad, flipper_rear_ref_rad=m.flipper_rear_ref_rad,
            track_left_mps=m.track_left_mps, track_right_mps=m.track_right_mps, distance_m=m.distance_m,
            steps_passed=m.steps_passed, supervisor=SupervisorState(m.supervisor),
            hold_reason=HoldReason(m.hold_reason), controller=m.controller, link_age_s=m.link_age_s,
        )
    raise KeyError(f"{typename} is not a stairpilot_msgs type")


# ---------------------------------------------------------------- the writer


class McapRecorder:
    """Writes one MCAP file. Times are the caller's (ns since the UNIX epoch:
    ``log_time_ns`` when the recorder got the message); nothing here reads a clock.

    ``output`` is a path (opened at :meth:`start`, closed at :meth:`close`) or a
    binary stream the caller owns. Use as a context manager, or call
    :meth:`start` / :meth:`close`. Not thread-safe: one writer thread.
    """

    def __init__(self, output: str | Path | IO[bytes], *, compression: str = "zstd") -> None:
        from mcap.writer import CompressionType

        self._output = output
        self._compression = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}[
            compression
        ]
        self._stream: IO[bytes] | None = None
        self._writer: Any = None
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, tuple[int, str]] = {}  # topic -> (channel id, type)
        self._sequence: dict[int, int] = {}
        self.counts: dict[str, int] = {}  # topic -> messages written

    def start(self) -> McapRecorder:
        from mcap.well_known import Profile
        from mcap.writer import Writer

        if self._writer is not None:
            return self
        if isinstance(self._output, (str, Path)):
            self._stream = open(self._output, "wb")  # noqa: SIM115 - closed in close()
            stream: IO[bytes] = self._stream
        else:
            stream = self._output
        self._writer = Writer(stream, compression=self._compression)
        self._writer.start(profile=Profile.ROS2, library=_LIBRARY)
        return self

    def __enter__(self) -> McapRecorder:
        return self.start()

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def close(self) -> None:
        if self._writer is not None:
            self._writer.finish()
            self._writer = None
        if self._stream is not None:
            self._stream.close()
            self._stream = None

    def _channel(self, topic: str, typename: str) -> int:
        from mcap.well_known import MessageEncoding, SchemaEncoding

        known = self._channels.get(topic)
        if known is not None:
            if known[1] != typename:
                raise ValueError(f"topic {topic} already carries {known[1]}, not {typename}")
            return known[0]
        if typename not in self._schemas:
            self._schemas[typename] = self._writer.register_schema(
                name=typename, encoding=SchemaEncoding.ROS2, data=schema_text(typename).encode("utf-8")
            )
        cid = self._writer.register_channel(
            topic=topic,
            message_encoding=MessageEncoding.CDR,
            schema_id=self._schemas[typename],
            metadata={"topic_type_hash": T.type_hash(typename)},
        )
        self._channels[topic] = (cid, typename)
        self._sequence[cid] = 0
        return cid

    def write_ros(
        self, topic: str, typename: str, msg: Any, log_time_ns: int, publish_time_ns: int | None = None
    ) -> None:
        """Any typestore message on any topic (e.g. the robot's /imu/data as it arrived)."""
        self.write_cdr(topic, typename, serialize(msg, typename), log_time_ns, publish_time_ns)

    def write_cdr(
        self, topic: str, typename: str, data: bytes, log_time_ns: int, publish_time_ns: int | None = None
    ) -> None:
        """CDR bytes as received (a zenoh sample's payload), without decoding them."""
        self.start()
        cid = self._channel(topic, typename)
        self._sequence[cid] += 1
        self._writer.add_message(
            channel_id=cid,
            log_time=int(log_time_ns),
            data=bytes(data),
            publish_time=int(log_time_ns if publish_time_ns is None else publish_time_ns),
            sequence=self._sequence[cid] & 0xFFFFFFFF,  # uint32 in MCAP
        )
        self.counts[topic] = self.counts.get(topic, 0) + 1

    def write(self, msg: Telemetry | Event | SensorFrame | ActuatorCommand, log_time_ns: int) -> None:
        """A stairpilot message on its topic (:data:`TOPICS`); publish time = log time
        (the message's own stamp_s is robot time, kept inside the message)."""
        topic, typename = TOPICS[type(msg)]
        self.write_ros(topic, typename, to_ros(msg), log_time_ns)
