"""Strict, safe encoding and decoding of the wire messages (shared.messages).

msgpack on zenoh (:func:`encode`, :func:`decode`, :func:`decode_command`) and
JSON for files, one message a line (:func:`encode_json`, :func:`decode_json`).

Decoding refuses, with one :class:`WireError` line saying what was wrong, a
payload that is missing or too large, not msgpack/JSON, of the wrong shape
(wrong types, missing or unknown fields, wrong tuple lengths, out-of-range
enums or integers), of another schema version, with a non-finite number
anywhere, or with a bad robot/operator/request id. Encoding refuses the same
things, so whatever :func:`encode` sends, :func:`decode` accepts.

Validation sits where messages come in from the network: :func:`decode`
refuses everything above, whoever sent it. :func:`encode` refuses the same
things (for values whose origin this process cannot vouch for: a script, a
test, a user's numbers); :func:`encode_trusted` is msgspec's encoder alone plus
the size limit, for values the project makes itself and has already judged (a
sensor frame its simulator sampled, a command its core computed, telemetry):
what it sends, the receiver's :func:`decode` still judges.

Decoders and encoders are built once per type and reused (the sensor and
actuator messages run at 200 Hz). The checks msgspec's types cannot express
(finiteness, schema, ids, event codes) take a fast path per message type: one
sum of every float field is finite exactly when every field is (a NaN or an
infinity anywhere makes it non-finite; finite fields overflow only beyond
1e308); only a message that fails it is walked field by field, to name what
was wrong.
"""

from __future__ import annotations

import enum
import math
import re
import typing
from dataclasses import dataclass
from typing import Any, TypeVar

import msgspec

from shared.messages import (
    COMMANDS,
    EVENT_CODES,
    ID_PATTERN,
    ID_RULE,
    MAX_JSON_BYTES,
    MAX_PAYLOAD_BYTES,
    MESSAGE_TYPES,
    SCHEMA_VERSION,
    Ack,
    Command,
    RobotState,
    Telemetry,
    WireError,
)

__all__ = ["WireError", "encode", "encode_trusted", "decode", "decode_command", "encode_json", "decode_json"]

T = TypeVar("T")

_ID_FIELDS = ("robot_id", "operator_id", "request_id", "session_id")
# (message type, field) whose id may also be "": nobody holds control; an unreadable command.
_EMPTY_ID_ALLOWED = frozenset({(Telemetry, "controller"), (RobotState, "controller"), (Ack, "request_id")})
_MSGPACK_ENCODER = msgspec.msgpack.Encoder()
_JSON_ENCODER = msgspec.json.Encoder()
_MSGPACK_DECODERS = {t: msgspec.msgpack.Decoder(t) for t in MESSAGE_TYPES}
_JSON_DECODERS = {t: msgspec.json.Decoder(t) for t in MESSAGE_TYPES}


# ---------------------------------------------------------------- public API


def encode(msg: msgspec.Struct) -> bytes:
    """The msgpack bytes of a message; WireError if :func:`decode` would refuse them."""
    payload = _encode_with(_MSGPACK_ENCODER, msg)
    decode(payload, type(msg))  # one codec decides validity both ways
    return payload


def encode_trusted(msg: msgspec.Struct) -> bytes:
    """The msgpack bytes of a message this process made and vouches for (no field checks; the
    receiver's :func:`decode` judges them). WireError only if it is larger than the payload limit."""
    payload = _MSGPACK_ENCODER.encode(msg)
    if len(payload) > MAX_PAYLOAD_BYTES:
        raise WireError(f"cannot encode {type(msg).__name__}: {len(payload)} bytes is larger than the "
                        f"{MAX_PAYLOAD_BYTES}-byte limit", "too_large")
    return payload


def decode(payload: Any, type_: type[T] | Any) -> T:
    """The message of ``type_`` in msgpack ``payload`` (bytes-like or zenoh ZBytes).

    ``type_`` is a message Struct or the ``Command`` union. Raises WireError.
    """
    try:
        decoder = _MSGPACK_DECODERS.get(type_)
    except TypeError:  # unhashable: a caller's bug, said below
        decoder = None
    if decoder is not None and type(payload) is bytes and 0 < len(payload) <= MAX_PAYLOAD_BYTES:
        try:  # the usual case, without the checks of _as_bytes that bytes of this size pass
            msg = decoder.decode(payload)
        except msgspec.MsgspecError:
            return _decode_with(decoder, payload, type_)  # again, to say what was wrong
        if not _FAST_CHECKS[type(msg)](msg):
            _full_check(msg)
        return msg
    decoder = _decoder(_MSGPACK_DECODERS, type_)
    return _decode_with(decoder, _as_bytes(payload, type_, MAX_PAYLOAD_BYTES), type_)


def decode_command(payload: Any) -> Command:
    """Any operator command (the ``command`` field says which); raises WireError."""
    return decode(payload, Command)


def encode_json(msg: msgspec.Struct) -> bytes:
    """The compact one-line JSON of a message (no newline added); WireError as :func:`encode`."""
    payload = _encode_with(_JSON_ENCODER, msg)
    decode_json(payload, type(msg))
    return payload


