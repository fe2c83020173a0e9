"""``stairpilot monitor``: its lines, its bookkeeping, and its recordings against real zenoh.

Three layers: pure formatting and state (no zenoh); the monitor as a
subprocess fed by a publisher written here (exact counts we chose); and the
monitor watching a scripted mission of the real sim and agent processes,
checked against the agent's consecutive event seq and a second, independent
FIFO subscriber of the test's own.
"""

from __future__ import annotations

import math
import signal
import subprocess
import threading
import time

import pytest
import zenoh
from live_stall import rerun_on_stall, scheduling_holds, stall_explains

from shared import keys
from shared.discovery import wait_for_subscriber
from shared.messages import (
    Direction,
    Event,
    EventKind,
    HoldReason,
    Phase,
    SupervisorState,
    Telemetry,
)
from console.monitor.monitor import NO_ROBOT_LINE, STALE_AFTER_S, MonitorState, RobotView, format_event, format_status
from shared.rerun_log import telemetry_scalars
from shared.proc import ChildProcess, stairpilot_argv
from shared.wire import decode, decode_json, encode

# Only the scripted mission against the real sim and agent is rerun, and only for a
# live_stall.LiveStall (the agent held for a scheduling reason: the machine stalled it).

ROBOT = "kenaf-m"
WAIT_S = 10.0


def telemetry(seq: int, **kw) -> Telemetry:
    base = dict(
        robot_id=ROBOT, seq=seq, stamp_s=0.02 * seq, phase=Phase.NORMAL_CLIMBING_UP,
        direction=Direction.ASCEND, armed=True, manual=False, pitch_rad=math.radians(30.0),
        roll_rad=math.radians(-2.0), heading_error_rad=math.radians(1.5), flipper_front_rad=math.radians(10.0),
        flipper_rear_rad=math.radians(-20.0), flipper_front_ref_rad=math.radians(11.0),
        flipper_rear_ref_rad=math.radians(-21.0), track_left_mps=0.1, track_right_mps=0.12,
        distance_m=1.234, steps_passed=3, supervisor=SupervisorState.OK, hold_reason=HoldReason.NONE,
        controller="op-a", link_age_s=0.005,
    )
    base.update(kw)
    return Telemetry(**base)


def event(seq: int, **kw) -> Event:
    base = dict(robot_id=ROBOT, seq=seq, stamp_s=1.0 + seq, kind=EventKind.PHASE,
                phase=Phase.PITCH_UP_ASCEND, text=f"event number {seq}")
    base.update(kw)
    return Event(**base)


# ---------------------------------------------------------------- pure: lines and bookkeeping


def test_status_line_shows_link_age_then_stale_past_the_limit():
    view = RobotView(ROBOT, latest=telemetry(5), received_s=100.0)
    fresh = format_status(view, now_s=100.25)
    assert fresh.startswith(f"{ROBOT}  link 0.25 s")
    assert "STALE" not in fresh
    assert STALE_AFTER_S < 3.0
    stale = format_status(view, now_s=103.0)
    assert stale.startswith(f"{ROBOT}  STALE 3.0 s")


def test_status_line_carries_the_state_in_degrees_and_metres():
    line = format_status(RobotView(ROBOT, latest=telemetry(5), received_s=0.0), now_s=0.0)
    for part in ("normal_climbing_up (ascend)", "sup ok", "pitch +30.0°", "roll -2.0°", "heading +1.5°",
                 "F +10.0°", "R -20.0°", "dist 1.23 m", "steps 3", "ctl op-a"):
        assert part in line, (part, line)


def test_status_line_names_the_hold_reason_and_a_missing_controller():
    tel = telemetry(1, phase=Phase.SAFE_HOLD, supervisor=SupervisorState.HOLD,
                    hold_reason=HoldReason.HEARTBEAT_LOST, controller="", heading_error_rad=None)
    line = format_status(RobotView(ROBOT, latest=tel, received_s=0.0), now_s=0.0)
    assert "sup HOLD heartbeat_lost" in line
    assert "ctl -" in line
    assert "heading" not in line  # not observable: not shown as a number


def test_status_before_any_telemetry_says_so():
    assert format_status(RobotView(ROBOT), now_s=5.0) == f"{ROBOT}  no telemetry yet"
    assert "agent gone" in format_status(RobotView(ROBOT, alive=False), now_s=5.0)


def test_event_line_has_time_kind_phase_text_and_code():
    line = format_event(event(3, kind=EventKind.HOLD, phase=Phase.SAFE_HOLD, text="no heartbeat for 0.6 s",
                              code="heartbeat_lost"))
    assert line == f"{ROBOT}  t 4.000 s  HOLD     safe_hold              no heartbeat for 0.6 s [heartbeat_lost]"


