"""The operator client library against real zenoh sessions on loopback.

The robot side is a tiny responder written here (a real queryable replying
what each test decides) and plain puts of telemetry and events; nothing of the
agent is involved. Every wait is bounded.
"""

from __future__ import annotations

import asyncio
import math
import threading
import time
from collections.abc import Callable

import pytest
import zenoh

from shared import keys
from shared.client import HeartbeatPacer, Outcome, StairpilotClient
from shared.discovery import RobotChange, RobotWatcher, discover, wait_for_queryable, wait_for_subscriber, wait_for_token
from shared.errors import UserError
from shared.messages import (
    Ack,
    ArmMode,
    Direction,
    Event,
    EventKind,
    Heartbeat,
    HoldReason,
    ManualSetpoint,
    Pause,
    Phase,
    RefusalCode,
    SupervisorState,
    Telemetry,
)
from shared.wire import decode, decode_command, encode

pytestmark = pytest.mark.live

ROBOT = "kenaf-1"
OPERATOR = "op-a"
WAIT_S = 5.0  # bound on every wait; on loopback things take milliseconds


# ---------------------------------------------------------------- a robot side written for the tests


class Responder:
    """A queryable on every operator's command keys of ROBOT; ``answer(command)`` decides the reply.

    answer returns an Ack, raw bytes, ("err", bytes) for reply_err, or None to
    never reply (the query is held until close, so zenoh times it out).
    """

    def __init__(self, session: zenoh.Session, answer: Callable[[object], object]) -> None:
        self.answer = answer
        self.received: list[object] = []
        self.keys: list[str] = []
        self._held: list[zenoh.Query] = []
        self._queryable = session.declare_queryable(keys.any_operator_command(ROBOT), self._on_query,
                                                    complete=True)

    def _on_query(self, query: zenoh.Query) -> None:
        command = decode_command(query.payload)
        self.received.append(command)
        self.keys.append(str(query.key_expr))
        reply = self.answer(command)
        if reply is None:
            self._held.append(query)
            return
        with query:
            if isinstance(reply, Ack):
                query.reply(query.key_expr, encode(reply))
            elif isinstance(reply, tuple):
                query.reply_err(reply[1])
            else:
                query.reply(query.key_expr, reply)

    def close(self) -> None:
        for q in self._held:
            q.drop()
        self._queryable.undeclare()


def ack_for(cmd, *, accepted=True, code=RefusalCode.NONE, text="ok", **changes) -> Ack:
    """The Ack a correct agent would send for ``cmd``, with ``changes`` applied."""
    fields = dict(request_id=cmd.request_id, command=type(cmd).__struct_config__.tag,
                  accepted=accepted, code=code, text=text)
    return Ack(**{**fields, **changes})


@pytest.fixture
def robot(zenoh_pair):
    return zenoh_pair[0]


@pytest.fixture
def client(zenoh_pair):
    with StairpilotClient(zenoh_pair[1], ROBOT, OPERATOR, command_timeout_s=2.0) as c:
        yield c


@pytest.fixture
def responder(robot, client):
    made: list[Responder] = []

    def make(answer) -> Responder:
        r = Responder(robot, answer)
        made.append(r)
        assert client.wait_until_served(WAIT_S)
        return r

    yield make
    for r in made:
        r.close()


# ---------------------------------------------------------------- commands


def test_accepted_only_for_an_accepting_ack_of_this_request(responder, client):
    r = responder(lambda cmd: ack_for(cmd, text="stairs stored"))
    result = client.set_stairs(math.radians(30), 0.2, 10)
    assert result.outcome is Outcome.ACCEPTED and result.accepted
    assert result.text == "stairs stored" and result.attempts == 1
    # what reached the robot is what was asked, with this operator's id and this request's id
    (sent,) = r.received
    assert (sent.incline_rad, sent.pitch_m, sent.steps) == (math.radians(30), 0.2, 10)
    assert sent.operator_id == OPERATOR and sent.request_id == result.request_id == result.ack.request_id
    assert r.keys == [keys.operator_command(ROBOT, "set_stairs", OPERATOR)]  # the name in the key, too
    assert sent.session_id == client.session_id and decode_command(result.payload) == sent


