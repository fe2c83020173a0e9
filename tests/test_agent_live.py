"""The agent node live: ``stairpilot agent`` (and ``stairpilot sim``) as child processes over zenoh
on loopback, driven through the client library with heartbeats from the test's own loop."""

from __future__ import annotations

import math
import os
import re
import signal
import sys
import time

import pytest
from agent_live_helpers import (
    ROBOT,
    Live,
    Operator,
    latest,
    phases_of,
    script_start,
    sim_args,
    start_live,
    wait_until,
)
from live_stall import rerun_on_stall

from robot_agent.mission.lockstep import MissionConfig, run_mission
from shared import keys
from shared import messages as m
from shared.client import Outcome
from shared.messages import Direction, HoldReason, Phase, RefusalCode, SupervisorState
from shared.proc import free_port, stairpilot_argv
from shared.profiles import load_stairs

# Real-time processes on a shared 2-core VM: CPU steal stalls them for 20-800 ms now and
# then and the supervisor rightly holds the robot. The tests that can lose that race raise
# live_stall.LiveStall when they see it and are rerun for it only (rerun_on_stall); the rest
# are not rerun at all.
pytestmark = [pytest.mark.live]
STAIRS = load_stairs("paper-30-200")
DT = 1.0 / ROBOT.supervisor.control_rate
TIMEOUT_S = ROBOT.supervisor.heartbeat_timeout
SEED = 0


# ---------------------------------------------------------------- a full ascent


