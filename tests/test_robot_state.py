"""State for late joiners: the agent's ``stairpilot/<id>/state`` snapshot (robot_agent/node/state.py),
what ``shared.discovery.fetch_states`` makes of it, and the monitor, ``discover`` and a second console
that start after a hold and after ``set_stairs``: each shows the hold, its reason and the stairs at once."""

from __future__ import annotations

import io
import math
import subprocess
import sys
import threading
import time

import pytest

from console.cli import Join, join_plan
from console.monitor.monitor import describe_state, run_monitor
from robot_agent.core.agent_core import AgentCore, OperatorInputs
from robot_agent.node.state import StateServer, robot_state
from shared import keys
from shared import messages as m
from shared.client import HeartbeatPacer, StairpilotClient
from shared.discovery import fetch_state, fetch_states, wait_for_queryable, wait_for_token
from shared.profiles import load_robot
from shared.proc import stairpilot_argv
from shared.wire import encode

KENAF = load_robot("kenaf")
OP = "op-a"


def held_core() -> AgentCore:
    """A core that took control for OP, accepted 30°/200 mm/4 steps and was aborted (no sensor frame)."""
    core = AgentCore(KENAF, robot_id="r-1")
    beat = m.Heartbeat(operator_id=OP, session_id="s1", seq=1, stamp_s=0.0)
    core.step(None, OperatorInputs(commands=(m.TakeControl(request_id="1", operator_id=OP, session_id="s1", seq=1),), heartbeats=(beat,)),
              0.0)
    core.step(None, OperatorInputs(commands=(m.SetStairs(request_id="2", operator_id=OP, session_id="s1", seq=2, incline_rad=math.radians(30),
                                                         pitch_m=0.2, steps=4),), heartbeats=(beat,)), 0.005)
    core.step(None, OperatorInputs(commands=(m.Abort(request_id="3", operator_id=OP, session_id="s1", seq=3),), heartbeats=(beat,)), 0.01)
    return core


# ---------------------------------------------------------------- the snapshot (pure)


def test_the_snapshot_carries_the_hold_and_its_reason_the_stairs_and_the_controller():
    core = held_core()
    server = StateServer(None, "r-1")  # type: ignore[arg-type]  # offer and snapshot only: not opened
    assert server.snapshot() is None  # nothing offered yet
    server.offer(0.0, AgentCore(KENAF).state)
    assert server.snapshot().phase is m.Phase.IDLE  # offers replace each other: the newest counts
    events = list(core.events)
    server.offer(core.t_s, core.state, events)
    snap = server.snapshot()
    assert snap.phase is m.Phase.SAFE_HOLD and snap.supervisor is m.SupervisorState.HOLD
    assert snap.hold_reason is m.HoldReason.ABORT and snap.hold_text == "abort by 'op-a'"  # the supervisor's words, naming who aborted
    assert snap.phase_text.endswith("→ safe_hold: abort")  # the phase event that began the hold
    assert snap.stairs == m.StairsInUse(incline_rad=pytest.approx(math.radians(30)), pitch_m=pytest.approx(0.2),
                                        steps=4)
    assert snap.controller == OP and snap.stamp_s == 0.01
    assert snap.event_seq == max(ev.seq for ev in events) > 0
    encode(snap)  # a valid wire message
    line = describe_state(snap)
    assert line.startswith("safe_hold: ") and "sup HOLD abort (" in line
    assert "stairs θs 30.0° p 200 mm n 4" in line and line.endswith("ctl op-a")


def test_a_fresh_agent_has_no_stairs_and_nobody_in_control():
    snap = robot_state("r-1", 0.0, AgentCore(KENAF).state, "", 0)
    assert (snap.phase, snap.stairs, snap.controller, snap.hold_text) == (m.Phase.IDLE, None, "", "")
    assert describe_state(snap) == "idle | sup ok | stairs none set | ctl -"


def test_a_console_joining_a_controlled_robot_becomes_an_observer_with_its_stairs():
    core = held_core()
    snap = robot_state("r-1", core.t_s, core.state, "pitch_up_ascend → safe_hold: abort", 5)
    join = join_plan("r-1", snap, observer=False, form=None, stairs_flag=None)
    assert join.observer and join.form == {"incline": "30", "pitch": "200", "steps": "4"}
    assert "r-1 when this console joined: safe_hold" in join.lines[0] and "HOLD abort" in join.lines[0]
    assert "controlled by 'op-a'" in join.lines[1]
    # nobody in control: an operator console, and --stairs names the form's stairs
    free = robot_state("r-1", 0.0, core.state.__class__(stairs=core.state.stairs), "", 0)
    join = join_plan("r-1", free, observer=False, form={"incline": "45", "pitch": "200", "steps": "3"},
                     stairs_flag="paper-45-200")
    assert not join.observer and join.form == {"incline": "45", "pitch": "200", "steps": "3"}
    # no agent answered: what the flags say
    assert join_plan(None, None, True, {"steps": "3"}, None) == Join(True, {"steps": "3"}, [])


# ---------------------------------------------------------------- over zenoh