def decode_json(payload: Any, type_: type[T] | Any) -> T:
    """The message of ``type_`` in JSON text (bytes or str, e.g. one line of a .jsonl file)."""
    if isinstance(payload, str):
        payload = payload.encode("utf-8", errors="surrogatepass")
    decoder = _decoder(_JSON_DECODERS, type_)
    return _decode_with(decoder, _as_bytes(payload, type_, MAX_JSON_BYTES), type_)


# ---------------------------------------------------------------- internals


@dataclass(frozen=True)
class _Rules:
    """What msgspec's types cannot say about one message type, read off its fields once."""

    floats: tuple[str, ...]  # float or float | None
    float_tuples: tuple[str, ...]  # tuple[float, ...]
    nested: tuple[str, ...]  # lists, dicts, Structs: walked item by item
    ids: tuple[tuple[str, bool], ...]  # (field, may be "")
    free_code: bool  # a plain-str `code` field, limited to EVENT_CODES


def _rules_of(cls: type) -> _Rules:
    floats, float_tuples, nested, ids = [], [], [], []
    for field, hint in typing.get_type_hints(cls).items():
        args = typing.get_args(hint)
        if hint is float or (args and set(args) == {float, type(None)}):
            floats.append(field)
        elif typing.get_origin(hint) is tuple and args and all(a is float for a in args):
            float_tuples.append(field)
        elif typing.get_origin(hint) in (list, dict) or any(
            isinstance(a, type) and issubclass(a, msgspec.Struct) for a in (hint, *args)
        ):
            nested.append(field)
        elif field in _ID_FIELDS or field == "controller":
            ids.append((field, (cls, field) in _EMPTY_ID_ALLOWED))
    free_code = typing.get_type_hints(cls).get("code") is str
    return _Rules(tuple(floats), tuple(float_tuples), tuple(nested), tuple(ids), free_code)


def _fast_check_of(cls: type, rules: _Rules) -> Any:
    """A function ``msg -> bool``, True when ``msg`` (of ``cls``, as msgspec decoded it) obeys
    every rule of :func:`_full_check`: schema, ids, event code and one sum of its floats
    (module docstring). False says only "look closer": :func:`_full_check` names the fault."""
    terms = [f"(m.{f} if m.{f} is not None else 0.0)" if _optional_float(cls, f) else f"m.{f}" for f in rules.floats]
    hints = typing.get_type_hints(cls)
    for f in rules.float_tuples:
        terms += [f"m.{f}[{i}]" for i in range(len(typing.get_args(hints[f])))]
    tests = ["m.schema == SCHEMA_VERSION"]
    if terms:
        tests.append("isfinite(" + " + ".join(terms) + ")")
    for field, may_be_empty in rules.ids:
        tests.append(f"(fullmatch(m.{field}) is not None" + (f" or m.{field} == '')" if may_be_empty else ")"))
    if rules.free_code:
        tests.append("m.code in EVENT_CODES")
    for field in rules.nested:
        tests.append(f"nonfinite_at(m.{field}) is None")
    namespace = {"isfinite": math.isfinite, "fullmatch": ID_PATTERN.fullmatch, "SCHEMA_VERSION": SCHEMA_VERSION,
                 "EVENT_CODES": EVENT_CODES, "nonfinite_at": _nonfinite_at}
    exec(f"def ok(m):\n    return {' and '.join(tests)}\n", namespace)  # one expression per type, built once
    return namespace["ok"]


def _optional_float(cls: type, field: str) -> bool:
    return type(None) in typing.get_args(typing.get_type_hints(cls)[field])


def _check(msg: Any) -> None:
    """Refuse, with WireError, what msgspec's types cannot: schema, finiteness, ids, codes."""
    if not _FAST_CHECKS[type(msg)](msg):
        _full_check(msg)


def _full_check(msg: Any) -> None:
    """:func:`_check` field by field, raising WireError for the first fault (the slow path)."""
    cls = type(msg)
    name = cls.__name__
    rules = _RULES[cls]
    if msg.schema != SCHEMA_VERSION:
        raise WireError(
            f"bad {name} message: schema version {msg.schema!r} is not supported; "
            f"this build speaks version {SCHEMA_VERSION}",
            "version",
        )
    for field, may_be_empty in rules.ids:
        value = getattr(msg, field)
        if not (ID_PATTERN.fullmatch(value) or (may_be_empty and value == "")):
            raise WireError(
                f"bad {name} message: field `$.{field}` = {value!r} is not allowed; use {ID_RULE}"
                + (' (or "" for none)' if may_be_empty else ""),
                "id",
            )
    if rules.free_code and msg.code not in EVENT_CODES:
        allowed = ", ".join(sorted(c for c in EVENT_CODES if c))
        raise WireError(
            f"bad {name} message: field `$.code` = {msg.code!r} is not allowed; "
            f'use "" or a hold reason, pause reason or refusal code: {allowed}'
        )
    for field in rules.floats:
        value = getattr(msg, field)
        if value is not None and not math.isfinite(value):
            _refuse_nonfinite(name, f".{field}", value)
    for field in rules.float_tuples:
        for i, value in enumerate(getattr(msg, field)):
            if not math.isfinite(value):
                _refuse_nonfinite(name, f".{field}[{i}]", value)
    for field in rules.nested:
        found = _nonfinite_at(getattr(msg, field))
        if found is not None:
            _refuse_nonfinite(name, f".{field}{found[0]}", found[1])


