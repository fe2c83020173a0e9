"""Wire messages, example by example: each refusal class of docs/messages.md is
refused with WireError, and its one-line text says what was wrong and where."""

from __future__ import annotations

import math

import msgspec
import pytest
import zenoh

from shared import messages as m
from shared.wire import WireError, decode, decode_command, decode_json, encode, encode_json

SESSION = "9f3c2a7e5b1d4c8fa0e6b2d4c6a8e0f1"  # a client session id (shared.client: uuid4 hex)

SAMPLES: dict[type, msgspec.Struct] = {
    m.SensorFrame: m.SensorFrame(
        seq=7, stamp_s=1.25, accel_mps2=(0.1, -0.2, 9.81), gyro_radps=(0.0, 0.01, -0.02),
        track_left_m=0.5, track_right_m=0.49, flipper_front_rad=0.3, flipper_rear_rad=-0.1,
    ),
    m.ActuatorCommand: m.ActuatorCommand(
        seq=7, stamp_s=1.25, track_left_mps=0.05, track_right_mps=0.05,
        flipper_front_rad=0.2, flipper_rear_rad=0.1,
    ),
    m.Telemetry: m.Telemetry(
        robot_id="kenaf-1", seq=3, stamp_s=2.0, phase=m.Phase.NORMAL_CLIMBING_UP,
        direction=m.Direction.ASCEND, armed=True, manual=False, pitch_rad=0.52, roll_rad=-0.01,
        heading_error_rad=0.02, flipper_front_rad=0.1, flipper_rear_rad=0.2,
        flipper_front_ref_rad=0.1, flipper_rear_ref_rad=0.2, track_left_mps=0.05,
        track_right_mps=0.05, distance_m=0.4, steps_passed=1, supervisor=m.SupervisorState.OK,
        hold_reason=m.HoldReason.NONE, controller="alice@console", link_age_s=0.004,
    ),
    m.Event: m.Event(
        robot_id="kenaf-1", seq=4, stamp_s=2.0, kind=m.EventKind.HOLD, phase=m.Phase.SAFE_HOLD,
        text="operator abort", code="abort",
    ),
    m.RobotState: m.RobotState(
        robot_id="kenaf-1", stamp_s=2.0, event_seq=4, phase=m.Phase.SAFE_HOLD, direction=m.Direction.ASCEND,
        armed=True, supervisor=m.SupervisorState.HOLD, hold_reason=m.HoldReason.ABORT,
        hold_text="abort from alice", phase_text="pitch_up_ascend → safe_hold: abort",
        stairs=m.StairsInUse(incline_rad=0.52, pitch_m=0.2, steps=4), controller="",
    ),
    m.SetStairs: m.SetStairs(
        request_id="r-1", operator_id="alice", session_id=SESSION, seq=1, incline_rad=0.52, pitch_m=0.2, steps=4
    ),
    m.Arm: m.Arm(request_id="r-2", operator_id="alice", session_id=SESSION, seq=2, direction=m.Direction.DESCEND),
    m.ManualOverride: m.ManualOverride(request_id="r-3", operator_id="alice", session_id=SESSION, seq=3,
                                       enable=True),
    m.Ack: m.Ack(
        request_id="r-1", command="set_stairs", accepted=True, code=m.RefusalCode.NONE, text="ok",
        plan=m.PlanPreview(
            feasible=True, reasons=["descend: too steep"], incline_rad=0.52, pitch_m=0.2, steps=4,
            ascend=m.AscendPreview(
                feasible=True, reasons=[], speed_mps=0.05, normal_front_rad=0.18, normal_rear_rad=0.18,
                pitch_up_exit_pitch_rad=0.47, h_m=0.05, pitch_down_front_rad=-0.89, pitch_down_rear_rad=-0.29,
                switch_distance_m=0.54,
            ),
            descend=m.DescendPreview(  # refused: the values of its laws are None
                feasible=False, reasons=["too steep"], speed_mps=-0.05, normal_front_rad=0.18,
                normal_rear_rad=0.18, ready_rear_rad=None, ready_level_pitch_rad=None,
                normal_entry_pitch_rad=None, critical_pitch_rad=None, pitch_down_pitch_rad=None,
            ),
        ),
    ),
    m.Heartbeat: m.Heartbeat(operator_id="alice", session_id=SESSION, seq=9, stamp_s=12.5),
    m.ManualSetpoint: m.ManualSetpoint(
        operator_id="alice", session_id=SESSION, seq=10, deadman=True, speed_mps=0.1, yaw_rate_radps=0.0,
        flipper_front_rate_radps=0.2, flipper_rear_rate_radps=-0.2,
    ),
}


