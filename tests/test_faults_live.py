"""Faults that must never strand the robot, live: real processes on loopback, every time bound
asserted from stamps on one clock (this machine's monotonic clock, which the agent, the client
library and this test all read). Issue 12, "Live fault tests"."""

from __future__ import annotations

import argparse
import json
import os
import signal
import threading
import time
from typing import Any

import pytest
import zenoh
from agent_live_helpers import Live, Operator, latest, script_start, sim_args, start_live
from live_stall import rerun_on_stall, scheduling_holds_in_text, stall_explains

from robot_agent.mission.faults import AgentStall
from robot_agent.mission.live import run_live
from robot_agent.mission.lockstep import MissionConfig
from robot_agent.node.watchdog import CHECK_PERIOD_S, TIMEOUT_S as WATCHDOG_S
from shared import keys
from shared import messages as m
from shared.messages import Direction, HoldReason, Phase, SupervisorState
from shared.client import StairpilotClient
from shared.proc import free_port, stairpilot_argv
from shared.profiles import load_robot, load_stairs, profiles_root
from shared.zenoh_config import SESSION_LEASE_MS, make_config, open_session

pytestmark = [pytest.mark.live]
ROBOT = load_robot("kenaf")
STAIRS = load_stairs("paper-30-200")
SAFE_WITHIN_S = 0.2  # the issue: safe outputs at the driver within 200 ms of a stalled tick
TIMEOUT_S = ROBOT.supervisor.heartbeat_timeout
TELEMETRY_HZ = 50.0  # robot_agent.node.agent_node.TELEMETRY_RATE_HZ


def mission_args(port: int) -> argparse.Namespace:
    return argparse.Namespace(robot_id=None, zenoh_config=None, zenoh_port=port, rerun="off", robot="kenaf",
                              stairs=STAIRS.name, ros2=False, mcap=None)


# ---------------------------------------------------------------- agent stalls: the watchdog


@rerun_on_stall
@pytest.mark.parametrize("stall_s", [0.3, 0.6])
def test_an_agent_stall_gets_safe_outputs_to_the_driver_within_200_ms_and_latches(stall_s):
    """``mission --live --inject agent_stall@T:S``: the agent's loop sleeps S s (SIGUSR1), its
    watchdog thread runs on. Both times on this process's clock: the signal going out, and the
    arrival of the first actuator command with both tracks stopped (this process is a peer on
    the same loopback as the driver)."""
    cfg = MissionConfig(ROBOT, STAIRS, Direction.ASCEND, timeout_s=6.0, faults=(AgentStall(2.0, stall_s),),
                        hold_linger_s=0.5)
    r = run_live(mission_args(free_port()), cfg)
    (stall,) = r.injected
    print(f"stall {stall_s} s: safe command at the driver {stall['safe_after_ms']} ms after the signal; "
          f"holds {r.holds}; pauses {r.pauses}")
    with stall_explains(lambda: [h["text"] for h in r.holds if "watchdog" not in h["text"]]
                        + scheduling_holds_in_text(" ".join(f"paused: {p['reason']}" for p in r.pauses))):
        assert stall["kind"] == "agent_stall" and stall["safe_after_ms"] is not None
        # the watchdog's own bound (timeout + one check) is below the issue's, and the test holds to both
        assert stall["safe_after_ms"] <= (WATCHDOG_S + CHECK_PERIOD_S) * 1000.0 + 20.0
        assert stall["safe_after_ms"] <= SAFE_WITHIN_S * 1000.0
        assert r.outcome == "aborted" and [h["reason"] for h in r.holds] == ["loop_overrun"], r.reason
        hold = r.holds[0]
        assert "watchdog" in hold["text"] and hold["phase"] == "pitch_up_ascend"
        # latched when the loop came back: about the stall after the signal, not before it
        assert stall["t_s"] + stall_s - 0.05 <= hold["t_s"] <= stall["t_s"] + stall_s + 0.25


# ---------------------------------------------------------------- a stopped or killed agent: the driver


def climbing(live: Live, op: Operator) -> None:
    """Started as the scripted operator does, until the robot climbs (belts at speed)."""
    script_start(op, live)
    moving = op.idle(20.0, lambda: (t := latest(live.telemetry)) is not None and t.phase is Phase.NORMAL_CLIMBING_UP
                     or t.supervisor is SupervisorState.HOLD)
    if latest(live.telemetry).phase is not Phase.NORMAL_CLIMBING_UP:
        live.raise_if_stalled("held before normal climbing")
    assert moving and latest(live.telemetry).phase is Phase.NORMAL_CLIMBING_UP, live.diagnose()
    op.idle(0.5)