def test_state_counts_seq_gaps_and_restarts():
    st = MonitorState(robot_filter=ROBOT)
    notes = [st.on_event(event(s)) for s in (0, 1, 2, 5, 6, 0, 1)]
    v = st.robots[ROBOT]
    assert v.events == 7
    assert v.events_missed == 2  # 3 and 4
    assert v.restarts == 1
    assert "2 event(s) missed (seq 3..4)" in notes[3]
    assert "restarted" in notes[5]
    assert [n for i, n in enumerate(notes) if i not in (3, 5)] == [None] * 5


def test_status_says_so_while_no_robot_was_seen():
    assert MonitorState().status_lines(0.0) == [NO_ROBOT_LINE]
    assert MonitorState(robot_filter=ROBOT).status_lines(0.0) == [f"{ROBOT}  no telemetry yet"]


def test_state_filters_robots_and_keeps_the_newest_telemetry():
    st = MonitorState(robot_filter=ROBOT)
    assert not st.wants("other") and st.wants(ROBOT)
    st.on_telemetry(telemetry(1), 1.0)
    st.on_telemetry(telemetry(2), 2.0)
    v = st.robots[ROBOT]
    assert (v.telemetry, v.latest.seq, v.received_s) == (2, 2, 2.0)


def test_rerun_scalars_are_in_the_units_their_paths_name():
    s = telemetry_scalars(telemetry(0))
    assert s["estimate/pitch_deg"] == pytest.approx(30.0)
    assert s["flippers/rear_ref_deg"] == pytest.approx(-21.0)
    assert s["tracks/left_mm_s"] == pytest.approx(100.0)
    assert s["progress/distance_m"] == pytest.approx(1.234)
    assert s["supervisor/hold"] == 0.0 and s["link/sensor_age_ms"] == pytest.approx(5.0)
    assert "estimate/heading_error_deg" not in telemetry_scalars(telemetry(0, heading_error_rad=None))


# ---------------------------------------------------------------- bad arguments