def fields_of(type_: type) -> dict:
    return msgspec.to_builtins(SAMPLES[type_])


def raw(obj: object) -> bytes:
    """msgpack of anything, bypassing the strict encoder (what a foreign sender could send)."""
    return msgspec.msgpack.encode(obj)


def refused(payload: object, type_: object, kind: str, *, json: bool = False) -> str:
    with pytest.raises(WireError) as err:
        (decode_json if json else decode)(payload, type_)
    text = str(err.value)
    assert err.value.kind == kind, text
    assert "\n" not in text
    return text


def with_field(type_: type, **changes: object) -> bytes:
    return raw({**fields_of(type_), **changes})


# ---------------------------------------------------------------- what gets through


@pytest.mark.parametrize("type_", list(SAMPLES), ids=lambda t: t.__name__)
def test_samples_round_trip_through_msgpack_and_json(type_):
    msg = SAMPLES[type_]
    assert decode(encode(msg), type_) == msg
    assert decode_json(encode_json(msg), type_) == msg
    assert decode_json(encode_json(msg).decode(), type_) == msg  # a str line of a file


def test_commands_decode_to_their_own_class_through_the_union():
    for type_ in (m.SetStairs, m.Arm, m.ManualOverride):
        back = decode_command(encode(SAMPLES[type_]))
        assert type(back) is type_ and back == SAMPLES[type_]
    start = m.Start(request_id="r-9", operator_id="bob", session_id=SESSION, seq=0)
    assert decode_command(encode(start)) == start
    assert msgspec.msgpack.decode(encode(SAMPLES[m.Arm]))["command"] == "arm"  # the tag is on the wire


def test_command_tags_are_the_names_in_COMMANDS():
    assert m.COMMANDS["arm"] is m.Arm and m.COMMANDS["set_stairs"] is m.SetStairs
    assert set(m.COMMANDS) == {
        "set_stairs", "arm", "start", "pause", "resume", "abort", "reset",
        "take_control", "release_control", "manual_override", "disarm",
    }


def test_an_int_is_accepted_where_a_float_is_expected():
    back = decode(with_field(m.SensorFrame, stamp_s=3, accel_mps2=[0, 0, 10]), m.SensorFrame)
    assert back.stamp_s == 3.0 and back.accel_mps2 == (0.0, 0.0, 10.0)


def test_heading_error_may_be_none_off_the_slope():
    msg = decode(with_field(m.Telemetry, heading_error_rad=None), m.Telemetry)
    assert msg.heading_error_rad is None


def test_empty_ids_allowed_only_where_they_mean_none():
    assert decode(with_field(m.Telemetry, controller=""), m.Telemetry).controller == ""
    assert decode(with_field(m.RobotState, controller="", stairs=None), m.RobotState).stairs is None
    assert decode(with_field(m.Ack, request_id="", code="malformed"), m.Ack).request_id == ""


def test_zenoh_zbytes_payloads_are_accepted():
    msg = SAMPLES[m.Heartbeat]
    assert decode(zenoh.ZBytes(encode(msg)), m.Heartbeat) == msg


def test_the_codec_is_reachable_from_shared_messages_too():
    assert m.decode is decode and m.encode is encode and m.decode_command is decode_command
    assert m.encode_json is encode_json and m.decode_json is decode_json


def test_constructing_in_code_checks_nothing_but_encoding_refuses():
    # the pure core may carry a NaN reading to its supervisor; the wire never carries one
    bad = m.SensorFrame(**{**fields_of(m.SensorFrame), "stamp_s": math.nan})
    with pytest.raises(WireError, match="stamp_s") as err:
        encode(bad)
    assert err.value.kind == "nonfinite"
    with pytest.raises(WireError, match="stamp_s"):
        encode_json(bad)


# ---------------------------------------------------------------- size and framing