@pytest.mark.live
def test_the_state_is_answered_on_its_own_key_and_to_a_wildcard(zenoh_pair):
    robot, operator = zenoh_pair
    core = held_core()
    server = StateServer(robot, "r-1").open()
    other = StateServer(robot, "r-2").open()
    try:
        assert wait_for_queryable(operator, keys.state("r-1"), 5.0)
        assert fetch_state(operator, "r-1") is None  # nothing offered yet: an error reply, not a state
        server.offer(core.t_s, core.state, core.events)
        other.offer(0.0, AgentCore(KENAF, robot_id="r-2").state)
        t0 = time.monotonic()
        snap = fetch_state(operator, "r-1")
        assert time.monotonic() - t0 < 0.4  # answered at once, not at the timeout
        assert snap is not None and snap.hold_reason is m.HoldReason.ABORT and snap.robot_id == "r-1"
        every = fetch_states(operator)  # stairpilot/*/state: each answers on its own key
        assert set(every) == {"r-1", "r-2"} and every["r-2"].phase is m.Phase.IDLE
        assert fetch_state(operator, "nobody") is None
    finally:
        server.close()
        other.close()


@pytest.fixture
def held_agent(child_processes, zenoh_sessions, zenoh_port):
    """A real ``stairpilot agent`` (no driver) on this test's port: op-a took control, set the paper's
    30°/200 mm/4 stairs and aborted; op-a keeps beating from a thread until teardown."""
    rid = "late-1"
    session = zenoh_sessions(listen_port=zenoh_port)
    agent = child_processes(stairpilot_argv("agent", "--robot-id", rid, "--zenoh-port", str(zenoh_port)),
                            name="agent")
    agent.wait_for_line(r"ready", 90.0)
    assert wait_for_token(session, keys.alive(rid), 10.0)
    client = StairpilotClient(session, rid, OP).open()
    stop = threading.Event()
    pacer = HeartbeatPacer()

    def beat() -> None:
        while not stop.wait(0.02):
            if pacer.due(time.monotonic()):
                client.beat()

    beater = threading.Thread(target=beat, daemon=True)
    beater.start()
    for send in (client.take_control,
                 lambda: client.set_stairs(incline_rad=math.radians(30), pitch_m=0.2, steps=4), client.abort):
        r = send()
        assert r.accepted, r.describe()
    try:
        yield rid, zenoh_port, session
    finally:
        stop.set()
        beater.join(2)
        client.close()


@pytest.mark.live
def test_a_monitor_started_after_a_hold_shows_it_and_its_reason_within_a_second(held_agent, zenoh_sessions):
    rid, port, _session = held_agent
    late = zenoh_sessions(connect_ports=[port])  # a monitor that joins now
    out = io.StringIO()
    t0 = time.monotonic()
    run_monitor(late, robot_id=None, stop=threading.Event(), out=out, duration_s=1.0)
    assert time.monotonic() - t0 < 1.5
    lines = out.getvalue().splitlines()
    state = [line for line in lines if f"{rid}  " in line and " STATE " in line]
    assert len(state) == 1, lines
    assert "safe_hold" in state[0] and "sup HOLD abort (abort by 'op-a')" in state[0], state[0]
    assert "stairs θs 30.0° p 200 mm n 4" in state[0] and "ctl op-a" in state[0]
    status = [line for line in lines if line.startswith(f"{rid}  link")]
    assert status and "sup HOLD abort (abort by 'op-a')" in status[-1], lines  # the status line names the reason too


@pytest.mark.live
def test_discover_shows_each_robots_state(held_agent):
    rid, port, _session = held_agent
    out = subprocess.run([sys.executable, "-m", "shared.cli", "discover", "--zenoh-port", str(port)],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    (line,) = out.stdout.splitlines()
    assert line.startswith(f"{rid}  safe_hold") and "HOLD abort (abort by 'op-a')" in line
    assert "stairs θs 30.0° p 200 mm n 4" in line and line.endswith("ctl op-a")


@pytest.mark.live
async def test_a_second_console_opens_as_an_observer_with_the_stairs_and_the_hold(held_agent, zenoh_sessions,
                                                                                   monkeypatch):
    import textual._wait

    from console.app import make_app
    from console.cli import _joined_robot
    from console.widgets.event_log import EventLog
    from console.widgets.link_bar import LinkBar

    monkeypatch.setattr(textual._wait, "SLEEP_IDLE", textual._wait.SLEEP_GRANULARITY / 2)  # as test_console_app
    rid, port, _session = held_agent
    second = zenoh_sessions(connect_ports=[port])
    robot_id, state = _joined_robot(second, None)  # no --robot-id: the only robot alive
    assert robot_id == rid and state is not None
    join = join_plan(robot_id, state, observer=False, form=None, stairs_flag=None)
    app = make_app(second, None, "me-observer", join.observer, initial_form=join.form,
                   status_note=f"zenoh 127.0.0.1:{port}", start_lines=join.lines)
    async with app.run_test(size=(120, 40)) as pilot:
        deadline = time.monotonic() + 10.0
        while "OBSERVER" not in app.get_screen_main().query_one(LinkBar).shown_text:
            assert time.monotonic() < deadline
            await pilot.pause(0.05)
        screen = app.get_screen_main()
        assert [screen.query_one(f"#{name}").value for name in ("incline", "pitch", "steps")] == ["30", "200", "4"]
        bar = screen.query_one(LinkBar).shown_text
        assert f"zenoh 127.0.0.1:{port}" in bar  # the status line: where this robot is found
        log = "\n".join(screen.query_one(EventLog).lines_text)
        assert f"{rid} when this console joined: safe_hold" in log and "HOLD abort (abort by 'op-a')" in log
        assert "controlled by 'op-a'" in log