@pytest.mark.parametrize("argv, says", [
    (["--duration", "-1"], "--duration '-1' is not allowed; use a positive number of seconds"),
    (["--duration", "soon"], "--duration 'soon' is not allowed"),
    (["--robot-id", "a/b"], "--robot-id: robot id 'a/b' is not allowed"),
    (["--record", "out.txt"], "name a rerun file ending in .rrd"),
    (["--events", "/no/such/dir/e.jsonl"], "--events '/no/such/dir/e.jsonl': cannot write there"),
    (["--zenoh-config", "/no/such.json5"], "does not exist"),
])
def test_bad_arguments_exit_2_with_one_line(argv, says):
    out = subprocess.run(stairpilot_argv("monitor", *argv), capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1, out.stderr
    assert says in lines[0]
    assert "Traceback" not in out.stderr


# ---------------------------------------------------------------- against a publisher of our own


def start_monitor(tmp_path, port: int, *extra: str) -> ChildProcess:
    mon = ChildProcess(stairpilot_argv("monitor", "--zenoh-port", str(port), *extra), name="monitor",
                       log_dir=tmp_path / "logs").start()
    mon.wait_for_line(r"monitor: ready", timeout_s=WAIT_S)
    return mon


def stop_with_sigterm(mon: ChildProcess) -> int:
    mon._signal_group(signal.SIGTERM)  # what a service manager sends; the monitor must flush and exit 0
    deadline = time.monotonic() + WAIT_S
    while mon.running and time.monotonic() < deadline:
        time.sleep(0.02)
    return mon.stop()


@pytest.mark.live
def test_every_published_event_and_telemetry_is_recorded_and_flushed_on_sigterm(tmp_path, zenoh_sessions,
                                                                                 zenoh_port):
    from rerun.chunk import RrdReader

    robot_side = zenoh_sessions(listen_port=zenoh_port)
    events_file, rrd = tmp_path / "ev.jsonl", tmp_path / "rec.rrd"
    mon = start_monitor(tmp_path, zenoh_port, "--robot-id", ROBOT, "--events", str(events_file),
                        "--record", str(rrd))
    try:
        assert wait_for_subscriber(robot_side, keys.events(ROBOT), WAIT_S)
        assert wait_for_subscriber(robot_side, keys.telemetry(ROBOT), WAIT_S)
        block = zenoh.CongestionControl.BLOCK
        ev_pub = robot_side.declare_publisher(keys.events(ROBOT), congestion_control=block)
        tel_pub = robot_side.declare_publisher(keys.telemetry(ROBOT), congestion_control=block)
        n_events, n_tel = 200, 1000  # a burst far faster than the 50 ms drain: nothing may be latest-wins
        for i in range(n_tel):
            tel_pub.put(encode(telemetry(i)))
            if i < n_events:
                ev_pub.put(encode(event(i)))
        other = Telemetry(**{**{f: getattr(telemetry(0), f) for f in Telemetry.__struct_fields__},
                             "robot_id": "someone-else"})
        tel_pub.put(encode(other))  # another robot's id on our key: refused, not recorded
        last = format_event(event(n_events - 1))
        mon.wait_until(lambda: last in mon.stdout_text(), WAIT_S, "showing the last event")
        # the status line shows the newest of the burst: seq 999 at 19.98 s robot time
        mon.wait_until(lambda: "| t 20.0 s | normal_climbing_up" in mon.stdout_text(), WAIT_S,
                       "showing a status line")
        assert stop_with_sigterm(mon) == 0
    finally:
        mon.stop()
    lines = events_file.read_bytes().splitlines()
    assert [decode_json(line, Event).seq for line in lines] == list(range(n_events))
    pitch = [ch.to_record_batch() for ch in RrdReader(str(rrd)).stream()
             if str(ch.entity_path) == f"/robots/{ROBOT}/estimate/pitch_deg" and not ch.is_static]
    assert sum(b.num_rows for b in pitch) == n_tel
    # the agent's stamp_s on robot_time (the base agent and simulator log on), arrival on wall_clock
    assert all({"robot_time", "wall_clock"} <= set(b.schema.names) for b in pitch)
    robot_times = sorted(t for b in pitch for t in b.column("robot_time").cast("int64").to_pylist())
    assert robot_times[-1] == pytest.approx(0.02 * (n_tel - 1) * 1e9, abs=1e3)  # ns
    walls = [t for b in pitch for t in b.column("wall_clock").cast("int64").to_pylist()]
    assert abs(min(walls) * 1e-9 - time.time()) < 120  # arrival, on the wall clock (s since the epoch)
    event_rows = sum(ch.to_record_batch().num_rows for ch in RrdReader(str(rrd)).stream()
                     if str(ch.entity_path) == f"/robots/{ROBOT}/log/phases")  # the test's events are phase events
    assert event_rows == n_events
    err = mon.stderr_text()
    assert f"{ROBOT}: {n_tel} telemetry, {n_events} events (seq 0..{n_events - 1}), 0 missed, 1 malformed" in err
    assert f"{n_events} event(s) written" in err


@pytest.mark.live
def test_duration_ends_the_monitor_by_itself_with_the_events_written(tmp_path, zenoh_sessions, zenoh_port):
    robot_side = zenoh_sessions(listen_port=zenoh_port)
    events_file = tmp_path / "ev.jsonl"
    mon = start_monitor(tmp_path, zenoh_port, "--events", str(events_file), "--duration", "2")
    try:
        # no --robot-id: every robot's events, by wildcard
        assert wait_for_subscriber(robot_side, keys.events("r-a"), WAIT_S)
        for rid in ("r-a", "r-b"):
            robot_side.put(keys.events(rid), encode(event(0, robot_id=rid)),
                           congestion_control=zenoh.CongestionControl.BLOCK)
        mon.wait_until(lambda: not mon.running, WAIT_S + 3, "finished")
    finally:
        mon.stop()
    assert mon.returncode == 0
    assert sorted(decode_json(line, Event).robot_id for line in events_file.read_bytes().splitlines()) == \
        ["r-a", "r-b"]
    assert "r-a: 0 telemetry, 1 events" in mon.stderr_text()


@pytest.mark.live
def test_a_ground_truth_failure_of_a_simulated_robot_is_shown_and_counted(tmp_path, zenoh_sessions, zenoh_port):
    from shared.messages import GroundTruthFailure

    robot_side = zenoh_sessions(listen_port=zenoh_port)
    mon = start_monitor(tmp_path, zenoh_port, "--duration", "2")
    try:
        assert wait_for_subscriber(robot_side, keys.sim_failures("r-f"), WAIT_S)
        failure = GroundTruthFailure(robot_id="r-f", seq=0, mode="excessive_shock", t_s=31.25,
                                     detail="20 ms mean acceleration 2.41 g > 2 g")
        robot_side.put(keys.sim_failures("r-f"), encode(failure), congestion_control=zenoh.CongestionControl.BLOCK)
        mon.wait_until(lambda: not mon.running, WAIT_S + 3, "finished")
    finally:
        mon.stop()
    assert "r-f  t 31.250 s  FAILURE  (ground truth) excessive_shock: 20 ms mean acceleration 2.41 g > 2 g" \
        in mon.stdout_text()
    assert "r-f: 0 telemetry, 0 events, 0 missed, 0 malformed, 1 ground-truth failures" in mon.stderr_text()


# ---------------------------------------------------------------- against the real sim and agent


class PlainFifo:
    """The test's own subscriber, independent of console.monitor.monitor: every event payload, in order."""

    def __init__(self, session: zenoh.Session, key: str) -> None:
        self.payloads: list[bytes] = []
        self._lock = threading.Lock()
        self._sub = session.declare_subscriber(key, self._on)

    def _on(self, sample: zenoh.Sample) -> None:
        with self._lock:
            self.payloads.append(sample.payload.to_bytes())

    def events(self) -> list[Event]:
        with self._lock:
            return [decode(p, Event) for p in self.payloads]


@rerun_on_stall
@pytest.mark.slow  # ~15 s: starts the sim and the agent
@pytest.mark.live
def test_monitor_records_every_event_of_a_scripted_mission(tmp_path, zenoh_sessions, zenoh_port):
    from shared.client import StairpilotClient
    from console.demo.launcher import DemoNodes
    from shared.profiles import load_stairs

    session = zenoh_sessions(listen_port=zenoh_port)  # the test is the hub; everyone else joins it
    rid = "kenaf-mon"
    ours = PlainFifo(session, keys.events(rid))
    # the agent holding for a scheduling reason (a stalled machine) spoils the script: arm is refused
    with stall_explains(lambda: scheduling_holds(ours.events())):
        events_file = tmp_path / "events.jsonl"
        mon = start_monitor(tmp_path, zenoh_port, "--robot-id", rid, "--events", str(events_file))
        try:
            # both subscribers exist before the agent starts, so its events from seq 0 reach them
            with DemoNodes(robot="kenaf", stairs="paper-30-200", seed=1, robot_id=rid, port=zenoh_port,
                           say=lambda _line: None, log_dir=tmp_path / "logs") as nodes:
                nodes.start_sim("ascend")
                nodes.start_agent(session)
                stairs = load_stairs("paper-30-200")
                with StairpilotClient(session, rid, "op-test") as op:
                    # a short scripted mission: control, stairs, arm, start, pause, resume, abort, reset
                    _beat_for(op, 0.3)
                    assert op.take_control().outcome.value == "accepted"
                    assert op.set_stairs(incline_rad=stairs.incline, pitch_m=stairs.pitch,
                                         steps=stairs.steps).outcome.value == "accepted"
                    deadline = time.monotonic() + 20
                    while (r := op.arm(Direction.ASCEND)).outcome.value != "accepted":
                        assert time.monotonic() < deadline, r.describe()
                        _beat_for(op, 0.3)
                    op.start()
                    _beat_for(op, 1.0)
                    op.pause()
                    _beat_for(op, 0.3)
                    op.resume()
                    _beat_for(op, 0.5)
                    op.abort()
                    _beat_for(op, 0.3)
                    op.reset()
                    op.release_control()
                    _beat_for(op, 0.5)
                    n_ours = len(ours.events())
                    mon.wait_until(lambda: events_file.exists() and len(events_file.read_bytes().splitlines())
                                   >= n_ours, WAIT_S, "writing every event")
            assert stop_with_sigterm(mon) == 0
        finally:
            mon.stop()
        recorded = [decode_json(line, Event) for line in events_file.read_bytes().splitlines()]
        theirs = ours.events()
        # The agent numbers its events consecutively from its start (robot_agent/core.py counts from 1;
        # shared/messages.py says "from 0": either is a start). No gap from there means the test's listener
        # got everything the agent published, and the monitor recorded exactly that.
        first = theirs[0].seq
        assert first in (0, 1)
        assert [e.seq for e in theirs] == list(range(first, first + len(theirs)))
        assert recorded == theirs
        kinds = {e.kind for e in recorded}
        assert {EventKind.PHASE, EventKind.CONTROL, EventKind.HOLD, EventKind.RESET} <= kinds, kinds
        assert f"{rid}: " in mon.stderr_text() and "0 missed" in mon.stderr_text()


def _beat_for(client, seconds: float) -> None:
    """Keep the heartbeat going (every 0.1 s) for ``seconds`` of wall time."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        client.beat()
        time.sleep(0.1)