def test_payload_size_limit_is_exact():
    base = m.Event(**{**fields_of(m.Event), "text": "x" * 300})
    overhead = len(encode(base)) - 300
    fits = m.Event(**{**fields_of(m.Event), "text": "x" * (m.MAX_PAYLOAD_BYTES - overhead)})
    assert len(encode(fits)) == m.MAX_PAYLOAD_BYTES == 8192
    assert decode(encode(fits), m.Event) == fits
    too_big = raw(msgspec.to_builtins(fits) | {"text": fits.text + "x"})
    text = refused(too_big, m.Event, "too_large")
    assert "8193 bytes is larger than the 8192-byte limit" in text
    with pytest.raises(WireError, match="larger than"):
        encode(m.Event(**{**fields_of(m.Event), "text": fits.text + "x"}))


def test_missing_and_empty_payloads_are_refused():
    assert "no payload" in refused(None, m.Command, "empty")
    assert "empty payload" in refused(b"", m.SensorFrame, "empty")
    assert "empty payload" in refused("", m.Event, "empty", json=True)


@pytest.mark.parametrize("payload", [b"\xc1", b"\x85\xa6schema", b"\xdb\xff\xff\xff\xff"])
def test_not_msgpack_is_refused(payload):
    assert "bad SensorFrame message: not msgpack" in refused(payload, m.SensorFrame, "malformed")


def test_not_json_is_refused():
    text = refused(b'{"seq": 1,', m.Heartbeat, "malformed", json=True)
    assert "bad Heartbeat message: not JSON" in text


def test_non_bytes_arguments_are_a_callers_bug():
    with pytest.raises(TypeError, match="bytes"):
        decode(12, m.SensorFrame)
    with pytest.raises(TypeError, match="not a wire message type"):
        decode(encode(SAMPLES[m.Heartbeat]), dict)


# ---------------------------------------------------------------- shape


def test_wrong_type_is_refused_naming_the_field():
    text = refused(with_field(m.SensorFrame, stamp_s="soon"), m.SensorFrame, "invalid")
    assert "Expected `float`, got `str`" in text and "`$.stamp_s`" in text


def test_bool_is_not_a_number():
    text = refused(with_field(m.ActuatorCommand, track_left_mps=True), m.ActuatorCommand, "invalid")
    assert "Expected `float`, got `bool` - at `$.track_left_mps`" in text
    text = refused(with_field(m.Heartbeat, seq=False), m.Heartbeat, "invalid")
    assert "Expected `int`, got `bool` - at `$.seq`" in text


def test_missing_field_is_refused():
    fields = fields_of(m.SensorFrame)
    del fields["seq"]
    assert "missing required field `seq`" in refused(raw(fields), m.SensorFrame, "invalid")


def test_unknown_field_is_refused():
    text = refused(with_field(m.Heartbeat, battery_pct=80), m.Heartbeat, "invalid")
    assert "unknown field `battery_pct`" in text
    text = refused(with_field(m.Arm, speed=1.0), m.Command, "invalid")
    assert "unknown field `speed`" in text


def test_unknown_field_inside_a_nested_struct_is_refused():
    fields = fields_of(m.Ack)
    fields["plan"]["cost"] = 1.0
    assert "unknown field `cost`" in refused(raw(fields), m.Ack, "invalid")
    fields = fields_of(m.Ack)
    fields["plan"]["ascend"]["cost"] = 1.0
    assert "unknown field `cost` - at `$.plan.ascend`" in refused(raw(fields), m.Ack, "invalid")


def test_a_plan_preview_names_each_value_and_refuses_a_missing_one():
    fields = fields_of(m.Ack)
    del fields["plan"]["ascend"]["h_m"]  # a refused plan sends None, never leaves a value out
    assert "missing required field `h_m` - at `$.plan.ascend`" in refused(raw(fields), m.Ack, "invalid")
    fields = fields_of(m.Ack)
    fields["plan"]["descend"]["critical_pitch_rad"] = "0.29"
    assert "`$.plan.descend.critical_pitch_rad`" in refused(raw(fields), m.Ack, "invalid")
    fields = fields_of(m.Ack)
    fields["plan"]["ascend"] = None  # a direction not planned
    assert decode(raw(fields), m.Ack).plan.ascend is None


@pytest.mark.parametrize(("items", "got"), [([0.0, 9.8], 2), ([0.0, 0.0, 9.8, 1.0], 4)])
def test_tuple_length_is_checked(items, got):
    text = refused(with_field(m.SensorFrame, accel_mps2=items), m.SensorFrame, "invalid")
    assert f"Expected `array` of length 3, got {got} - at `$.accel_mps2`" in text