@rerun_on_stall
@pytest.mark.slow
def test_a_full_ascent_over_zenoh_takes_the_lockstep_phases(child_processes, zenoh_sessions):
    lockstep = run_mission(MissionConfig(ROBOT, STAIRS, Direction.ASCEND, seed=SEED))
    expected = [p["phase"] for p in lockstep.phases]
    assert lockstep.outcome == "completed"
    assert expected == ["idle", "armed", "pitch_up_ascend", "normal_climbing_up", "pitch_down_ascend", "completed"]

    rid = "ascent"
    live = start_live(child_processes, zenoh_sessions, free_port(), rid, sim_args=sim_args())
    op = Operator(live.session, rid, "op-a")
    try:
        script_start(op, live)
        done = op.idle(90.0, lambda: (t := latest(live.telemetry)) is not None
                       and t.phase in (Phase.COMPLETED, Phase.SAFE_HOLD))
        op.idle(0.2)
    finally:
        op.close()
        live.stop()
    tel = live.telemetry.values()
    last = tel[-1]
    with live.stall_explains():  # a scheduling hold on the way makes any of these a LiveStall
        holds = [e.text for e in live.events.values() if e.kind is m.EventKind.HOLD]
        assert done and last.phase is Phase.COMPLETED, f"ended in {last.phase.value}: {holds}; {live.diagnose()}"
        assert ["idle"] + phases_of(live.events.values()) == expected
        # the telemetry on the way: never held, our operator in control, the climb as the laws intend
        started = [t for t in tel if t.phase is not Phase.IDLE]
        assert all(t.supervisor is SupervisorState.OK for t in started)
        assert all(t.controller == "op-a" for t in started)
        climbing = [t for t in tel if t.phase is Phase.NORMAL_CLIMBING_UP]
        assert len(climbing) > 50  # 50 Hz for seconds
        pitch = sorted(math.degrees(t.pitch_rad) for t in climbing)
        assert 25.0 < pitch[len(pitch) // 2] < 35.0  # on the 30° flight, body along the stairs
        assert last.steps_passed == STAIRS.steps and abs(math.degrees(last.pitch_rad)) < 5.0
        seqs = [t.seq for t in tel]
        assert seqs == sorted(seqs) and len(tel) >= 0.9 * (seqs[-1] - seqs[0] + 1)  # in order, hardly any lost
        truth = live.truth[-1][1]
        assert truth.region == "upper_floor" and truth.steps_passed == STAIRS.steps


# ---------------------------------------------------------------- a client killed while climbing

KILL_CLIENT = r"""
import sys, time, math
from shared.zenoh_config import make_config, open_session
from shared.client import StairpilotClient, HeartbeatPacer
from shared.messages import Direction
port, rid = int(sys.argv[1]), sys.argv[2]
with open_session(make_config(connect_ports=[port])) as s, StairpilotClient(s, rid, "doomed") as c:
    pacer = HeartbeatPacer(0.1)
    def idle(d):
        end = time.monotonic() + d
        while time.monotonic() < end:
            if pacer.due(time.monotonic()):
                c.beat()
            time.sleep(0.005)
    steps = [lambda: c.take_control(), lambda: c.set_stairs(math.radians(30), 0.2, 4),
             lambda: c.arm(Direction.ASCEND), lambda: c.start()]
    for step in steps:
        c.beat()
        r = step()
        print(r.describe(), file=sys.stderr, flush=True)
        if not r.accepted:
            sys.exit(3)
        idle(0.5)
    print("climbing", file=sys.stderr, flush=True)
    idle(3600)
"""


@rerun_on_stall
@pytest.mark.slow
def test_a_killed_client_holds_the_robot_within_the_heartbeat_timeout(child_processes, zenoh_sessions, tmp_path):
    rid, port = "kill", free_port()
    live = start_live(child_processes, zenoh_sessions, port, rid, sim_args=sim_args())
    try:
        killed_client_run(live, child_processes, tmp_path, rid, port)
    finally:
        live.stop()


def killed_client_run(live: Live, child_processes, tmp_path, rid: str, port: int) -> None:
    script = tmp_path / "doomed_client.py"
    script.write_text(KILL_CLIENT)
    client = child_processes([sys.executable, str(script), str(port), rid], name=f"doomed-{rid}",
                             env={"PYTHONPATH": os.getcwd()})
    try:
        client.wait_for_line("climbing", 60.0)
        climbing = wait_until(lambda: latest(live.telemetry).phase in (Phase.NORMAL_CLIMBING_UP, Phase.SAFE_HOLD), 40.0)
        if latest(live.telemetry).phase is not Phase.NORMAL_CLIMBING_UP:
            live.raise_if_stalled("held before normal climbing")
        assert climbing and latest(live.telemetry).phase is Phase.NORMAL_CLIMBING_UP, live.diagnose()
        time.sleep(0.5)
        os.kill(client.pid, signal.SIGKILL)  # no goodbye: its heartbeats just stop
        assert wait_until(lambda: latest(live.telemetry).supervisor is SupervisorState.HOLD, 3.0)
        if latest(live.telemetry).hold_reason is not HoldReason.HEARTBEAT_LOST:
            live.raise_if_stalled("held for another reason than the lost heartbeat")
        held_tel = next(t for t in live.telemetry.values() if t.supervisor is SupervisorState.HOLD)
        before_tel = [t for t in live.telemetry.values() if t.seq < held_tel.seq][-1]
        hold = next(e for e in live.events.values() if e.kind is m.EventKind.HOLD)
        beats = [(t, hb) for t, hb in live.heartbeats.items if hb.operator_id == "doomed"]
        last_arrival, last_beat = beats[-1]
        assert held_tel.hold_reason is HoldReason.HEARTBEAT_LOST and hold.code == HoldReason.HEARTBEAT_LOST.value
        assert before_tel.phase is Phase.NORMAL_CLIMBING_UP and before_tel.supervisor is SupervisorState.OK
        # What is measured, all on this machine's monotonic clock (the client's beat stamps, the
        # agent's tick times): the agent records a beat at its first tick after arrival (≤ 1 period
        # late) and holds at the first tick more than the timeout after that: so the hold comes
        # more than TIMEOUT after the last beat was sent, and at most TIMEOUT + 2 periods + the trip
        # (and scheduling slack) after it. The telemetry (every 4th tick) brackets the hold tick.
        since_sent = hold.stamp_s - last_beat.stamp_s
        since_seen = hold.stamp_s - last_arrival
        print(f"hold {since_sent * 1e3:.1f} ms after the last beat was sent, {since_seen * 1e3:.1f} ms after this "
              f"test saw it; telemetry bracket {before_tel.stamp_s - last_beat.stamp_s:.4f} .. "
              f"{held_tel.stamp_s - last_beat.stamp_s:.4f} s")
        assert TIMEOUT_S < since_sent <= TIMEOUT_S + 2 * DT + 0.005
        assert before_tel.stamp_s < hold.stamp_s <= held_tel.stamp_s
        assert held_tel.stamp_s - last_beat.stamp_s <= TIMEOUT_S + 2 * DT + 4 * DT + 0.005

        # the robot does not move again: every command after the hold stops the tracks, flippers frozen
        held_at = time.monotonic()
        time.sleep(2.0)
        after = [c for t, c in live.actuators.items if c.stamp_s > hold.stamp_s]
        assert len(after) > 100
        assert all(c.track_left_mps == 0.0 and c.track_right_mps == 0.0 for c in after)
        assert len({(c.flipper_front_rad, c.flipper_rear_rad) for c in after}) == 1
        # ground truth: the belts run down (the simulated drive takes ~0.1 s), then it stays put
        after_hold = [tr for t, tr in live.truth if t > held_at]
        at_rest = [tr.travel_m for tr in after_hold[next(i for i, tr in enumerate(after_hold) if tr.belt_speed_mps == 0.0):]]
        settled = [t.distance_m for t in live.telemetry.values() if t.stamp_s > hold.stamp_s + 0.3]
        print(f"after the hold: stopped within {(at_rest[0] - after_hold[0].travel_m) * 1e3:.2f} mm (truth), then "
              f"still within {(max(at_rest) - min(at_rest)) * 1e3:.3f} mm for {len(at_rest) / 50:.1f} s; odometry "
              f"within {(max(settled) - min(settled)) * 1e3:.3f} mm once settled")
        assert abs(at_rest[0] - after_hold[0].travel_m) < 0.003  # < 60 ms at the climbing speed
        assert len(at_rest) > 50 and max(at_rest) - min(at_rest) < 0.0001
        # odometry agrees once its filter has settled (it lags the encoders by ~2 mm at 50 mm/s)
        assert len(settled) > 50 and max(settled) - min(settled) < 0.0005
        # until an operator resets and re-arms: a new operator may take over and reset; still no
        # motion; re-arming on the slope is refused (not level), so it stays stopped
        op = Operator(live.session, rid, "rescuer")
        try:
            assert op.send("take_control").accepted
            reset = op.send("reset")
            assert reset.accepted, reset.describe()
            op.idle(1.0)
            arm = op.send("arm", Direction.ASCEND)
            assert arm.outcome is Outcome.REFUSED and arm.code is RefusalCode.NOT_LEVEL
            op.idle(0.5)
        finally:
            op.close()
        later = [c for t, c in live.actuators.items if c.stamp_s > hold.stamp_s]
        assert all(c.track_left_mps == 0.0 and c.track_right_mps == 0.0 for c in later)
        rest = at_rest[-1]
        assert all(abs(tr.travel_m - rest) < 0.0001 for t, tr in live.truth if t > held_at + 2.0)  # reset, arm refused
    finally:
        client.stop()  # a failed attempt's client must not beat on


# ---------------------------------------------------------------- authority, with a stand-in driver


@rerun_on_stall  # a stand-in frame or an agent tick late by 15 ms holds the climb it starts
def test_an_observer_is_refused_moving_commands_but_its_abort_is_obeyed(agent_with_stand_in):
    live = agent_with_stand_in
    since = live.mark()
    holder, observer = Operator(live.session, live.robot_id, "holder"), Operator(live.session, live.robot_id, "obs")
    try:
        with live.stall_explains(since):
            assert holder.send("take_control").accepted
            if latest(live.telemetry).supervisor is SupervisorState.HOLD:  # left by another test
                assert holder.send("reset").accepted
            assert holder.send("set_stairs", STAIRS.incline, STAIRS.pitch, STAIRS.steps).accepted
            taken = observer.send("take_control")
            assert taken.outcome is Outcome.REFUSED and taken.code is RefusalCode.CONTROL_HELD
            assert "holder" in taken.text
            for name, args in (("arm", (Direction.ASCEND,)), ("set_stairs", (0.5, 0.2, 3))):
                r = observer.send(name, *args)
                assert r.outcome is Outcome.REFUSED and r.code is RefusalCode.NOT_IN_CONTROL, r.describe()
                assert "holder" in r.text  # the reason names who holds control
            assert holder.send("arm", Direction.ASCEND).accepted
            r = observer.send("start")
            assert r.outcome is Outcome.REFUSED and r.code is RefusalCode.NOT_IN_CONTROL
            assert holder.send("start").accepted
            assert holder.idle(1.0, live.moving)  # the tracks are driven
            aborted = observer.send("abort")  # anyone may abort
            assert aborted.accepted, aborted.describe()
            assert holder.idle(1.0, lambda: not live.moving())
            assert holder.idle(1.0, lambda: latest(live.telemetry).hold_reason is HoldReason.ABORT)
            # observers see everything: the observer's own client got the telemetry and the events
            seen = observer.client.events()
            assert any(e.kind is m.EventKind.PHASE and e.phase is Phase.PITCH_UP_ASCEND for e in seen)
            assert any(e.kind is m.EventKind.HOLD and e.code == "abort" for e in seen)
            assert observer.client.latest_telemetry().telemetry.controller == "holder"
    finally:
        holder.close()
        observer.close()


# ---------------------------------------------------------------- malformed input


INFO = re.compile(r"(\d+) undecodable sensor frames.*?(\d+) heartbeats, (\d+) manual setpoints, "
                  r"(\d+) commands refused unread")


@pytest.mark.slow  # waits for the next info event (at most one per 5 s)
def test_malformed_payloads_are_refused_or_dropped_and_counted(agent_with_stand_in):
    live = agent_with_stand_in
    s, rid = live.session, live.robot_id
    seq0 = latest(live.telemetry).seq
    for name in m.COMMANDS:  # garbage on every command key: a refusal Ack each, naming the problem
        replies = list(s.get(keys.operator_command(rid, name, "mallory"), payload=b"\xc1 not msgpack", timeout=2.0))
        acks = [m.decode(r.ok.payload.to_bytes(), m.Ack) for r in replies if r.ok is not None]
        assert len(acks) == 1, name
        assert (acks[0].accepted, acks[0].code, acks[0].request_id) == (False, RefusalCode.MALFORMED, "")
        assert "not msgpack" in acks[0].text
    empty = [m.decode(r.ok.payload.to_bytes(), m.Ack)
             for r in s.get(keys.operator_command(rid, "abort", "mallory"), timeout=2.0)]
    assert empty[0].code is RefusalCode.MALFORMED and "no payload" in empty[0].text
    wrong = m.Start(request_id="w1", operator_id="mallory", session_id="s-mallory", seq=0)
    acks = [m.decode(r.ok.payload.to_bytes(), m.Ack)
            for r in s.get(keys.operator_command(rid, "arm", "mallory"), payload=m.encode(wrong), timeout=2.0)]
    assert acks[0].code is RefusalCode.MALFORMED and acks[0].request_id == "w1"
    for key, n in ((keys.operator_heartbeat(rid, "mallory"), 3), (keys.operator_manual(rid, "mallory"), 2),
                   (keys.sensors(rid), 4)):
        for i in range(n):
            s.put(key, b"\x93garbage" + bytes([i]))
    # dropped and counted: the agent says so in an info event (at most one per 5 s)
    def counted() -> bool:
        for e in live.events.values():
            if e.kind is m.EventKind.INFO and (found := INFO.search(e.text)):
                frames, beats, manual, refused = map(int, found.groups())
                if frames >= 4 and beats >= 3 and manual >= 2 and refused >= len(m.COMMANDS) + 2:
                    return True
        return False

    assert wait_until(counted, 8.0), [e.text for e in live.events.values() if e.kind is m.EventKind.INFO]
    # ... and it keeps running: telemetry flows, a good command is still served
    assert live.agent.running
    assert wait_until(lambda: latest(live.telemetry).seq > seq0 + 50, 3.0)
    op = Operator(s, rid, "after-garbage")
    try:
        assert op.send("abort").accepted
    finally:
        op.close()


def test_the_agent_refuses_bad_arguments_in_one_line(child_processes):
    bad = child_processes(stairpilot_argv("agent", "--robot-id", "no spaces!"), name="bad-id")
    bad.wait_until(lambda: not bad.running, 60.0, "exited")
    assert bad.returncode == 2
    err = bad.stderr_text().strip().splitlines()
    assert len(err) == 1 and "robot id" in err[0] and "allowed" in err[0] and "Traceback" not in err[0]
