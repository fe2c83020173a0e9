"""What reaches the agent node, judged in its loop: pure, bytes in, messages or refusals out.

The zenoh callbacks of :mod:`robot_agent.node.agent_node` only queue raw payloads
(and query objects); everything here runs in the control loop and does no I/O.

* Sensor frames: decoded strictly, except that a frame whose *only* fault is a
  non-finite number (``WireError.kind == "nonfinite"``) is passed on as it is,
  NaN and all, so the core's supervisor sees it and holds (``sensor_nonfinite``)
  instead of the frame silently vanishing (which would only hold 15 ms later,
  as ``sensor_stale``). Every other bad frame is dropped and counted.
* Commands: a command arrives as a query on ``cmd/<tag>``; the tag in the key
  must be a known command and equal the payload's ``command`` field. Anything
  else becomes a refusal Ack (``malformed`` or ``unknown_command``) that the
  loop replies at once; the core never sees it.
* Heartbeats and manual setpoints: decoded strictly; a bad one is dropped and
  counted.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields

import msgspec

from robot_agent.estimation.estimator import frame_is_finite
from shared.messages import (
    COMMANDS,
    Ack,
    Command,
    Heartbeat,
    ManualSetpoint,
    RefusalCode,
    SensorFrame,
    WireError,
)
from shared.wire import decode, decode_command

MAX_ACK_COMMAND_CHARS = 64  # Ack.command's wire limit

# msgspec's own decoder: types and fields checked, finiteness not (that is shared.wire's extra rule)
_LENIENT_SENSOR_DECODER = msgspec.msgpack.Decoder(SensorFrame)


@dataclass
class InputCounts:
    """What arrived since the node started, and what was dropped (counts)."""

    sensor_frames: int = 0  # decoded and handed to the core
    sensor_nonfinite: int = 0  # of those, with a NaN or infinite reading (the supervisor holds)
    sensor_dropped: int = 0  # undecodable: dropped
    heartbeats: int = 0
    heartbeats_dropped: int = 0
    manual: int = 0
    manual_dropped: int = 0
    commands: int = 0  # handed to the core
    commands_refused: int = 0  # refused here: malformed, wrong key, unknown command

    def dropped_total(self) -> int:
        return self.sensor_dropped + self.heartbeats_dropped + self.manual_dropped + self.commands_refused

    def as_dict(self) -> dict[str, int]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


def read_sensor_frame(payload: bytes) -> SensorFrame:
    """The frame in ``payload``; WireError unless it decodes or its only fault is a
    non-finite number, in which case the non-finite frame itself is returned."""
    try:
        return decode(payload, SensorFrame)
    except WireError as exc:
        if exc.kind != "nonfinite":
            raise
        # schema and types passed before the finiteness check raised: only the NaN/inf is wrong
        return _LENIENT_SENSOR_DECODER.decode(payload)


def command_name_of(key_expr: str) -> str:
    """The last chunk of a command key (``stairpilot/<id>/cmd/<name>``)."""
    return str(key_expr).rsplit("/", 1)[-1]


def _tag(cmd: object) -> str:
    return type(cmd).__struct_config__.tag  # type: ignore[attr-defined]


def refusal(request_id: str, command: str, code: RefusalCode, text: str) -> Ack:
    """A refusal Ack; ``command`` is cut to the wire's 64 characters."""
    return Ack(request_id=request_id, command=command[:MAX_ACK_COMMAND_CHARS], accepted=False, code=code,
               text=text)


def read_command(key_expr: str, payload: bytes | None) -> Command | Ack:
    """The command of a query on ``key_expr``, or the refusal Ack to reply instead.

    A payload that does not decode is refused ``malformed`` with the decoder's
    reason and an empty request id (it could not be read). A decodable command
    on the wrong key is refused with its own request id: ``unknown_command``
    when the key names no command, ``malformed`` when it names another one.
    """
    name = command_name_of(key_expr)
    known = name in COMMANDS
    try:
        cmd = decode_command(payload)
    except WireError as exc:
        if not known:
            return refusal("", name, RefusalCode.UNKNOWN_COMMAND,
                           f"unknown command {name!r} in the key; allowed: {', '.join(COMMANDS)} ({exc})")
        return refusal("", name, RefusalCode.MALFORMED, str(exc))
    tag = _tag(cmd)
    if not known:
        return refusal(cmd.request_id, tag, RefusalCode.UNKNOWN_COMMAND,
                       f"unknown command {name!r} in the key; allowed: {', '.join(COMMANDS)}")
    if tag != name:
        return refusal(cmd.request_id, tag, RefusalCode.MALFORMED,
                       f"a {tag!r} command was sent on the key of {name!r}; "
                       f"the key's last chunk must be the command's tag")
    return cmd


def read_heartbeat(payload: bytes) -> Heartbeat:
    """A heartbeat; WireError if the payload is not one."""
    return decode(payload, Heartbeat)


def read_manual(payload: bytes) -> ManualSetpoint:
    """A manual setpoint; WireError if the payload is not one."""
    return decode(payload, ManualSetpoint)


def split_frames(frames: Sequence[SensorFrame]) -> tuple[list[SensorFrame], SensorFrame | None]:
    """(frames to fold into the estimator first, the one frame for the core's step).

    The estimator wants every IMU sample (its filters integrate the gyro between
    stamps), the rest of the step runs once per tick. The step frame is the
    newest, unless a frame of the batch is non-finite: then the newest
    non-finite one, so the supervisor holds whatever came after it.
    """
    if not frames:
        return [], None
    bad = [f for f in frames if not frame_is_finite(f)]
    if bad:
        return [f for f in frames if frame_is_finite(f)], bad[-1]
    return list(frames[:-1]), frames[-1]


def newest_manual(setpoints: Sequence[ManualSetpoint], holder: str | None) -> ManualSetpoint | None:
    """The setpoint for the core: the control holder's newest, else the newest of anyone's
    (which the core ignores), so an observer's setpoints cannot mask the holder's."""
    for sp in reversed(setpoints):
        if holder is not None and sp.operator_id == holder:
            return sp
    return setpoints[-1] if setpoints else None
