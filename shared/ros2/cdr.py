"""CDR bytes <-> ROS 2 messages, through rosbags (little-endian CDR with its
4-byte encapsulation header ``00 01 00 00``, what rmw_zenoh puts on the wire).

A payload that is not a valid message of the expected type is refused with
:class:`CdrError`, never a crash deep in the decoder.
"""

from __future__ import annotations

from typing import Any

from shared.ros2.types import msg_class, typestore

__all__ = ["CDR_LE_HEADER", "CdrError", "serialize", "deserialize", "typename_of"]

CDR_LE_HEADER = b"\x00\x01\x00\x00"  # encapsulation CDR_LE, options 0


class CdrError(ValueError):
    """Bytes that do not decode as the expected message type."""


def typename_of(msg: Any) -> str:
    name = getattr(type(msg), "__msgtype__", None) or getattr(msg, "__msgtype__", None)
    if not isinstance(name, str):
        raise TypeError(f"{type(msg).__name__} is not a rosbags message")
    return name


def serialize(msg: Any, typename: str | None = None) -> bytes:
    """CDR (little-endian) bytes of a message; the type is the message's own unless given."""
    name = typename or typename_of(msg)
    return bytes(typestore().serialize_cdr(msg, name))


def deserialize(data: bytes | bytearray | memoryview, typename: str) -> Any:
    msg_class(typename)  # KeyError for an unknown type: a caller's bug, not bad data
    raw = bytes(data)
    if len(raw) < len(CDR_LE_HEADER) or raw[1] not in (0, 1) or raw[0] != 0:
        raise CdrError(f"{typename}: {len(raw)} bytes without a CDR encapsulation header")
    try:
        msg = typestore().deserialize_cdr(raw, typename)
    except Exception as exc:  # rosbags raises struct/index/assertion/unicode errors on bad data
        raise CdrError(f"{typename}: not a valid CDR payload ({type(exc).__name__}: {exc})") from None
    return msg
