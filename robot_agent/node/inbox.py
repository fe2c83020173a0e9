"""What reaches the agent node, judged in its loop: pure, bytes in, messages or refusals out.

The zenoh callbacks of :mod:`robot_agent.node.agent_node` only queue raw payloads
(and query objects); everything here runs in the control loop and does no I/O.

* Sensor frames: decoded strictly, except that a frame whose *only* fault is a
  non-finite number (``WireError.kind == "nonfinite"``) is passed on as it is,
  NaN and all, so the core's supervisor sees it and holds (``sensor_nonfinite``)
  instead of the frame silently vanishing (which would only hold 15 ms later,
  as ``sensor_stale``). Every other bad frame is dropped and counted.
* Commands: a command arrives as a query on ``cmd/<tag>/<name>``; the tag in
  the key must be a known command and equal the payload's ``command`` field.
  Anything else becomes a refusal Ack (``malformed`` or ``unknown_command``)
  that the loop replies at once; the core never sees it.
* Identity: the operator the agent acts for is the **name in the key**
  (``keys.operator_of``), the one the router's access control binds to a
  certificate, never the payload's word for it. A command, heartbeat or
  setpoint whose ``operator_id`` is not that name is refused
  (``identity_mismatch``), and one on a key whose name is not concrete (a
  wildcard) is refused ``malformed``: :func:`identity_problem`.
* Heartbeats and manual setpoints: decoded strictly; a bad one, or one whose
  identity does not hold, is dropped and counted.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields

import msgspec

from robot_agent.estimation.estimator import frame_is_finite
from shared import keys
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
    sensor_untrusted: int = 0  # refused as not the driver's stream (robot_agent.node.sensor_guard)
    heartbeats: int = 0
    heartbeats_dropped: int = 0  # undecodable
    heartbeats_refused: int = 0  # another operator's name, or a wildcard key
    manual: int = 0
    manual_dropped: int = 0
    manual_refused: int = 0
    commands: int = 0  # handed to the core
    commands_refused: int = 0  # refused here: malformed, wrong key, unknown command, identity mismatch

    def dropped_total(self) -> int:
        return (self.sensor_dropped + self.sensor_untrusted + self.heartbeats_dropped + self.heartbeats_refused + self.manual_dropped
                + self.manual_refused + self.commands_refused)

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


COMMAND_KEY_CHUNKS = 5  # stairpilot/<id>/cmd/<command>/<name>


def command_name_of(key_expr: str) -> str:
    """The command chunk of a command key (``stairpilot/<id>/cmd/<command>/<name>``); "" when the
    key is not of that shape."""
    parts = str(key_expr).split("/")
    if len(parts) != COMMAND_KEY_CHUNKS or parts[2] != keys.COMMAND:
        return ""
    return parts[3]


def identity_problem(key_expr: str, operator_id: str) -> tuple[RefusalCode, str] | None:
    """Why an input on ``key_expr`` claiming ``operator_id`` may not act, or None if it may.

    The name in the key is the only identity the network vouches for (docs/security.md).
    """
    name = keys.operator_of(key_expr)
    if name is None:
        return RefusalCode.MALFORMED, (f"the key {str(key_expr)!r} names no single operator (a wildcard, or "
                                       f"not an operator key); send on cmd/<command>/<your name>")
    if operator_id != name:
        return RefusalCode.IDENTITY_MISMATCH, (f"operator_id {operator_id!r} is not {name!r}, the name in the key: "
                                               f"the agent acts only for the name the key carries")
    return None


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
    when the key names no command, ``malformed`` when it names another one or
    no single operator, ``identity_mismatch`` when its ``operator_id`` is not the
    name in the key.
    """
    name = command_name_of(key_expr) or str(key_expr).rsplit("/", 1)[-1]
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
                       f"the key's command chunk must be the command's tag")
    problem = identity_problem(key_expr, cmd.operator_id)
    if problem is not None:
        return refusal(cmd.request_id, tag, problem[0], f"{tag} refused: {problem[1]}")
    return cmd


class IdentityRefused(ValueError):
    """A heartbeat or setpoint that decodes but may not act: ``code`` and the text say why."""

    def __init__(self, code: RefusalCode, text: str) -> None:
        super().__init__(text)
        self.code = code


def read_heartbeat(key_expr: str, payload: bytes) -> Heartbeat:
    """The heartbeat put on ``key_expr``; WireError if the payload is not one, IdentityRefused
    if its operator is not the name in the key."""
    hb = decode(payload, Heartbeat)
    problem = identity_problem(key_expr, hb.operator_id)
    if problem is not None:
        raise IdentityRefused(*problem)
    return hb


def read_manual(key_expr: str, payload: bytes) -> ManualSetpoint:
    """The manual setpoint put on ``key_expr``; WireError or IdentityRefused as read_heartbeat."""
    sp = decode(payload, ManualSetpoint)
    problem = identity_problem(key_expr, sp.operator_id)
    if problem is not None:
        raise IdentityRefused(*problem)
    return sp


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
