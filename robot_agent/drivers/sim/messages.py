"""What the simulator driver node publishes besides sensor frames: truth and status.

Both go on the simulator's own keys (``keys.truth``, ``keys.sim_status``) for
tests, monitors and rerun, never to the agent, so they live here and not in
shared.messages. msgpack like every wire message; decoding is strict (unknown
fields, wrong types, a negative count, a non-finite number or another schema
version are refused with :class:`shared.wire.WireError`).
"""

from __future__ import annotations

import math
from typing import Annotated, Any

import msgspec

from robot_agent.drivers.sim.truth import Truth
from shared.messages import ID_PATTERN, SCHEMA_VERSION, WireError

Count = Annotated[int, msgspec.Meta(ge=0, le=2**63 - 1)]
MAX_STATUS_TEXT = 200  # characters of the newest refusal reason carried in a status


class SimStatus(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """Driver node -> tests and monitors, at ~1 Hz: is the real-time loop healthy?

    Times in s; counts since the node started.
    """

    schema: int = SCHEMA_VERSION
    robot_id: str
    seq: Count
    sim_time_s: float  # simulation time of the newest sensor sample
    wall_time_s: float  # monotonic time since the real-time loop started
    frames_published: Count
    commands_valid: Count  # actuator commands accepted
    commands_refused: Count  # malformed, non-finite or out of range (each one counted)
    commands_dropped: Count  # arrived faster than the loop could judge them (queue full)
    motors_stopped: bool  # no valid command for the profile's driver_command_timeout_s: tracks 0, flippers held
    missed_deadlines: Count  # ticks that started a whole IMU period or more late
    skipped_ticks: Count  # periods given up after a stall longer than MAX_CATCH_UP_S
    tick_p50_s: float  # work per tick (step, publish, rerun), since the start
    tick_p99_s: float
    tick_max_s: float
    late_p99_s: float  # how late ticks started against their deadlines
    cpu_s: float  # process CPU time since the start
    last_refusal: Annotated[str, msgspec.Meta(max_length=MAX_STATUS_TEXT)] = ""


_ENCODER = msgspec.msgpack.Encoder()
_STATUS_DECODER = msgspec.msgpack.Decoder(SimStatus)
_TRUTH_DECODER = msgspec.msgpack.Decoder(Truth)


def encode_status(status: SimStatus) -> bytes:
    return _ENCODER.encode(status)


def encode_truth(truth: Truth) -> bytes:
    return _ENCODER.encode(truth)


def _payload_bytes(payload: Any) -> bytes:
    if isinstance(payload, (bytes, bytearray, memoryview)):
        return bytes(payload)
    return payload.to_bytes()  # a zenoh ZBytes


def _decode(decoder: msgspec.msgpack.Decoder, payload: Any, name: str) -> Any:
    try:
        msg = decoder.decode(_payload_bytes(payload))
    except msgspec.ValidationError as exc:
        raise WireError(f"bad {name} message: {exc}", "invalid") from None
    except msgspec.DecodeError as exc:
        raise WireError(f"bad {name} message: not msgpack ({exc})", "malformed") from None
    for field in msg.__struct_fields__:
        value = getattr(msg, field)
        if isinstance(value, float) and not math.isfinite(value):
            raise WireError(f"bad {name} message: field `$.{field}` = {value!r} is not finite", "nonfinite")
    return msg


def decode_status(payload: Any) -> SimStatus:
    """A SimStatus from msgpack bytes or a zenoh ZBytes; WireError if it is not one."""
    msg = _decode(_STATUS_DECODER, payload, "SimStatus")
    if msg.schema != SCHEMA_VERSION:
        raise WireError(f"bad SimStatus message: schema version {msg.schema!r} is not {SCHEMA_VERSION}", "version")
    if not ID_PATTERN.fullmatch(msg.robot_id):
        raise WireError(f"bad SimStatus message: robot id {msg.robot_id!r} is not allowed", "id")
    return msg


def decode_truth(payload: Any) -> Truth:
    """A Truth from msgpack bytes or a zenoh ZBytes; WireError if it is not one."""
    return _decode(_TRUTH_DECODER, payload, "Truth")