@pytest.mark.parametrize(
    ("type_", "field", "value", "allowed"),
    [
        (m.Telemetry, "phase", "flying", ["idle", "normal_climbing_up", "safe_hold"]),
        (m.Telemetry, "direction", "sideways", ["ascend", "descend"]),
        (m.Telemetry, "hold_reason", "tired", ["abort", "heartbeat_lost"]),
        (m.Telemetry, "supervisor", "fine", ["ok", "hold"]),
        (m.Event, "kind", "gossip", ["phase", "refusal"]),
        (m.Ack, "code", "nope", ["not_armed", "unknown_command"]),
        (m.Arm, "direction", "up", ["ascend", "descend"]),
    ],
)
def test_out_of_range_enum_is_refused_listing_the_allowed_values(type_, field, value, allowed):
    text = refused(with_field(type_, **{field: value}), type_, "invalid")
    assert f"Invalid enum value '{value}' - at `$.{field}`" in text
    assert all(a in text for a in allowed)


def test_unknown_command_tag_is_refused_listing_the_commands():
    text = refused(with_field(m.Arm, command="fly"), m.Command, "invalid")
    assert "Invalid value 'fly' - at `$.command`" in text
    assert "arm" in text and "manual_override" in text
    fields = fields_of(m.Arm)
    del fields["command"]
    assert "missing required field `command`" in refused(raw(fields), m.Command, "invalid")


def test_a_command_of_another_kind_is_refused_as_this_kind():
    assert "Invalid value 'arm'" in refused(raw(fields_of(m.Arm)), m.Start, "invalid")


def test_event_code_must_be_a_hold_reason_or_refusal_code():
    for ok in ("", "abort", "sensor_stale", "not_armed", "malformed"):
        assert decode(with_field(m.Event, code=ok), m.Event).code == ok
    text = refused(with_field(m.Event, code="bogus"), m.Event, "invalid")
    assert "field `$.code` = 'bogus' is not allowed" in text and "heartbeat_lost" in text


# ---------------------------------------------------------------- numbers


def _float_paths(value: object, path: str = "$", keys: tuple = ()):
    """(path, keys) of every float in a builtins tree; keys lead to it step by step."""
    if isinstance(value, float):
        yield path, keys
    elif isinstance(value, dict):
        for k, item in value.items():
            yield from _float_paths(item, f"{path}.{k}", (*keys, k))  # every dict is a Struct
    elif isinstance(value, (list, tuple)):
        for i, item in enumerate(value):
            yield from _float_paths(item, f"{path}[{i}]", (*keys, i))


def replaced(tree: object, keys: tuple, new: object) -> object:
    """A copy of tree with the item at keys replaced by new."""
    if not keys:
        return new
    head, rest = keys[0], keys[1:]
    if isinstance(tree, dict):
        return {**tree, head: replaced(tree[head], rest, new)}
    items = list(tree)  # type: ignore[call-overload]
    items[head] = replaced(items[head], rest, new)
    return items


NONFINITE_CASES = [
    pytest.param(type_, path, keys, id=f"{type_.__name__}{path}")
    for type_ in SAMPLES
    for path, keys in _float_paths(fields_of(type_))
]


def test_every_float_field_is_covered():
    paths = {(c.values[0].__name__, c.values[1]) for c in NONFINITE_CASES}
    assert ("SensorFrame", "$.accel_mps2[2]") in paths
    assert ("Telemetry", "$.heading_error_rad") in paths and ("Telemetry", "$.link_age_s") in paths
    assert ("Ack", "$.plan.ascend.h_m") in paths and ("Ack", "$.plan.incline_rad") in paths
    assert len([p for t, p in paths if t == "Telemetry"]) == 12


@pytest.mark.parametrize(("type_", "path", "keys"), NONFINITE_CASES)
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf], ids=["nan", "inf", "-inf"])
def test_non_finite_number_anywhere_is_refused(type_, path, keys, bad):
    text = refused(raw(replaced(fields_of(type_), keys, bad)), type_, "nonfinite")
    assert f"field `{path}` = {bad!r} is not allowed; every number must be finite" in text


