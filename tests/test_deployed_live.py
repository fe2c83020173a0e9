"""Issue 11's acceptance, live, as deployed (tests/deployed_helpers.py: a TLS router with the
access control `keys init` writes, robots r1 and r2 each a sim + agent pair, operators alice and
bob and observer obs as clients of the router), all on loopback.

"Changes nothing" is shown beside a control that does change something, over the same links.
Times compared across processes are this machine's monotonic clock (the agent's ``t`` and the
client's heartbeat stamps are both ``time.monotonic()``).
"""

from __future__ import annotations

import math
import re
import time

import pytest
from live_stall import LiveStall, rerun_on_stall
from deployed_helpers import Beater, deploy, events_of, fresh, settle, telemetry, wait_until

from shared import keys
from shared import messages as m
from shared.client import Outcome
from shared.messages import Direction, EventKind, HoldReason, Phase, RefusalCode
from shared.profiles import load_robot, load_stairs
from shared.wire import decode, encode

pytestmark = [pytest.mark.live, pytest.mark.slow, rerun_on_stall]  # reruns only on a LiveStall (a scheduling stall)

ROBOT = load_robot("kenaf")
STAIRS = load_stairs("paper-30-200")
TIMEOUT_S = ROBOT.supervisor.heartbeat_timeout  # 0.5 s
TICK_S = 1.0 / ROBOT.supervisor.control_rate  # 5 ms
# beyond the timeout + 2 ticks the agent may be late by: the beat's trip through the router
# (~1 ms) and a tick started late on these shared 2-core machines
SLACK_S = 0.06
R1, R2 = "r1", "r2"


@pytest.fixture(scope="module")
def net(tmp_path_factory):
    deployed = deploy(tmp_path_factory.mktemp("deployed"), (R1, R2))
    yield deployed
    deployed.stop()


def stairs_set(client) -> None:
    r = client.set_stairs(STAIRS.incline, STAIRS.pitch, STAIRS.steps)
    assert r.accepted, r.describe()


# ---------------------------------------------------------------- identity: alice cannot act as bob


def test_alice_cannot_act_as_bob(net):
    alice, bob = net.client("alice", R1), net.client("bob", R1)
    settle(alice)
    beats = Beater(bob)
    beats.start()
    assert bob.take_control().accepted
    assert wait_until(lambda: telemetry(alice).controller == "bob", 2.0)
    seen: list[m.Event] = []
    events_of(alice, seen)

    # commands in bob's name: on bob's key, the router lets nothing of alice's through (no reply);
    # on her own key with bob's name in the body, the agent refuses it
    s = net.session("alice")
    forged = m.ReleaseControl(request_id="forged-1", operator_id="bob", session_id=bob.session_id, seq=10**6)
    assert [r for r in s.get(bob.command_key("release_control"), payload=encode(forged), timeout=1.0)] == []
    mine = alice.send(forged)
    assert mine.outcome is Outcome.REFUSED and mine.code is RefusalCode.IDENTITY_MISMATCH, mine.describe()
    taken = alice.take_control()  # in her own name: the ordinary rule, bob holds it
    assert taken.outcome is Outcome.REFUSED and taken.code is RefusalCode.CONTROL_HELD
    assert telemetry(alice).controller == "bob"

    # bob's authority times out on schedule while alice floods bob-named beats, both ways
    hb_bob = bob.beat()
    on_bob_key = s.declare_publisher(keys.operator_heartbeat(R1, "bob"))
    on_her_key = s.declare_publisher(keys.operator_heartbeat(R1, "alice"))
    last = beats.halt()
    t_end = time.monotonic() + 1.5
    n = 0
    while time.monotonic() < t_end:  # 200 Hz of forgeries, each with a seq bob never used
        n += 1
        forged_beat = m.Heartbeat(operator_id="bob", session_id=bob.session_id, seq=hb_bob.seq + 1000 + n,
                                  stamp_s=time.monotonic())
        on_bob_key.put(encode(forged_beat))
        on_her_key.put(encode(forged_beat))
        time.sleep(0.005)
    on_bob_key.undeclare()
    on_her_key.undeclare()
    lost = [e for e in events_of(alice, seen) if e.kind is EventKind.CONTROL and "'bob' lost control" in e.text]
    assert lost, [e.text for e in seen]
    # on the agent's clock, from the arrival of bob's last beat it took: the timeout and at most 2 ticks
    age = float(re.search(r"heartbeat (\d+\.\d+) s old", lost[0].text).group(1))
    assert TIMEOUT_S <= age <= TIMEOUT_S + 2 * TICK_S + 1e-3, lost[0].text
    # and from when bob sent it: that plus the trip through the router and a late tick on a busy machine;
    # a forged beat taken would have kept bob in control for the whole 1.5 s of the flood
    after = lost[0].stamp_s - last.stamp_s
    print(f"\nbob lost control: heartbeat {age:.3f} s old at the agent, {after:.3f} s after he sent it")
    assert TIMEOUT_S < after <= TIMEOUT_S + 2 * TICK_S + SLACK_S, after
    assert telemetry(alice).controller == ""
    assert alice.take_control().accepted and alice.release_control().accepted  # the control: alice's own name works