def test_refusal_is_reported_with_the_agents_code_and_text(responder, client):
    responder(lambda cmd: ack_for(cmd, accepted=False, code=RefusalCode.NOT_ARMED, text="arm first"))
    result = client.start()
    assert result.outcome is Outcome.REFUSED and not result.accepted
    assert result.code is RefusalCode.NOT_ARMED and result.text == "arm first"
    assert result.describe() == "start: refused (not_armed): arm first"


def test_every_helper_sends_its_own_command_on_its_own_key(responder, client):
    r = responder(lambda cmd: ack_for(cmd))
    results = [
        client.arm(Direction.DESCEND), client.start(), client.pause(), client.resume(), client.abort(),
        client.reset(), client.take_control(), client.release_control(), client.manual_override(True),
    ]
    assert all(res.accepted for res in results)
    tags = [type(c).__struct_config__.tag for c in r.received]
    assert tags == ["arm", "start", "pause", "resume", "abort", "reset", "take_control",
                    "release_control", "manual_override"]
    assert r.received[0].direction is Direction.DESCEND and r.received[-1].enable is True
    assert r.received[0].mode is ArmMode.START
    assert len({c.request_id for c in r.received}) == len(results)  # a fresh id per request
    assert r.keys == [keys.operator_command(ROBOT, t, OPERATOR) for t in tags]
    assert {c.session_id for c in r.received} == {client.session_id}
    seqs = [c.seq for c in r.received]
    assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs)  # strictly increasing


def test_send_stamps_this_sessions_next_seq_on_a_command_built_elsewhere(responder, client):
    r = responder(lambda cmd: ack_for(cmd))
    client.beat()  # heartbeats and commands share the session's counter
    built = Pause(request_id="r-x", operator_id=OPERATOR, session_id="someone-elses", seq=999)
    assert client.send(built).accepted and client.send(built).accepted
    first, second = r.received
    assert (first.session_id, first.seq, second.seq) == (client.session_id, 1, 2)
    assert first.request_id == second.request_id == "r-x"  # as given (the agent refuses the second)


def test_the_sessions_seq_is_strictly_increasing_across_threads(responder, client):
    r = responder(lambda cmd: ack_for(cmd))
    threads = [threading.Thread(target=client.pause) for _ in range(8)]
    for t in threads:
        t.start()
    for _ in range(8):
        client.beat()
    for t in threads:
        t.join(WAIT_S)
    seqs = [c.seq for c in r.received]
    assert len(seqs) == 8 and seqs == sorted(seqs)  # arrival order is seq order, within one priority


def test_two_clients_have_two_sessions(zenoh_pair):
    a, b = (StairpilotClient(zenoh_pair[1], ROBOT, OPERATOR) for _ in range(2))
    assert a.session_id != b.session_id and len(a.session_id) == 32


def test_continue_and_retreat_arm_with_their_mode_and_no_direction(responder, client):
    r = responder(lambda cmd: ack_for(cmd))
    assert client.arm_continue().accepted and client.arm_retreat().accepted
    assert [(c.mode, c.direction) for c in r.received] == [(ArmMode.CONTINUE, None), (ArmMode.RETREAT, None)]


@pytest.mark.parametrize(
    ("answer", "why"),
    [
        (lambda cmd: ack_for(cmd, request_id="someone-else"), "for request 'someone-else'"),
        (lambda cmd: ack_for(cmd, command="abort"), "for command 'abort'"),
        (lambda cmd: b"\x93not an ack", "undecodable Ack"),
        (lambda cmd: ("err", b"agent crashed"), "error reply: agent crashed"),
        (lambda cmd: ack_for(cmd, request_id=""), "for request ''"),  # accepted, but for nobody
    ],
)
def test_a_reply_that_is_not_this_requests_ack_is_never_success(responder, client, answer, why):
    responder(answer)
    result = client.start()
    assert result.outcome is Outcome.BAD_REPLY and not result.accepted
    assert why in result.text


