"""Property tests of the wire codec (Hypothesis): valid messages of every type
round-trip exactly through msgpack and JSON; random and mutated payloads never
crash a decoder (a message or WireError, nothing else); whatever a decoder
accepts obeys the rules of docs/messages.md, restated here independently."""

from __future__ import annotations

import enum
import math
import re
import typing
from typing import Any

import msgspec
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from shared import messages as m
from shared.wire import WireError, decode, decode_command, decode_json, encode, encode_json

# The rules as docs/messages.md states them, written out again here (not imported)
# so that a decoder that accepts something the document forbids fails a test.
ID_RE = re.compile(r"[A-Za-z0-9_.@-]{1,64}")
INT64_MAX = 2**63 - 1
SCHEMA = 2  # the wire schema version docs/messages.md names
ID_FIELDS = {"robot_id", "operator_id", "request_id", "session_id", "controller"}
EMPTY_ID_OK = {("Telemetry", "controller"), ("RobotState", "controller"), ("Ack", "request_id")}

ids = st.from_regex(r"[A-Za-z0-9_.@-]{1,64}", fullmatch=True)
finite = st.floats(allow_nan=False, allow_infinity=False)
short_text = st.text(max_size=40)

CONCRETE_TYPES: tuple[type, ...] = tuple(t for t in m.MESSAGE_TYPES if isinstance(t, type))


def _int_strategy(hint: Any) -> st.SearchStrategy[int]:
    lo, hi = -INT64_MAX - 1, INT64_MAX
    for meta in getattr(hint, "__metadata__", ()):
        lo = meta.ge if getattr(meta, "ge", None) is not None else lo
        hi = meta.le if getattr(meta, "le", None) is not None else hi
    return st.integers(lo, hi)


def _field_strategy(cls: type, name: str, hint: Any) -> st.SearchStrategy[Any]:
    base = typing.get_args(hint)[0] if typing.get_origin(hint) is typing.Annotated else hint
    args = typing.get_args(base)
    if name in ID_FIELDS:
        return st.just("") | ids if (cls.__name__, name) in EMPTY_ID_OK else ids
    if cls is m.Event and name == "code":
        return st.sampled_from(sorted(m.EVENT_CODES))
    if base is float:
        return finite
    if base is int:
        return _int_strategy(hint)
    if base is bool:
        return st.booleans()
    if base is str:
        return short_text
    if isinstance(base, type) and issubclass(base, enum.Enum):
        return st.sampled_from(list(base))
    if isinstance(base, type) and issubclass(base, msgspec.Struct):
        return message(base)
    origin = typing.get_origin(base)
    if origin is typing.Literal:
        return st.sampled_from(args)
    if origin is tuple:
        return st.tuples(*(_field_strategy(cls, name, a) for a in args))
    if origin is list:
        return st.lists(_field_strategy(cls, name, args[0]), max_size=4)
    if origin is dict:
        return st.dictionaries(st.text(max_size=12), _field_strategy(cls, name, args[1]), max_size=5)
    if type(None) in args:  # X | None
        (inner,) = [a for a in args if a is not type(None)]
        return st.none() | _field_strategy(cls, name, inner)
    raise AssertionError(f"no strategy for {cls.__name__}.{name}: {hint!r}")


def message(cls: type) -> st.SearchStrategy[Any]:
    """Any valid instance of a message Struct (``schema`` left at its default)."""
    hints = typing.get_type_hints(cls, include_extras=True)
    fields = {
        f.name: _field_strategy(cls, f.name, hints[f.name])
        for f in msgspec.structs.fields(cls)
        if f.name != "schema"
    }
    return st.builds(cls, **fields)


any_message = st.sampled_from(CONCRETE_TYPES).flatmap(message)

# anything msgpack can carry, including what the rules refuse
msgpack_values = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-(2**63), 2**64 - 1)
    | st.floats()
    | st.text(max_size=70)
    | st.binary(max_size=10),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
    max_leaves=8,
)
# the values a careless or hostile sender is most likely to put in a field
edge_values = st.sampled_from(
    [math.nan, math.inf, -math.inf, -0.0, 1e308, -1, 2**63, 2**64 - 1, True, False, None,
     "", " ", "a b", "x" * 65, "ü", "idle", "abort", 2, [], {}, [0.0, 0.0], [0.0] * 4]
)
hostile_values = edge_values | msgpack_values


def assert_obeys_the_rules(msg: Any) -> None:
    """What docs/messages.md promises of every message a decoder returns."""
    cls = type(msg)
    assert cls in CONCRETE_TYPES
    assert msg.schema == SCHEMA
    for name in msgspec.structs.asdict(msg):
        value = getattr(msg, name)
        if name in ID_FIELDS:
            assert ID_RE.fullmatch(value) or ((cls.__name__, name) in EMPTY_ID_OK and value == "")
        if name in ("seq", "steps_passed"):
            assert 0 <= value <= INT64_MAX
    if cls is m.Event:
        assert msg.code == "" or msg.code in {c.value for c in m.HoldReason} | {
            c.value for c in m.PauseReason} | {c.value for c in m.RefusalCode}
    for value in _floats_in(msgspec.to_builtins(msg)):
        assert math.isfinite(value)