def test_json_numbers_beyond_float_range_are_refused():
    line = encode_json(SAMPLES[m.Heartbeat]).replace(b'"stamp_s":12.5', b'"stamp_s":1e999')
    assert "Number out of range - at `$.stamp_s`" in refused(line, m.Heartbeat, "invalid", json=True)
    line = encode_json(SAMPLES[m.Heartbeat]).replace(b"12.5", b"NaN")
    refused(line, m.Heartbeat, "malformed", json=True)  # JSON has no NaN


@pytest.mark.parametrize("seq", [-1, -(2**63), 2**63, 2**64 - 1])
def test_seq_must_be_a_non_negative_int64(seq):
    text = refused(with_field(m.Heartbeat, seq=seq), m.Heartbeat, "invalid")
    assert "`$.seq`" in text and ("`int` >= 0" in text or "`int` <= 9223372036854775807" in text)


def test_steps_passed_may_not_be_negative():
    assert "`$.steps_passed`" in refused(with_field(m.Telemetry, steps_passed=-1), m.Telemetry, "invalid")


@pytest.mark.parametrize("schema", [0, 1, 3, 99])  # 1: before the typed preview, session ids and command seqs
def test_another_schema_version_is_refused(schema):
    text = refused(with_field(m.SensorFrame, schema=schema), m.SensorFrame, "version")
    assert f"schema version {schema} is not supported; this build speaks version {m.SCHEMA_VERSION}" in text


def test_schema_of_the_wrong_type_is_refused():
    assert "`$.schema`" in refused(with_field(m.SensorFrame, schema="1"), m.SensorFrame, "invalid")


# ---------------------------------------------------------------- ids


GOOD_IDS = ["a", "kenaf-1", "alice@console.local", "A_b-C.d@9", "x" * 64]
BAD_IDS = ["", "x" * 65, "a b", "a/b", "a*", "a?b", "ünï", "tab\there", "line\nbreak", "$x"]
ID_FIELDS = [
    (m.Telemetry, "robot_id"),
    (m.Event, "robot_id"),
    (m.SetStairs, "request_id"),
    (m.Arm, "operator_id"),
    (m.Heartbeat, "operator_id"),
    (m.ManualSetpoint, "operator_id"),
    (m.Telemetry, "controller"),
    (m.Ack, "request_id"),
]


@pytest.mark.parametrize(("type_", "field"), ID_FIELDS, ids=lambda x: getattr(x, "__name__", x))
def test_ids_are_letters_digits_and_few_marks_up_to_64(type_, field):
    for good in GOOD_IDS:
        assert getattr(decode(with_field(type_, **{field: good}), type_), field) == good
    empty_means_none = (type_, field) in {(m.Telemetry, "controller"), (m.Ack, "request_id")}
    for bad in BAD_IDS:
        if bad == "" and empty_means_none:
            continue
        text = refused(with_field(type_, **{field: bad}), type_, "id")
        assert f"field `$.{field}`" in text
        assert "1-64 letters, digits, '_', '-', '.' or '@'" in text


def test_error_text_stays_one_short_line_whatever_the_payload_holds():
    text = refused(with_field(m.Heartbeat, **{"evil\nfield" * 100: 1}), m.Heartbeat, "invalid")
    assert len(text) <= m.WireError.MAX_TEXT
    assert "evil\\nfield" in text


def test_version_2_fields_round_trip_and_keep_their_rules():
    arm = m.Arm(request_id="r-9", operator_id="alice", session_id=SESSION, seq=3, direction=None, mode=m.ArmMode.RETREAT)
    assert decode_command(encode(arm)) == arm
    assert decode(raw({k: v for k, v in fields_of(m.Arm).items() if k != "mode"}), m.Arm).mode is m.ArmMode.START
    tel = msgspec.structs.replace(SAMPLES[m.Telemetry], pause_reason=m.PauseReason.SENSOR_GAP,
                                  recovery=[m.ArmMode.CONTINUE, m.ArmMode.RETREAT], hint="arm continue or retreat")
    assert decode(encode(tel), m.Telemetry) == tel
    assert "`$.hint`" in refused(with_field(m.Telemetry, hint="x" * 201), m.Telemetry, "invalid")
    assert "allowed" in refused(with_field(m.Arm, mode="onward"), m.Arm, "invalid")
    ev = msgspec.structs.replace(SAMPLES[m.Event], kind=m.EventKind.PAUSE, code="sensor_gap")
    assert decode(encode(ev), m.Event) == ev