def test_unreadable_command_refusal_with_empty_request_id_is_a_refusal(responder, client):
    responder(lambda cmd: Ack(request_id="", command="start", accepted=False,
                              code=RefusalCode.MALFORMED, text="bad payload"))
    result = client.start()
    assert result.outcome is Outcome.REFUSED and result.code is RefusalCode.MALFORMED


def test_no_reply_at_once_when_nothing_serves_the_key(client):
    t0 = time.monotonic()
    result = client.start(timeout_s=2.0)
    elapsed = time.monotonic() - t0
    assert result.outcome is Outcome.NO_REPLY and not result.accepted
    assert elapsed < 0.5  # zenoh answers "nobody" at once, long before the 2 s timeout
    assert result.attempts == 1


def test_abort_is_retried_once_on_no_reply_and_stays_fast(client):
    t0 = time.monotonic()
    result = client.abort(timeout_s=2.0)
    assert result.outcome is Outcome.NO_REPLY and result.attempts == 2
    assert time.monotonic() - t0 < 0.5
    # the retry is a new request (a repeated one would be refused as a replay, had the first arrived)
    retried = decode_command(result.payload)
    assert retried.request_id == result.request_id and retried.seq == 1


def test_timeout_when_the_responder_never_replies(responder, client):
    r = responder(lambda cmd: None)
    t0 = time.monotonic()
    result = client.pause(timeout_s=0.3)
    elapsed = time.monotonic() - t0
    assert result.outcome is Outcome.TIMEOUT and not result.accepted
    assert 0.25 <= elapsed < 2.0 and 0.25 <= result.elapsed_s
    assert len(r.received) == 1  # it did arrive: only the answer was missing


def test_a_command_that_would_not_encode_is_not_sent(responder, client):
    r = responder(lambda cmd: ack_for(cmd))
    result = client.set_stairs(float("nan"), 0.2, 10)
    assert result.outcome is Outcome.NOT_SENT and result.attempts == 0
    assert "finite" in result.text
    assert r.received == []


async def test_send_async_leaves_the_event_loop_running(responder, client):
    responder(lambda cmd: None)  # the Ack never comes: send waits out its 0.3 s timeout
    pause = Pause(request_id="r-1", operator_id=OPERATOR, session_id=client.session_id, seq=0)
    task = asyncio.create_task(client.send_async(pause, timeout_s=0.3))
    ticks = 0
    while not task.done() and ticks < 1000:
        await asyncio.sleep(0.01)
        ticks += 1
    result = await task
    assert result.outcome is Outcome.TIMEOUT and result.request_id == "r-1"
    assert ticks >= 10  # the loop kept ticking while the query waited


# ---------------------------------------------------------------- telemetry and events


def telemetry(seq: int, robot_id: str = ROBOT) -> Telemetry:
    return Telemetry(
        robot_id=robot_id, seq=seq, stamp_s=seq * 0.02, phase=Phase.NORMAL_CLIMBING_UP,
        direction=Direction.ASCEND, armed=True, manual=False, pitch_rad=0.52, roll_rad=0.0,
        heading_error_rad=0.0, flipper_front_rad=0.1, flipper_rear_rad=0.2,
        flipper_front_ref_rad=0.1, flipper_rear_ref_rad=0.2, track_left_mps=0.1,
        track_right_mps=0.1, distance_m=seq * 0.002, steps_passed=0, supervisor=SupervisorState.OK,
        hold_reason=HoldReason.NONE, controller=OPERATOR, link_age_s=0.005,
    )


