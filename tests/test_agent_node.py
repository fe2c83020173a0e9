"""The agent node's pure parts (input judging, tick schedule) and one node in-process over zenoh.

The live tests with processes (sim + agent over zenoh) are in test_agent_live.py.
"""

from __future__ import annotations

import math
import threading

import msgspec
import pytest

from robot_agent.node.inbox import (
    IdentityRefused,
    newest_manual,
    read_command,
    read_heartbeat,
    read_manual,
    read_sensor_frame,
    split_frames,
)
from robot_agent.node.agent_node import AgentNode
from shared import keys
from shared import messages as m
from shared.client import StairpilotClient
from shared.messages import HoldReason, RefusalCode, WireError
from shared.profiles import load_robot
from shared.wire import encode
from agent_live_helpers import wait_until

ROBOT = load_robot("kenaf")
DT = 1.0 / ROBOT.supervisor.control_rate


def frame(seq: int, stamp: float, ax: float = 0.0) -> m.SensorFrame:
    return m.SensorFrame(seq=seq, stamp_s=stamp, accel_mps2=(ax, 0.0, 9.80665), gyro_radps=(0.0, 0.0, 0.0),
                         track_left_m=0.0, track_right_m=0.0, flipper_front_rad=0.5, flipper_rear_rad=0.5)


def raw(msg: msgspec.Struct) -> bytes:
    """msgpack of a message without shared.wire's checks (a NaN is allowed here)."""
    return msgspec.msgpack.encode(msg)


SESSION = "s-test"


def command(cls, operator_id: str = "op", request_id: str = "r1", seq: int = 0, **kw):
    return cls(request_id=request_id, operator_id=operator_id, session_id=SESSION, seq=seq, **kw)


def beat(operator_id: str = "op", seq: int = 0) -> m.Heartbeat:
    return m.Heartbeat(operator_id=operator_id, session_id=SESSION, seq=seq, stamp_s=0.0)


def setpoint(operator_id: str, seq: int, deadman: bool = True) -> m.ManualSetpoint:
    return m.ManualSetpoint(operator_id=operator_id, session_id=SESSION, seq=seq, deadman=deadman, speed_mps=0.0,
                            yaw_rate_radps=0.0, flipper_front_rate_radps=0.0, flipper_rear_rate_radps=0.0)


# ---------------------------------------------------------------- sensor frames


def test_a_nonfinite_frame_is_passed_on_as_it_is():
    payload = raw(frame(3, 0.015, ax=math.nan))
    with pytest.raises(WireError) as refused:  # the strict decoder refuses it ...
        m.decode(payload, m.SensorFrame)
    assert refused.value.kind == "nonfinite"
    got = read_sensor_frame(payload)  # ... the agent keeps it, so the supervisor sees the NaN
    assert got.seq == 3 and math.isnan(got.accel_mps2[0]) and got.accel_mps2[2] == 9.80665


@pytest.mark.parametrize("payload, kind", [
    (b"\xc1garbage", "malformed"),
    (b"", "empty"),
    (raw(beat(seq=1)), "invalid"),  # another message
    (msgspec.msgpack.encode({**msgspec.structs.asdict(frame(1, 0.0)), "schema": m.SCHEMA_VERSION + 1}), "version"),
])
def test_other_bad_frames_are_refused(payload, kind):
    with pytest.raises(WireError) as refused:
        read_sensor_frame(payload)
    assert refused.value.kind == kind


def test_every_frame_reaches_the_estimator_and_the_newest_the_step():
    a, b, c = frame(1, 0.005), frame(2, 0.010), frame(3, 0.015)
    assert split_frames([a, b, c]) == ([a, b], c)
    assert split_frames([a]) == ([], a)
    assert split_frames([]) == ([], None)


def test_a_nonfinite_frame_in_a_batch_is_the_one_stepped():
    a, bad, c = frame(1, 0.005), frame(2, 0.010, ax=math.inf), frame(3, 0.015)
    fold, step = split_frames([a, bad, c])
    assert step is bad  # the supervisor must see it even though a good frame came after
    assert fold == [a, c]


# ---------------------------------------------------------------- commands


def test_a_command_on_its_own_key_is_read():
    cmd = command(m.Arm, direction=m.Direction.ASCEND)
    assert read_command(keys.operator_command("k1", "arm", "op"), encode(cmd)) == cmd


@pytest.mark.parametrize("payload", [None, b"", b"\x92\x01", b"not msgpack at all \xc1", raw(beat())])
def test_an_unreadable_command_is_refused_malformed_with_no_request_id(payload):
    ack = read_command(keys.operator_command("k1", "start", "op"), payload)
    assert isinstance(ack, m.Ack)
    assert (ack.accepted, ack.code, ack.request_id, ack.command) == (False, RefusalCode.MALFORMED, "", "start")
    assert ack.text.startswith("bad Command message")
    m.decode(encode(ack), m.Ack)  # and it is a valid wire Ack


def test_a_command_on_another_commands_key_is_refused():
    cmd = command(m.Start, request_id="r9")
    ack = read_command(keys.operator_command("k1", "abort", "op"), encode(cmd))
    assert isinstance(ack, m.Ack)
    assert (ack.accepted, ack.code, ack.request_id, ack.command) == (False, RefusalCode.MALFORMED, "r9", "start")
    assert "'abort'" in ack.text and "'start'" in ack.text