def _refuse_nonfinite(name: str, path: str, value: float) -> typing.NoReturn:
    raise WireError(
        f"bad {name} message: field `${path}` = {value!r} is not allowed; every number must be finite",
        "nonfinite",
    )


def _nonfinite_at(value: Any) -> tuple[str, float] | None:
    """(path, value) of the first non-finite float anywhere in value, or None."""
    if type(value) is float:
        return None if math.isfinite(value) else ("", value)
    if isinstance(value, msgspec.Struct):
        items: Any = ((f".{k}", getattr(value, k)) for k in value.__struct_fields__)
    elif isinstance(value, (tuple, list)):
        items = ((f"[{i}]", v) for i, v in enumerate(value))
    elif isinstance(value, dict):
        items = ((f"[{k!r}]", v) for k, v in value.items())
    else:
        return None
    for step, item in items:
        found = _nonfinite_at(item)
        if found is not None:
            return step + found[0], found[1]
    return None


def _type_name(type_: Any) -> str:
    return getattr(type_, "__name__", None) or "Command"


def _as_bytes(payload: Any, type_: Any, limit: int) -> bytes | bytearray | memoryview:
    name = _type_name(type_)
    if payload is None:  # e.g. a zenoh query sent without a payload
        raise WireError(f"bad {name} message: no payload", "empty")
    if not isinstance(payload, (bytes, bytearray, memoryview)):
        import zenoh  # only here: a sample's payload, handed over as it came

        if not isinstance(payload, zenoh.ZBytes):
            raise TypeError(f"decode takes bytes or zenoh.ZBytes, not {type(payload).__name__}")
        payload = payload.to_bytes()
    size = memoryview(payload).nbytes
    if size == 0:
        raise WireError(f"bad {name} message: empty payload", "empty")
    if size > limit:
        raise WireError(f"bad {name} message: {size} bytes is larger than the {limit}-byte limit", "too_large")
    return payload


def _decode_with(decoder: Any, data: Any, type_: Any) -> Any:
    name = _type_name(type_)
    try:
        msg = decoder.decode(data)
    except msgspec.ValidationError as exc:
        raise WireError(f"bad {name} message: {exc}{_allowed_suffix(type_, str(exc))}", "invalid") from None
    except msgspec.DecodeError as exc:
        raise WireError(f"bad {name} message: not {_format_of(decoder)} ({exc})", "malformed") from None
    _check(msg)
    return msg


def _encode_with(encoder: Any, msg: Any) -> bytes:
    if not isinstance(msg, msgspec.Struct):
        raise WireError(f"cannot encode {type(msg).__name__}: not a message Struct", "unencodable")
    try:
        return encoder.encode(msg)
    except (TypeError, OverflowError, ValueError, msgspec.EncodeError) as exc:
        raise WireError(f"cannot encode {type(msg).__name__}: {exc}", "unencodable") from None


def _format_of(decoder: Any) -> str:
    return "JSON" if isinstance(decoder, msgspec.json.Decoder) else "msgpack"


def _decoder(decoders: dict[Any, Any], type_: Any) -> Any:
    try:
        return decoders[type_]
    except (KeyError, TypeError):
        raise TypeError(f"{type_!r} is not a wire message type") from None  # a caller's bug


_AT_TOP_FIELD = re.compile(r"Invalid (?:enum )?value .* - at `\$\.(\w+)`$")


def _allowed_suffix(type_: Any, text: str) -> str:
    """'; allowed: ...' for a bad enum value or command tag in a top-level field."""
    m = _AT_TOP_FIELD.match(text)
    if not m:
        return ""
    field = m.group(1)
    if field == "command" and type_ is Command:
        return "; allowed: " + ", ".join(COMMANDS)
    enum_type = _enum_of_field(type_, field)
    if enum_type is None:
        return ""
    return "; allowed: " + ", ".join(e.value for e in enum_type)


def _enum_of_field(type_: Any, field: str) -> type[enum.Enum] | None:
    types = typing.get_args(type_) if type_ is Command else (type_,)
    for t in types:
        hint = typing.get_type_hints(t).get(field)
        for cand in (hint, *typing.get_args(hint)):  # X or X | None
            if isinstance(cand, type) and issubclass(cand, enum.Enum):
                return cand
    return None


# every concrete message class a decoder can return
_RULES = {
    cls: _rules_of(cls)
    for t in MESSAGE_TYPES
    for cls in (typing.get_args(t) if t is Command else (t,))
}
_FAST_CHECKS = {cls: _fast_check_of(cls, rules) for cls, rules in _RULES.items()}