def belt_travel_at(truth: list[tuple[float, Any]], t: float) -> float:
    """The truth's belt travel (m) at ``t`` on this process's clock, between the samples around it."""
    before = [(at, tr) for at, tr in truth if at <= t][-1]
    after = next((at, tr) for at, tr in truth if at > t)
    w = (t - before[0]) / (after[0] - before[0])
    return before[1].belt_travel_m + w * (after[1].belt_travel_m - before[1].belt_travel_m)


@rerun_on_stall
def test_a_stopped_agent_process_lets_the_belts_travel_at_most_10_mm_then_holds(child_processes, zenoh_sessions):
    """SIGSTOP: the agent's watchdog stops with it; the driver's own command timeout (the profile's)
    stops the tracks. SIGCONT: the loop finds its tick far too late and holds, latched."""
    live = start_live(child_processes, zenoh_sessions, free_port(), "sigstop", sim_args=sim_args())
    op = Operator(live.session, live.robot_id, "operator")
    try:
        with live.stall_explains():
            climbing(live, op)
            speed = live.truth[-1][1].belt_speed_mps
            assert speed > 0.04, f"the belts run at {speed} m/s"
            stopped_at = time.monotonic()
            os.kill(live.agent.pid, signal.SIGSTOP)
            try:
                op.idle(1.0)
                travel = live.truth[-1][1].belt_travel_m - belt_travel_at(live.truth, stopped_at)
                first_slower = next(at for at, tr in live.truth if at > stopped_at and tr.belt_speed_mps < speed - 0.002)
                still = live.truth[-1][1].belt_speed_mps
            finally:
                os.kill(live.agent.pid, signal.SIGCONT)
            timeout_s = ROBOT.supervisor.driver_command_timeout
            print(f"SIGSTOP at {speed * 1e3:.0f} mm/s: the belts began stopping {(first_slower - stopped_at) * 1e3:.0f} ms "
                  f"after it (driver timeout {timeout_s:g} s) and travelled {travel * 1e3:.1f} mm in all")
            assert still == 0.0
            assert first_slower - stopped_at <= timeout_s + 0.03  # the timeout, one truth period, the delivery
            assert travel <= 0.010
        # SIGCONT: the stall is the fault under test, so its hold is no LiveStall here. The loop's
        # tick comes 1 s late (loop_overrun) and the frames zenoh kept meanwhile were sampled 1 s
        # before they arrived (sensor_stale, the worse of the two when both show in one tick)
        held = op.idle(3.0, lambda: latest(live.telemetry).supervisor is SupervisorState.HOLD)
        assert held, live.diagnose()
        hold = next(e for e in live.events.values() if e.kind is m.EventKind.HOLD)
        assert hold.code in (HoldReason.LOOP_OVERRUN.value, HoldReason.SENSOR_STALE.value), hold.text
        assert hold.stamp_s > stopped_at + 1.0
        op.idle(0.5)
        assert not live.moving(), "a hold latches: no motion after the stall"
    finally:
        op.close()
        live.stop()


@rerun_on_stall
def test_a_killed_agent_has_the_tracks_begin_stopping_within_50_ms_of_its_token_going(child_processes, zenoh_sessions):
    """SIGKILL: no last command; the driver watches the agent's pairing token (liveliness). Both on
    this process's clock: the token's DELETE arriving here and the first truth sample with the belts
    slower than they ran (truth at 50 Hz: one sample every 20 ms)."""
    live = start_live(child_processes, zenoh_sessions, free_port(), "sigkill", sim_args=sim_args())
    gone: list[float] = []
    seen: list[Any] = []

    def on_token(sample: zenoh.Sample) -> None:
        seen.append((str(sample.key_expr), sample.kind))
        if sample.kind == zenoh.SampleKind.DELETE:
            gone.append(time.monotonic())

    token = live.session.liveliness().declare_subscriber(keys.any_agent_pairing(live.robot_id), on_token,
                                                         history=True)
    op = Operator(live.session, live.robot_id, "operator")
    try:
        with live.stall_explains():
            climbing(live, op)
            speed = live.truth[-1][1].belt_speed_mps
            killed_at = time.monotonic()
            os.kill(live.agent.pid, signal.SIGKILL)
            assert op.idle(2.0, lambda: bool(gone)), f"the agent's pairing token did not go: {seen}; {live.agent.returncode}"
            op.idle(0.5)
            lost = gone[0]
            first_slower = next(at for at, tr in live.truth if at > killed_at and tr.belt_speed_mps < speed - 0.002)
            print(f"SIGKILL: token gone {(lost - killed_at) * 1e3:.1f} ms after it, the belts slower "
                  f"{(first_slower - lost) * 1e3:.1f} ms after the token went")
            assert first_slower - lost <= 0.050
            assert live.truth[-1][1].belt_speed_mps == 0.0
    finally:
        token.undeclare()
        op.close()
        live.stop()