def event(seq: int) -> Event:
    return Event(robot_id=ROBOT, seq=seq, stamp_s=seq * 0.01, kind=EventKind.INFO,
                 phase=Phase.IDLE, text=f"note {seq}")


class FakeClock:
    def __init__(self, t: float = 100.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


def until(predicate: Callable[[], bool], updated: threading.Event) -> bool:
    """Wait (bounded) until predicate() holds, woken by the client's on_update."""
    deadline = time.monotonic() + WAIT_S
    while not predicate():
        if time.monotonic() > deadline:
            return False
        updated.wait(0.05)
        updated.clear()
    return True


@pytest.fixture
def watched(zenoh_pair):
    """A client with a fake clock whose on_update sets an Event; and a robot-side publisher factory."""
    robot, operator = zenoh_pair
    updated = threading.Event()
    clock = FakeClock()
    c = StairpilotClient(operator, ROBOT, OPERATOR, clock=clock, on_update=lambda _ch: updated.set(),
                         event_capacity=1000)
    c.open()
    pubs = []

    def publisher(key: str) -> zenoh.Publisher:
        pub = robot.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK)
        pubs.append(pub)
        assert wait_for_subscriber(robot, key, WAIT_S)
        return pub

    yield c, clock, updated, publisher
    c.close()
    for p in pubs:
        p.undeclare()


def test_telemetry_is_latest_wins_with_local_arrival_time(watched):
    c, clock, updated, publisher = watched
    assert c.latest_telemetry() is None and c.telemetry_age_s() is None
    pub = publisher(keys.telemetry(ROBOT))
    for seq in range(49):
        pub.put(encode(telemetry(seq)))
    assert until(lambda: c.stats().telemetry_received == 49, updated)
    clock.t = 250.0  # the last one arrives at local time 250 s
    pub.put(encode(telemetry(49)))
    assert until(lambda: c.stats().telemetry_received == 50, updated)
    latest = c.latest_telemetry()
    assert latest.telemetry.seq == 49 and latest.received_s == 250.0
    assert c.telemetry_age_s(now_s=250.75) == pytest.approx(0.75)


def test_malformed_telemetry_is_counted_and_dropped(watched):
    c, clock, updated, publisher = watched
    pub = publisher(keys.telemetry(ROBOT))
    pub.put(encode(telemetry(1)))
    pub.put(b"\xc1 not msgpack")  # undecodable
    pub.put(encode(telemetry(2, robot_id="other-robot")))  # valid, but not this robot's
    pub.put(encode(Heartbeat(operator_id="x", session_id="s", seq=0, stamp_s=0.0)))  # another message type
    assert until(lambda: c.stats().telemetry_malformed == 3, updated)
    s = c.stats()
    assert s.telemetry_received == 1
    assert c.latest_telemetry().telemetry.seq == 1  # the bad ones displaced nothing


def test_500_events_arrive_in_order_and_none_is_lost(watched):
    c, clock, updated, publisher = watched
    pub = publisher(keys.events(ROBOT))
    for seq in range(500):
        pub.put(encode(event(seq)))
    got: list[Event] = []
    assert until(lambda: got.extend(c.events()) or len(got) >= 500, updated)
    assert [e.seq for e in got] == list(range(500))
    assert c.events() == []  # drained
    s = c.stats()
    assert (s.events_received, s.events_missed, s.events_overflowed, s.events_malformed) == (500, 0, 0, 0)