# ---------------------------------------------------------------- an observer watches and may only stop


def test_an_observer_sees_telemetry_and_events_and_may_only_abort_and_pause(net):
    obs, bob = net.client("obs", R2), net.client("bob", R2)
    settle(net.client("alice", R2))
    assert wait_until(lambda: fresh(obs), 5.0)  # telemetry through the router
    seen: list[m.Event] = []
    beats = Beater(bob)
    beats.start()
    try:
        assert bob.take_control().accepted
        assert wait_until(lambda: any(e.kind is EventKind.CONTROL and "'bob'" in e.text
                                      for e in events_of(obs, seen)), 2.0)  # events too
        assert wait_until(lambda: telemetry(obs).controller == "bob", 1.0)  # (telemetry comes every 4th tick)
        # every moving or controlling command of an observer: no reply at all (the access control)
        refused = [obs.take_control(), obs.start(), obs.resume(), obs.reset(),
                   obs.set_stairs(STAIRS.incline, STAIRS.pitch, STAIRS.steps), obs.manual_override(True),
                   obs.arm(Direction.ASCEND), obs.release_control()]
        assert all(r.outcome in (Outcome.NO_REPLY, Outcome.REFUSED) for r in refused), [r.describe() for r in refused]
        for _ in range(20):
            obs.drive(deadman=True, speed_mps=0.2)  # manual setpoints: never delivered
        tel = telemetry(obs)
        assert (tel.controller, tel.phase, tel.manual) == ("bob", Phase.IDLE, False), tel

        # the control: bob starts a climb; the observer pauses it, then aborts
        stairs_set(bob)
        assert bob.arm(Direction.ASCEND).accepted and bob.start().accepted
        assert wait_until(lambda: telemetry(obs).phase is Phase.PITCH_UP_ASCEND, 2.0)
        paused = obs.pause()
        assert paused.accepted, paused.describe()
        assert wait_until(lambda: telemetry(obs).phase is Phase.PAUSED, 1.0)
        aborted = obs.abort()
        assert aborted.accepted, aborted.describe()
        assert wait_until(lambda: telemetry(obs).hold_reason is HoldReason.ABORT, 1.0)
        assert telemetry(obs).controller == "bob"  # the observer took nothing
    finally:
        beats.halt()


# ---------------------------------------------------------------- replays