def _floats_in(value: Any) -> typing.Iterator[float]:
    if isinstance(value, float):
        yield value
    elif isinstance(value, (list, tuple)):
        for v in value:
            yield from _floats_in(v)
    elif isinstance(value, dict):
        for v in value.values():
            yield from _floats_in(v)


FUZZ = settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
ALL_DECODE_TYPES = m.MESSAGE_TYPES  # the concrete Structs and the Command union


def decode_or_refuse(payload: Any, type_: Any, *, json: bool = False) -> Any:
    """The decoded message (checked against the rules) or None for a WireError."""
    try:
        msg = (decode_json if json else decode)(payload, type_)
    except WireError as err:
        assert "\n" not in str(err) and str(err).startswith("bad ")
        return None
    assert_obeys_the_rules(msg)
    # anything a decoder accepts, the encoder accepts too and reproduces
    assert (decode_json if json else decode)((encode_json if json else encode)(msg), type(msg)) == msg
    return msg


# ---------------------------------------------------------------- round trips


@FUZZ
@given(any_message)
def test_every_message_round_trips_exactly_through_msgpack(msg):
    payload = encode(msg)
    assert len(payload) <= m.MAX_PAYLOAD_BYTES
    back = decode(payload, type(msg))
    assert back == msg and type(back) is type(msg)
    assert encode(back) == payload  # bit-exact, -0.0 and all


@FUZZ
@given(any_message)
def test_every_message_round_trips_exactly_through_json(msg):
    line = encode_json(msg)
    assert b"\n" not in line  # one message, one line of a .jsonl file
    back = decode_json(line, type(msg))
    assert back == msg and type(back) is type(msg)
    assert decode_json(line.decode("utf-8") + "\n", type(msg)) == msg  # as read from a file
    assert encode_json(back) == line


@FUZZ
@given(st.sampled_from(list(m.COMMANDS.values())).flatmap(message))
def test_every_command_decodes_through_the_tagged_union(cmd):
    back = decode_command(encode(cmd))
    assert back == cmd and type(back) is type(cmd)
    assert decode_json(encode_json(cmd), m.Command) == cmd


# ---------------------------------------------------------------- garbage in


@FUZZ
@given(st.sampled_from(ALL_DECODE_TYPES), st.binary(max_size=400))
def test_random_bytes_never_crash_a_decoder(type_, payload):
    decode_or_refuse(payload, type_)
    decode_or_refuse(payload, type_, json=True)


@FUZZ
@given(st.sampled_from(ALL_DECODE_TYPES), st.text(max_size=200))
def test_random_text_never_crashes_the_json_decoder(type_, text):
    decode_or_refuse(text, type_, json=True)


@FUZZ
@given(st.sampled_from(ALL_DECODE_TYPES), msgpack_values)
def test_any_msgpack_value_never_crashes_a_decoder(type_, value):
    decode_or_refuse(msgspec.msgpack.encode(value), type_)


mutation = st.one_of(
    st.tuples(st.just("flip"), st.integers(0, 10_000), st.integers(1, 255)),
    st.tuples(st.just("truncate"), st.integers(0, 10_000), st.just(0)),
    st.tuples(st.just("insert"), st.integers(0, 10_000), st.binary(min_size=1, max_size=8)),
    st.tuples(st.just("delete"), st.integers(0, 10_000), st.integers(1, 8)),
)


def mutate(payload: bytes, edits: list[tuple[str, int, Any]]) -> bytes:
    data = bytearray(payload)
    for op, at, arg in edits:
        i = at % (len(data) + 1)
        if op == "flip" and i < len(data):
            data[i] ^= arg
        elif op == "truncate":
            del data[i:]
        elif op == "insert":
            data[i:i] = arg
        elif op == "delete":
            del data[i : i + arg]
    return bytes(data)


@FUZZ
@given(any_message, st.lists(mutation, min_size=1, max_size=4))
def test_mutated_valid_payloads_never_crash_a_decoder(msg, edits):
    decode_or_refuse(mutate(encode(msg), edits), type(msg))
    decode_or_refuse(mutate(encode(msg), edits), m.Command)
    decode_or_refuse(mutate(encode_json(msg), edits), type(msg), json=True)


@FUZZ
@given(any_message, st.data())
def test_any_field_replaced_by_any_value_is_decoded_by_the_rules_or_refused(msg, data):
    fields = msgspec.to_builtins(msg)
    name = data.draw(st.sampled_from(sorted(fields) + ["an_unknown_field"]))
    fields[name] = data.draw(hostile_values)
    decode_or_refuse(msgspec.msgpack.encode(fields), type(msg))
    decode_or_refuse(msgspec.json.encode(fields), type(msg), json=True)


@pytest.mark.parametrize("depth", [100, 10_000])
def test_deeply_nested_payloads_are_refused_not_crashed(depth):
    for type_ in ALL_DECODE_TYPES:
        assert decode_or_refuse(b"\x91" * depth + b"\x01", type_) is None
        assert decode_or_refuse(b"[" * depth + b"]" * depth, type_, json=True) is None
        assert decode_or_refuse(b'{"plan":' * depth, type_, json=True) is None
