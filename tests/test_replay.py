"""No replays, no duplicates (robot_agent/node/replay.py): the guard alone, then one agent node
in-process over zenoh, where a replayed heartbeat refreshes nothing and a replayed command is
refused ``replayed`` with the state unchanged."""

from __future__ import annotations

import threading
import time

import pytest

from robot_agent.node.agent_node import AgentNode
from robot_agent.node.replay import ReplayGuard, Stream
from shared import keys
from shared import messages as m
from shared.client import StairpilotClient
from shared.messages import RefusalCode
from shared.profiles import load_robot
from shared.wire import decode, encode
from agent_live_helpers import wait_until

ROBOT = load_robot("kenaf")
RID = "replay"


def cmd(cls, seq: int, request_id: str, operator_id: str = "op", session_id: str = "s1", **kw):
    return cls(request_id=request_id, operator_id=operator_id, session_id=session_id, seq=seq, **kw)


def beat(seq: int, operator_id: str = "op", session_id: str = "s1") -> m.Heartbeat:
    return m.Heartbeat(operator_id=operator_id, session_id=session_id, seq=seq, stamp_s=0.0)


# ---------------------------------------------------------------- the guard


def test_a_heartbeat_must_advance_its_sessions_seq():
    g = ReplayGuard()
    assert g.admit_beat(beat(0)) is None
    assert g.admit_beat(beat(5)) is None  # gaps are fine (beats are dropped under load)
    for seq in (5, 4, 0):
        assert "does not advance" in g.admit_beat(beat(seq))
    assert g.admit_beat(beat(6)) is None
    assert g.refused[Stream.HEARTBEAT] == 3


def test_sessions_and_operators_have_their_own_streams():
    g = ReplayGuard()
    assert g.admit_beat(beat(10)) is None
    assert g.admit_beat(beat(0, session_id="s2")) is None  # a new client session of the same operator
    assert g.admit_beat(beat(0, operator_id="other")) is None
    assert g.admit_beat(beat(3)) is not None


def test_a_command_with_a_seen_request_id_or_an_old_seq_is_replayed():
    g = ReplayGuard()
    assert g.admit_command(cmd(m.TakeControl, 1, "r1")) is None
    code, text = g.admit_command(cmd(m.TakeControl, 1, "r1"))  # the very same bytes again
    assert code is RefusalCode.REPLAYED and "'r1'" in text and "seen before" in text
    code, text = g.admit_command(cmd(m.Start, 9, "r1"))  # a new seq does not launder a seen request id
    assert code is RefusalCode.REPLAYED
    code, text = g.admit_command(cmd(m.Start, 1, "r2"))  # a new request id with a spent seq
    assert code is RefusalCode.REPLAYED and "does not advance its command stream" in text
    assert g.admit_command(cmd(m.Start, 2, "r2")) is None


def test_abort_has_a_stream_of_its_own_and_may_overtake():
    # abort travels at a higher priority: it may arrive before a command sent just before it
    g = ReplayGuard()
    assert g.admit_command(cmd(m.Abort, 11, "ra")) is None
    assert g.admit_command(cmd(m.SetStairs, 10, "rs", incline_rad=0.5, pitch_m=0.2, steps=4)) is None
    assert g.admit_command(cmd(m.Abort, 11, "ra2")) is not None  # but never twice with one seq


def test_a_heartbeats_seq_does_not_spend_a_commands():
    g = ReplayGuard()
    assert g.admit_beat(beat(7)) is None
    assert g.admit_command(cmd(m.TakeControl, 3, "r1")) is None


def test_memory_is_bounded_least_recently_used_first():
    g = ReplayGuard(max_sessions=2, max_request_ids=2)
    for session in ("a", "b", "c"):
        assert g.admit_beat(beat(5, session_id=session)) is None
    assert g.admit_beat(beat(5, session_id="c")) is not None  # remembered
    assert g.admit_beat(beat(5, session_id="a")) is None  # forgotten: the oldest went first
    for i in range(3):
        assert g.admit_command(cmd(m.Pause, 10 + i, f"r{i}", session_id="d")) is None
    assert g.admit_command(cmd(m.Pause, 20, "r2", session_id="e")) is not None  # newest two kept
    assert g.admit_command(cmd(m.Pause, 21, "r0", session_id="e")) is None


def test_the_guard_needs_room():
    with pytest.raises(ValueError):
        ReplayGuard(max_sessions=0)


# ---------------------------------------------------------------- one node, in-process


@pytest.fixture
def running(zenoh_pair):
    robot_session, operator_session = zenoh_pair
    node = AgentNode(robot_session, ROBOT, RID, say=lambda line: None).open()
    stop = threading.Event()
    loop = threading.Thread(target=node.run, args=(stop,), daemon=True)
    loop.start()
    client = StairpilotClient(operator_session, RID, "op").open()
    assert client.wait_until_served(5.0)
    yield node, client, operator_session
    client.close()
    stop.set()
    loop.join(5.0)
    node.close()


def test_a_replayed_command_is_refused_replayed_and_changes_nothing(running):
    node, client, session = running
    taken = client.take_control()
    assert taken.accepted and node.core.state.authority.holder == "op"
    released = client.release_control()
    assert released.accepted and node.core.state.authority.holder is None
    before = node.core.state
    # the captured take_control, sent again as it was: same bytes, same key
    replies = list(session.get(client.command_key("take_control"), payload=taken.payload, timeout=2.0))
    acks = [decode(r.ok.payload, m.Ack) for r in replies if r.ok is not None]
    assert [(a.accepted, a.code, a.request_id) for a in acks] == [(False, RefusalCode.REPLAYED, taken.request_id)]
    after = node.core.state  # the core never saw it: nobody holds control, nothing else changed
    assert (after.authority, after.fsm, after.stairs) == (before.authority, before.fsm, before.stairs)
    assert node.replays.refused[Stream.COMMAND] == 1


def test_a_replayed_heartbeat_does_not_refresh_the_holders_beat(running):
    node, client, session = running
    assert client.take_control().accepted
    captured = encode(client.beat())
    assert wait_until(lambda: node.counts.heartbeats >= 1)
    seen = node.core.state.authority.heartbeat_t_s
    pub = session.declare_publisher(keys.operator_heartbeat(RID, "op"))
    for _ in range(5):
        pub.put(captured)
        time.sleep(0.02)
    assert wait_until(lambda: node.replays.refused[Stream.HEARTBEAT] == 5)
    assert node.core.state.authority.heartbeat_t_s == seen  # no replay refreshed it
    client.beat()  # a genuine, newer beat does
    assert wait_until(lambda: node.core.state.authority.heartbeat_t_s != seen)
    pub.undeclare()