def test_event_gaps_overflow_and_garbage_are_counted(zenoh_pair):
    robot, operator = zenoh_pair
    updated = threading.Event()
    with StairpilotClient(operator, ROBOT, OPERATOR, event_capacity=10,
                          on_update=lambda _ch: updated.set()) as c:
        pub = robot.declare_publisher(keys.events(ROBOT), congestion_control=zenoh.CongestionControl.BLOCK)
        assert wait_for_subscriber(robot, keys.events(ROBOT), WAIT_S)
        pub.put(b"")
        for seq in [*range(0, 5), *range(8, 28)]:  # seq 5, 6, 7 never sent: 3 missed
            pub.put(encode(event(seq)))
        assert until(lambda: c.stats().events_received == 25, updated)
        s = c.stats()
        assert (s.events_missed, s.events_overflowed, s.events_malformed) == (3, 15, 1)
        assert [e.seq for e in c.events()] == list(range(18, 28))  # the newest 10 kept


def test_ground_truth_failures_of_this_robot_are_kept_in_order_and_others_ignored(watched):
    from shared.messages import GroundTruthFailure

    c, clock, updated, publisher = watched
    pub = publisher(keys.sim_failures(ROBOT))

    def failure(seq: int, robot_id: str = ROBOT) -> GroundTruthFailure:
        return GroundTruthFailure(robot_id=robot_id, seq=seq, mode="slipping", t_s=10.0 + seq, detail=f"#{seq}")

    pub.put(encode(failure(0)))
    pub.put(encode(failure(1, robot_id="other-robot")))  # valid, but another robot's: not ours to show
    pub.put(b"\xc1 not msgpack")
    pub.put(encode(failure(2)))
    assert until(lambda: c.stats().failures_received == 2, updated)
    assert [(f.seq, f.t_s, f.detail) for f in c.failures()] == [(0, 10.0, "#0"), (2, 12.0, "#2")]
    assert c.failures() == []  # drained


# ---------------------------------------------------------------- heartbeat and manual drive


def test_heartbeat_pacer_beats_once_per_period_and_never_in_bursts():
    pacer = HeartbeatPacer(0.2)
    ticks = [0.0, 0.05, 0.1, 0.19, 0.2, 0.3, 0.41, 1.5, 1.51, 1.7]
    assert [t for t in ticks if pacer.due(t)] == [0.0, 0.2, 0.41, 1.5, 1.7]
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="heartbeat period"):
            HeartbeatPacer(bad)


def received_on(session: zenoh.Session, key: str, type_) -> tuple[list, threading.Event]:
    got: list = []
    arrived = threading.Event()
    session.declare_subscriber(key, lambda s: (got.append(decode(s.payload, type_)), arrived.set()))
    return got, arrived


def test_beat_puts_numbered_heartbeats_stamped_by_the_clients_clock(zenoh_pair):
    robot, operator = zenoh_pair
    got, arrived = received_on(robot, keys.operator_heartbeat(ROBOT, OPERATOR), Heartbeat)
    clock = FakeClock(7.0)
    with StairpilotClient(operator, ROBOT, OPERATOR, clock=clock) as c:
        assert wait_for_subscriber(operator, keys.operator_heartbeat(ROBOT, OPERATOR), WAIT_S)
        pacer = HeartbeatPacer(0.2)
        for tick in range(10):  # the caller's loop at 20 Hz: beats on ticks 0, 4, 8
            clock.t = 7.0 + tick * 0.05
            if pacer.due(clock.t):
                c.beat()
        deadline = time.monotonic() + WAIT_S
        while len(got) < 3 and time.monotonic() < deadline:
            arrived.wait(0.05)
    assert [(h.seq, h.operator_id) for h in got] == [(0, OPERATOR), (1, OPERATOR), (2, OPERATOR)]
    assert {h.session_id for h in got} == {c.session_id}
    assert [h.stamp_s for h in got] == pytest.approx([7.0, 7.2, 7.4])