def test_a_key_that_names_no_command_is_refused_unknown():
    cmd = command(m.Start, request_id="r9")
    ack = read_command("stairpilot/k1/cmd/fly/op", encode(cmd))
    assert isinstance(ack, m.Ack) and ack.code is RefusalCode.UNKNOWN_COMMAND and "arm" in ack.text
    long = read_command("stairpilot/k1/cmd/" + "x" * 100 + "/op", None)
    assert isinstance(long, m.Ack) and len(long.command) == 64  # the wire's limit
    m.decode(encode(long), m.Ack)


# ---------------------------------------------------------------- identity: the name in the key


def test_a_command_in_another_operators_name_is_refused_identity_mismatch():
    # alice's key (the router grants it only to alice's certificate), bob's name in the body
    cmd = command(m.TakeControl, operator_id="bob", request_id="r5")
    ack = read_command(keys.operator_command("k1", "take_control", "alice"), encode(cmd))
    assert isinstance(ack, m.Ack)
    assert (ack.accepted, ack.code, ack.request_id) == (False, RefusalCode.IDENTITY_MISMATCH, "r5")
    assert "'bob'" in ack.text and "'alice'" in ack.text


@pytest.mark.parametrize("key_expr", [
    "stairpilot/k1/cmd/start/*", "stairpilot/k1/cmd/start/**", "stairpilot/k1/cmd/start/$*",
])
def test_a_command_key_without_a_concrete_name_is_refused_malformed(key_expr):
    ack = read_command(key_expr, encode(command(m.Start, request_id="r6")))
    assert isinstance(ack, m.Ack) and ack.code is RefusalCode.MALFORMED and "names no single operator" in ack.text


def test_a_command_on_a_wildcard_command_chunk_is_refused():
    ack = read_command("stairpilot/k1/cmd/*/op", encode(command(m.Start)))
    assert isinstance(ack, m.Ack) and not ack.accepted and ack.code is RefusalCode.UNKNOWN_COMMAND


def test_heartbeats_and_setpoints_act_only_for_the_name_in_their_key():
    assert read_heartbeat(keys.operator_heartbeat("k1", "op"), encode(beat("op"))) == beat("op")
    with pytest.raises(IdentityRefused) as refused:
        read_heartbeat(keys.operator_heartbeat("k1", "alice"), encode(beat("bob")))
    assert refused.value.code is RefusalCode.IDENTITY_MISMATCH
    with pytest.raises(IdentityRefused) as refused:
        read_heartbeat("stairpilot/k1/op/*/heartbeat", encode(beat("bob")))
    assert refused.value.code is RefusalCode.MALFORMED
    sp = setpoint("op", 1)
    assert read_manual(keys.operator_manual("k1", "op"), encode(sp)) == sp
    with pytest.raises(IdentityRefused):
        read_manual(keys.operator_manual("k1", "alice"), encode(setpoint("bob", 1)))


def test_heartbeats_are_strict():
    bad = m.Heartbeat(operator_id="bad id!", session_id=SESSION, seq=0, stamp_s=0.0)
    with pytest.raises(WireError):
        read_heartbeat(keys.operator_heartbeat("k1", "op"), raw(bad))


def test_the_holders_setpoint_wins_over_a_newer_one_from_an_observer():
    mine = setpoint("holder", 1)
    theirs = setpoint("other", 7, deadman=False)
    assert newest_manual([mine, theirs], "holder") is mine
    assert newest_manual([mine, theirs], None) is theirs
    assert newest_manual([], "holder") is None


# ---------------------------------------------------------------- one node, in-process, over zenoh


@pytest.fixture
def node_and_peer(zenoh_pair):
    robot_session, operator_session = zenoh_pair
    node = AgentNode(robot_session, ROBOT, "inproc", say=lambda line: None).open()
    yield node, operator_session
    node.close()


def test_a_nonfinite_frame_over_zenoh_holds_at_the_tick_that_takes_it(node_and_peer):
    node, peer = node_and_peer
    pub = peer.declare_publisher(keys.sensors("inproc"))
    t = 50.0
    pub.put(encode(frame(1, 1.0)))
    assert wait_until(lambda: len(node._sensors._items) == 1)
    node.step(t)
    assert node.core.state.supervisor.reason is HoldReason.NONE and node.counts.sensor_frames == 1
    pub.put(raw(frame(2, 1.005, ax=math.nan)))  # what a broken driver sends: msgpack with a NaN
    pub.put(b"\x00\x01garbage")
    assert wait_until(lambda: len(node._sensors._items) == 2)
    node.step(t + DT)  # the very next tick
    assert node.core.state.supervisor.reason is HoldReason.SENSOR_NONFINITE
    assert (node.counts.sensor_frames, node.counts.sensor_nonfinite, node.counts.sensor_dropped) == (2, 1, 1)


def test_an_abort_query_wakes_the_loop_before_the_next_tick(node_and_peer):
    node, peer = node_and_peer
    # ticks 20x further apart than the control rate's (still under the watchdog's 0.12 s): an abort
    # that came during a tick (between its start and its draining the queries) is that tick's, and
    # on a loaded machine the 5 ms period made that a few per cent of the aborts
    node.period_s = 0.1
    stop = threading.Event()
    loop = threading.Thread(target=node.run, args=(stop,), daemon=True)
    loop.start()
    try:
        assert wait_until(lambda: node.planner.ready, 60.0)  # the set_stairs planner's worker has started
        with StairpilotClient(peer, "inproc", "op") as client:
            assert wait_until(lambda: client.abort().accepted)
            before = node.urgent_steps
            result = client.abort()
        assert result.accepted and result.ack.command == "abort"
        assert node.urgent_steps == before + 1  # stepped for the abort, not at the next deadline
        assert result.elapsed_s < node.period_s  # answered before the next tick would have been due
    finally:
        stop.set()
        loop.join(5.0)
    assert not loop.is_alive()