# ---------------------------------------------------------------- the operator's side: heartbeats, floods

DT = 1.0 / ROBOT.supervisor.control_rate
SLACK_S = 0.005  # the transit and the agent's scheduling, on a busy machine


def armed_and_moving(live: Live, op: Operator) -> None:
    """Taken control, stairs set, armed and started (the stand-in driver: a level robot at rest)."""
    script_start(op, live)
    op.idle(0.3)


def heartbeat_hold(live: Live, operator: str, since: float) -> tuple[Any, Any]:
    """(the first hold event after ``since`` (agent clock), the operator's last beat before it, as
    seen on the robot's side): a hold for a lost heartbeat, else the test fails."""
    hold = next(e for e in live.events.values() if e.kind is m.EventKind.HOLD and e.stamp_s > since)
    beats = [hb for _t, hb in live.heartbeats.items if hb.operator_id == operator and hb.stamp_s < hold.stamp_s]
    assert hold.code == HoldReason.HEARTBEAT_LOST.value, hold.text
    return hold, beats[-1]


def router_between(child_processes, tmp_path, robot_port: int) -> tuple[Any, int]:
    """A ``stairpilot router`` on a port of its own that connects to the robot's port (loopback)."""
    port = free_port()
    config = tmp_path / "router.json5"
    config.write_text(json.dumps({
        "mode": "router", "listen": {"endpoints": [f"tcp/127.0.0.1:{port}"]},
        "connect": {"endpoints": [f"tcp/127.0.0.1:{robot_port}"]},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": True, "autoconnect": ["router", "peer"]}}}))  # meets the agent
    router = child_processes(stairpilot_argv("router", "--zenoh-config", str(config)), name="router")
    router.wait_for_line("router: ready", 60.0)
    return router, port


@rerun_on_stall
def test_a_network_partition_holds_within_the_heartbeat_timeout_not_at_the_zenoh_lease(
        child_processes, zenoh_sessions, tmp_path):
    """The operator reaches the robot through a router only (a client-mode session); the router
    is stopped (SIGSTOP): both ends alive, the traffic cut, no link closes, so zenoh would notice
    only at its lease. The agent holds at the heartbeat timeout: after the last beat that reached
    the robot, more than the timeout and at most the timeout + 2 ticks later (its stamps)."""
    live = start_live(child_processes, zenoh_sessions, free_port(), "partition")
    router, router_port = router_between(child_processes, tmp_path, live.port)
    remote = open_session(make_config(mode="client", connect_ports=[router_port]))
    op = Operator(remote, live.robot_id, "remote")
    try:
        assert op.idle(10.0, lambda: op.client.latest_telemetry() is not None), "no telemetry through the router"
        with live.stall_explains():
            armed_and_moving(live, op)
            since = latest(live.telemetry).stamp_s
            os.kill(router.pid, signal.SIGSTOP)
            try:
                held = op.idle(3.0, lambda: latest(live.telemetry).supervisor is SupervisorState.HOLD)
            finally:
                os.kill(router.pid, signal.SIGCONT)
            assert held, live.diagnose()
            hold, last = heartbeat_hold(live, "remote", since)
            after = hold.stamp_s - last.stamp_s
            print(f"partition: held {after * 1e3:.1f} ms after the last beat that reached the robot "
                  f"(timeout {TIMEOUT_S:g} s; zenoh's lease: 10 s by default, {SESSION_LEASE_MS / 1000:g} s in our sessions)")
            assert TIMEOUT_S < after <= TIMEOUT_S + 2 * DT + SLACK_S
    finally:
        op.close()
        remote.close()
        live.stop()


@rerun_on_stall
def test_a_profile_with_a_1_s_heartbeat_timeout_holds_after_1_s_and_not_before_and_beats_coming_back_do_not_release(
        child_processes, zenoh_sessions, tmp_path):
    """(d) both bounds of a 1.0 s timeout from the robot profile; (e) then the heartbeats come
    back: the hold stays latched, the tracks stopped, until an operator resets."""
    text = (profiles_root() / "robots" / "kenaf.toml").read_text(encoding="utf-8")
    assert "heartbeat_timeout_s = 0.5" in text
    profile = tmp_path / "kenaf-1s.toml"
    profile.write_text(text.replace("heartbeat_timeout_s = 0.5", "heartbeat_timeout_s = 1.0"), encoding="utf-8")
    live = start_live(child_processes, zenoh_sessions, free_port(), "slowbeat", agent_args=("--robot", str(profile)))
    op = Operator(live.session, live.robot_id, "operator")
    try:
        with live.stall_explains():
            armed_and_moving(live, op)
            since = latest(live.telemetry).stamp_s
            op.beating = False  # the console goes quiet
            held = op.idle(3.0, lambda: latest(live.telemetry).supervisor is SupervisorState.HOLD)
            assert held, live.diagnose()
            hold, last = heartbeat_hold(live, "operator", since)
            after = hold.stamp_s - last.stamp_s
            before = [t for t in live.telemetry.values() if last.stamp_s < t.stamp_s < hold.stamp_s]
            print(f"1.0 s timeout: held {after * 1e3:.1f} ms after the last beat; {len(before)} telemetry "
                  f"samples between, all OK: {all(t.supervisor is SupervisorState.OK for t in before)}")
            assert 1.0 < after <= 1.0 + 2 * DT + SLACK_S
            assert len(before) >= 45 and all(t.supervisor is SupervisorState.OK for t in before)  # not before
        # (e) the console comes back: beats again for 1.5 s; the hold stays
        op.beating = True
        back = time.monotonic()
        op.idle(1.5)
        later = [t for at, t in live.telemetry.items if at > back + 0.2]
        assert len(later) > 50
        assert all(t.supervisor is SupervisorState.HOLD and t.phase is Phase.SAFE_HOLD
                   and t.hold_reason is HoldReason.HEARTBEAT_LOST for t in later)
        assert not live.moving() and all(
            c.track_left_mps == 0.0 and c.track_right_mps == 0.0 for at, c in live.actuators.items if at > back)
    finally:
        op.close()
        live.stop()


@rerun_on_stall
def test_a_command_flood_keeps_telemetry_at_90_percent_every_second_and_an_abort_acts_within_10_ms(
        child_processes, zenoh_sessions):
    """Another client sends commands back to back (each waits for its Ack: the client library's
    top rate) for 10 s; the holder's abort goes out in the middle. Telemetry counted per second by
    the agent's stamps; the abort from its call here to the agent's hold event (one clock)."""
    live = start_live(child_processes, zenoh_sessions, free_port(), "flood")
    op = Operator(live.session, live.robot_id, "operator")
    flooder = StairpilotClient(zenoh_sessions(connect_ports=[live.port]), live.robot_id, "flooder").open()
    sent: list[float] = []
    stop = threading.Event()

    def flood() -> None:
        while not stop.is_set():
            flooder.start()  # refused (not in control): a full round trip through the agent's tick
            sent.append(time.monotonic())

    try:
        with live.stall_explains():
            armed_and_moving(live, op)
            first = latest(live.telemetry).stamp_s
            thread = threading.Thread(target=flood, daemon=True)
            thread.start()
            op.idle(5.0)
            called = time.monotonic()
            aborted = op.send("abort")
            op.idle(5.0)
            stop.set()
            thread.join(2.0)
            assert aborted.accepted, aborted.describe()
            hold = next(e for e in live.events.values() if e.kind is m.EventKind.HOLD and e.stamp_s > first)
            stamps = [t.stamp_s for t in live.telemetry.values() if first <= t.stamp_s < first + 10.0]
            per_second = [sum(1 for s in stamps if first + k <= s < first + k + 1) for k in range(10)]
            rate = len(sent) / (sent[-1] - sent[0])
            print(f"flood: {len(sent)} commands at {rate:.0f}/s; telemetry per second {per_second} (nominal "
                  f"{TELEMETRY_HZ:g}); abort held {(hold.stamp_s - called) * 1e3:.2f} ms after its call")
            assert rate > 100, "the flood is a flood"
            assert min(per_second) >= 0.9 * TELEMETRY_HZ
            assert hold.code == HoldReason.ABORT.value and 0.0 < hold.stamp_s - called <= 0.010
    finally:
        stop.set()
        flooder.close()
        op.close()
        live.stop()