def test_drive_puts_a_manual_setpoint_with_this_operator_and_the_next_seq(zenoh_pair):
    robot, operator = zenoh_pair
    got, arrived = received_on(robot, keys.operator_manual(ROBOT, OPERATOR), ManualSetpoint)
    with StairpilotClient(operator, ROBOT, OPERATOR) as c:
        assert wait_for_subscriber(operator, keys.operator_manual(ROBOT, OPERATOR), WAIT_S)
        c.drive(deadman=True, speed_mps=0.1, flipper_front_rate_radps=-0.3)
        c.drive(deadman=False)
        deadline = time.monotonic() + WAIT_S
        while len(got) < 2 and time.monotonic() < deadline:
            arrived.wait(0.05)
    first, second = got
    assert (first.seq, first.deadman, first.speed_mps, first.flipper_front_rate_radps) == (0, True, 0.1, -0.3)
    assert (second.seq, second.deadman, second.speed_mps) == (1, False, 0.0)
    assert first.operator_id == OPERATOR and first.session_id == second.session_id == c.session_id


def test_puts_need_an_open_client_and_close_is_idempotent(zenoh_pair):
    c = StairpilotClient(zenoh_pair[1], ROBOT, OPERATOR)
    with pytest.raises(RuntimeError, match="not open"):
        c.beat()
    c.open()
    c.beat()
    c.close()
    c.close()
    with pytest.raises(RuntimeError, match="not open"):
        c.beat()


@pytest.mark.parametrize(("robot_id", "operator_id", "what"),
                         [("bad/id", OPERATOR, "robot id"), (ROBOT, "", "operator id"),
                          (ROBOT, "has space", "operator id"),
                          (ROBOT, "me@host", "operator id"),  # a name goes into the keys: no '@' or '.'
                          (ROBOT, "*", "operator id")])
def test_bad_ids_are_user_errors(zenoh_pair, robot_id, operator_id, what):
    with pytest.raises(UserError, match=f"{what} .* is not allowed"):
        StairpilotClient(zenoh_pair[1], robot_id, operator_id)


# ---------------------------------------------------------------- discovery


def test_discovery_sees_an_agent_token_appear_and_go(zenoh_sessions, zenoh_port):
    me = zenoh_sessions(listen_port=zenoh_port)
    changed = threading.Event()
    with RobotWatcher(me, on_change=changed.set) as watcher:
        assert discover(me, 0.5) == [] and watcher.robots() == []
        agent = zenoh_sessions(connect_ports=[zenoh_port])
        other = zenoh_sessions(connect_ports=[zenoh_port])
        tokens = [  # a token lives as long as its Python object
            agent.liveliness().declare_token(keys.alive("kenaf-2")),
            other.liveliness().declare_token(keys.alive("quince-1")),
            other.liveliness().declare_token("elsewhere/quince-1/alive"),  # not a stairpilot key: ignored
        ]
        assert until(lambda: watcher.robots() == ["kenaf-2", "quince-1"], changed)
        assert discover(me, 0.5) == ["kenaf-2", "quince-1"]

        agent.close()  # its process going away: the token goes with the session
        assert until(lambda: watcher.robots() == ["quince-1"], changed)
        assert discover(me, 0.5) == ["quince-1"]
        changes = watcher.changes()
        assert set(changes[:2]) == {RobotChange("kenaf-2", True), RobotChange("quince-1", True)}
        assert changes[2:] == [RobotChange("kenaf-2", False)]
        assert watcher.changes() == []  # drained
        del tokens


def test_a_watcher_opened_late_reports_the_robots_already_there(zenoh_pair):
    robot, operator = zenoh_pair
    token = robot.liveliness().declare_token(keys.alive(ROBOT))
    assert wait_for_token(operator, keys.alive(ROBOT), WAIT_S)
    assert discover(operator, 0.5) == [ROBOT]
    changed = threading.Event()
    with RobotWatcher(operator, on_change=changed.set) as watcher:  # history=True
        assert until(lambda: watcher.robots() == [ROBOT], changed)
        assert watcher.changes() == [RobotChange(ROBOT, True)]
        token.undeclare()
        assert until(lambda: watcher.robots() == [], changed)
        assert watcher.changes() == [RobotChange(ROBOT, False)]