def test_replayed_heartbeats_keep_no_one_in_control_and_a_replayed_command_is_refused(net):
    alice = net.client("alice", R1)
    watch: list[m.Event] = []
    settle(alice)
    beats = Beater(alice)
    beats.start()
    assert alice.take_control().accepted
    stairs_set(alice)
    armed = alice.arm(Direction.ASCEND)
    assert armed.accepted
    assert wait_until(lambda: telemetry(alice).phase is Phase.ARMED, 1.0)
    events_of(alice, watch)

    # a captured command, sent again as it was (the same bytes on the same key): refused, nothing changes
    before = telemetry(alice)
    s = net.session("alice")
    again = [decode(r.ok.payload, m.Ack) for r in s.get(alice.command_key("arm"), payload=armed.payload, timeout=1.0)
             if r.ok is not None]
    assert [(a.accepted, a.code) for a in again] == [(False, RefusalCode.REPLAYED)], again
    time.sleep(0.1)
    after = telemetry(alice)
    assert (after.phase, after.armed, after.controller) == (before.phase, before.armed, before.controller)

    # 30 replays of the last genuine heartbeat: they refresh nothing, the robot holds on schedule
    last = beats.halt()
    captured = encode(last)
    pub = s.declare_publisher(keys.operator_heartbeat(R1, "alice"))
    for _ in range(30):
        pub.put(captured)
        time.sleep(0.02)  # 0.6 s of replays, past the timeout
    pub.undeclare()
    assert wait_until(lambda: telemetry(alice).hold_reason is HoldReason.HEARTBEAT_LOST, 1.0)
    held = [e for e in events_of(alice, watch) if e.kind is EventKind.HOLD and e.code == "heartbeat_lost"]
    assert held, [e.text for e in watch]
    # the agent's own figure, at the tick it held: the age of the newest beat it took
    (lost,) = [e for e in watch if e.kind is EventKind.CONTROL and "'alice' lost control" in e.text]
    assert lost.stamp_s == held[0].stamp_s
    age = float(re.search(r"heartbeat (\d+\.\d+) s old", lost.text).group(1))
    assert TIMEOUT_S <= age <= TIMEOUT_S + 2 * TICK_S + 1e-3, lost.text
    after = held[0].stamp_s - last.stamp_s
    print(f"\nheartbeat_lost after 30 replays: beat {age:.3f} s old at the agent, {after:.3f} s after it was sent")
    assert TIMEOUT_S < after <= TIMEOUT_S + 2 * TICK_S + SLACK_S, after
    settle(alice)


# ---------------------------------------------------------------- the hardware boundary


def test_nothing_from_the_network_moves_the_belt_or_reaches_the_agent_as_a_frame(net):
    alice = net.client("alice", R1)
    settle(alice)
    local = net.local(R1)  # on the robot computer: reads the simulator's truth (it never leaves the robot)
    truths: list = []
    from robot_agent.drivers.sim.messages import decode_truth

    sub = local.declare_subscriber(keys.truth(R1), lambda smp: truths.append(decode_truth(smp.payload)))
    assert wait_until(lambda: len(truths) > 5, 5.0)
    belt0 = truths[-1].belt_travel_m
    s = net.session("alice")  # a credentialed console
    forged_cmd = encode(m.ActuatorCommand(seq=10**9, stamp_s=0.0, track_left_mps=0.5, track_right_mps=0.5,
                                          flipper_front_rad=1.0, flipper_rear_rad=1.0))
    reasons: set[HoldReason] = set()
    t0 = time.monotonic()
    k = 0
    while time.monotonic() - t0 < 5.0:  # 1 kHz of both, for 5 s
        k += 1
        s.put(keys.actuators(R1), forged_cmd, attachment=bytes(64))
        frame = m.SensorFrame(seq=10**9 + k, stamp_s=time.monotonic() + 30.0, accel_mps2=(5.0, 0.0, 8.0),
                              gyro_radps=(0.0, 1.0, 0.0), track_left_m=9.0, track_right_m=9.0,
                              flipper_front_rad=1.5, flipper_rear_rad=1.5)
        s.put(keys.sensors(R1), encode(frame))
        time.sleep(max(0.0, t0 + k * 0.001 - time.monotonic()))
        if k % 100 == 0:  # had a frame reached the agent it would hold (untrusted_sensor_stream)
            reasons.add(telemetry(alice).hold_reason)
    time.sleep(0.2)
    moved = abs(truths[-1].belt_travel_m - belt0)
    sub.undeclare()
    print(f"\n{k} forged actuator commands and frames from alice's console: belt moved {moved * 1e3:.3f} mm")
    assert moved < 0.001, moved
    tel = telemetry(alice)
    reasons.add(tel.hold_reason)
    # (a loaded machine may stall the robot's loops into a sensor_stale hold: not what is tested here)
    assert HoldReason.UNTRUSTED_SENSOR_STREAM not in reasons, reasons
    assert not [e for e in alice.events() if e.code == HoldReason.UNTRUSTED_SENSOR_STREAM.value]
    assert abs(math.degrees(tel.pitch_rad)) < 5.0  # the forged 30° pitch never reached the estimate
    assert "refused actuator command" not in net.sims[R1].stderr_text()  # not even offered to the gate
    assert "sensor frame refused" not in net.agents[R1].stderr_text()  # nor reached the agent


# ---------------------------------------------------------------- the deployment: two robots, one router


def test_two_robots_ascend_behind_one_router_with_one_operator_and_a_monitor(tmp_path):

    from robot_agent.mission.live import drive
    from robot_agent.mission.lockstep import MissionConfig, default_script
    from shared.proc import stairpilot_argv

    def attempt(i: int) -> None:
        net = deploy(tmp_path / f"attempt{i}", (R1, R2), seeds={R1: 1, R2: 2})
        try:
            config = str(net.directory / "alice.json5")
            out = subprocess_run(stairpilot_argv("discover", "--ids", "--zenoh-config", config))
            assert sorted(out.split()) == [R1, R2], out  # exactly both, through the router
            states = subprocess_run(stairpilot_argv("discover", "--zenoh-config", config))
            # each with its state, read through the router's access control (a granted robot's snapshot)
            assert sorted(line.split()[0] for line in states.splitlines()) == [R1, R2], states
            assert "idle" in states and "state unknown" not in states, states
            events = net.directory.parent / "monitor-events.jsonl"
            monitor = net._start(stairpilot_argv("monitor", "--zenoh-config", str(net.directory / "obs.json5"),
                                                 "--events", str(events)), "monitor")
            assert wait_until(lambda: all(r in open_text(monitor.stdout_path) for r in (R1, R2)), 20.0, 0.1), \
                monitor.stderr_text()  # its status lines name both robots
            clients = {r: net.client("alice", r) for r in (R1, R2)}
            for c in clients.values():  # a robot may come up in safe hold (its first frames late): reset it
                settle(c)
                c.events()
            results: dict[str, object] = {}

            def run(robot: str) -> None:
                cfg = MissionConfig(ROBOT, STAIRS, Direction.ASCEND, timeout_s=120.0,
                                    script=default_script(STAIRS, Direction.ASCEND, "alice"))
                results[robot] = drive(clients[robot], cfg)

            import threading

            threads = [threading.Thread(target=run, args=(r,)) for r in (R1, R2)]
            for t in threads:
                t.start()
            for t in threads:
                t.join(180.0)
            monitor.stop()
            for robot, result in results.items():
                if result.outcome != "completed":  # type: ignore[attr-defined]
                    held = [e.code for e in result.events if e.kind is EventKind.HOLD]  # type: ignore[attr-defined]
                    if set(held) & {"sensor_stale", "loop_overrun"}:
                        raise LiveStall(f"{robot}: {result.reason}")  # type: ignore[attr-defined]
                assert result.outcome == "completed", f"{robot}: {result.reason}; {net.diagnose()}"  # type: ignore[attr-defined]
                phases = [p["phase"] for p in result.phases]  # type: ignore[attr-defined]
                assert phases[-1] == "completed" and "normal_climbing_up" in phases
            lines = [decode_json_line(line) for line in events.read_text().splitlines() if line.strip()]
            done = {e.robot_id for e in lines if e.kind is EventKind.PHASE and e.phase is Phase.COMPLETED}
            assert done == {R1, R2}  # the monitor, through the router as an observer, saw both complete
        finally:
            net.stop()

    attempt(0)


def subprocess_run(argv: list[str]) -> str:
    import subprocess

    r = subprocess.run(argv, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    return r.stdout


def open_text(path) -> str:
    try:
        return open(path).read()
    except OSError:
        return ""


def decode_json_line(line: str) -> m.Event:
    from shared.wire import decode_json

    return decode_json(line, m.Event)



# ---------------------------------------------------------------- the abort's latency as deployed


def test_bench_latency_through_the_tls_router(capsys):
    import json

    from shared.cli import main as cli_main

    assert cli_main(["bench", "latency", "--via-router", "--aborts", "30", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["via_router"] is True and result["timed"] == 30 and result["failed"] == 0, result["failures"]
    # the figure for the README is a quiet machine's p99 over 200 aborts; here only that it works and is fast
    assert result["abort_to_actuator"]["p50_ms"] < 5.0, result
