"""The robot's own loopback, live: what a process on the robot computer can and cannot do to the
driver and the agent. The insecure set-up of the demo (loopback peers, no TLS): a `stairpilot
sim` and a `stairpilot agent` as children, the test's session the hub, a forger a second peer.

* the simulator obeys only the agent it paired with: unsigned commands, commands signed by
  another key and replays of the agent's own (captured with their signatures) move nothing;
* it stops the tracks within 50 ms of its agent's pairing token going (the agent killed);
* one future-stamped forged sensor frame holds the robot, the flippers stay at the last real
  measurement, and normal frames let the operator reset within a second.
"""

from __future__ import annotations

import math
import os
import signal
import time

import pytest
from live_stall import LiveStall, rerun_on_stall
import zenoh
from agent_live_helpers import Operator, Recorder, latest, start_live, wait_until

from robot_agent.drivers.sim.messages import decode_truth
from shared import keys
from shared import messages as m
from shared.messages import Direction, EventKind, HoldReason, Phase
from shared.proc import free_port
from shared.profiles import load_stairs
from shared.security.hwlink import ActuatorSigner
from shared.wire import encode

pytestmark = [pytest.mark.live, pytest.mark.slow, rerun_on_stall]  # reruns only on a LiveStall (a scheduling stall)

STAIRS = load_stairs("paper-30-200")
FORGED_SEQ = 10**9


def sim_args(seed: int = 0) -> list[str]:
    return ["--stairs", STAIRS.name, "--seed", str(seed), "--noise", "default", "--placement", "ascend"]


def climb(op: Operator, live) -> None:
    for name, *args in (("take_control",), ("set_stairs", STAIRS.incline, STAIRS.pitch, STAIRS.steps),
                        ("arm", Direction.ASCEND), ("start",)):
        result = op.send(name, *args)
        if not result.accepted:
            live.raise_if_stalled(result.describe())
        assert result.accepted, f"{result.describe()}; {live.diagnose()}"
        op.idle(0.2)


class Truths:
    """The simulator's ground truth (50 Hz) with the arrival time of each sample (monotonic s)."""

    def __init__(self, session, robot_id: str) -> None:
        self.items: list[tuple[float, object]] = []
        self.sub = session.declare_subscriber(keys.truth(robot_id), self._on)

    def _on(self, sample) -> None:
        self.items.append((time.monotonic(), decode_truth(sample.payload)))

    def latest(self):
        return self.items[-1][1] if self.items else None


# ---------------------------------------------------------------- forged actuator commands on the loopback


def test_on_the_loopback_only_the_paired_agents_commands_move_the_belt(child_processes, zenoh_sessions):
    port, rid = free_port(), "pair1"
    live = start_live(child_processes, zenoh_sessions, port, rid, sim_args=sim_args())
    truths = Truths(live.session, rid)
    captured: list[tuple[bytes, bytes]] = []  # the agent's own commands, with their signatures
    tap = live.session.declare_subscriber(keys.actuators(rid), lambda s: captured.append(
        (s.payload.to_bytes(), s.attachment.to_bytes() if s.attachment is not None else b"")))
    forger = zenoh_sessions(connect_ports=[port])  # another process on the robot computer
    mine = ActuatorSigner(rid)
    token = forger.liveliness().declare_token(mine.token_key)  # a second agent offering its key: only a candidate
    assert wait_until(lambda: len(captured) > 20 and truths.latest() is not None, 5.0)
    belt0 = truths.latest().belt_travel_m
    drive = encode(m.ActuatorCommand(seq=FORGED_SEQ, stamp_s=0.0, track_left_mps=0.5, track_right_mps=0.5,
                                     flipper_front_rad=1.0, flipper_rear_rad=1.0))
    pub = forger.declare_publisher(keys.actuators(rid))
    t0, k = time.monotonic(), 0
    while time.monotonic() - t0 < 5.0:  # 1 kHz for 5 s, a third each: unsigned, own key, replayed
        k += 1
        if k % 3 == 0:
            pub.put(drive)
        elif k % 3 == 1:
            pub.put(drive, attachment=mine.sign(drive))
        else:
            payload, signature = captured[k % 20]  # a real, signed command of the agent: an old seq
            pub.put(payload, attachment=signature)
        time.sleep(max(0.0, t0 + k * 0.001 - time.monotonic()))
    time.sleep(0.3)
    moved = abs(truths.latest().belt_travel_m - belt0)
    for entity in (pub, token, tap, truths.sub):
        entity.undeclare()
    print(f"\nforged commands: {k} in 5 s; belt moved {moved * 1e3:.3f} mm")
    assert moved < 0.001, moved
    assert live.sim.stop() == 0
    report = live.sim.stderr_text()
    def count(what: str) -> int:
        return int(report.split(f"{what} ")[1].split(",")[0])

    # (a few may overflow the driver's queue: dropped, counted)
    assert count("commands not from the paired agent") >= 0.9 * k, report[-600:]
    assert count("commands unsigned") >= 0.9 * 2 * k / 3  # no signature, or another agent's key
    assert count("commands not newer") >= 0.9 * k / 3  # the agent's own, replayed
    assert "refused actuator command" in report  # said, at most once a second
    live.stop()


# ---------------------------------------------------------------- the agent killed: the driver stops at once


def test_the_driver_stops_the_tracks_within_50_ms_of_its_agents_token_going(child_processes, zenoh_sessions):
    def attempt(i: int) -> None:
        port, rid = free_port(), f"kill{i}"
        live = start_live(child_processes, zenoh_sessions, port, rid, sim_args=sim_args())
        truths = Truths(live.session, rid)
        gone: list[float] = []
        watch = live.session.liveliness().declare_subscriber(
            keys.any_agent_pairing(rid),
            lambda s: gone.append(time.monotonic()) if s.kind == zenoh.SampleKind.DELETE else None, history=True)
        op = Operator(live.session, rid, "op")
        try:
            climb(op, live)
            assert op.idle(3.0, lambda: (t := truths.latest()) is not None and t.belt_speed_mps > 0.04)
            speed = truths.latest().belt_speed_mps
            os.kill(live.agent.pid, signal.SIGKILL)  # the agent we started, by its id: no stop command
            assert wait_until(lambda: bool(gone), 2.0), "the pairing token never went"
            t_gone = gone[0]
            assert wait_until(lambda: truths.items[-1][0] > t_gone + 0.3, 2.0)
        finally:
            op.close()
            watch.undeclare()
        after = [(t, tr.belt_speed_mps) for t, tr in truths.items if t > t_gone]
        slowing = [(t, v) for t, v in after if v < speed - 1e-4]
        assert slowing, after[:10]
        # the belt ramps down at the simulator's 0.5 m/s² from the tick the stop was commanded
        t_stop = min(t - (speed - v) / 0.5 for t, v in slowing)
        print(f"\nstop commanded ≈ {(t_stop - t_gone) * 1e3:.1f} ms after the test saw the pairing token go "
              "(from the belt's 0.5 m/s² ramp in 50 Hz truth: ± a few ms)")
        assert t_stop - t_gone <= 0.05, (t_stop - t_gone, after[:10])
        assert after[-1][1] == 0.0
        live.stop()

    attempt(0)


# ---------------------------------------------------------------- a future-stamped forged sensor frame


def test_a_future_stamped_frame_holds_keeps_the_flippers_and_a_reset_follows_within_a_second(
        child_processes, zenoh_sessions):
    def attempt(i: int) -> None:
        port, rid = free_port(), f"forge{i}"
        live = start_live(child_processes, zenoh_sessions, port, rid, sim_args=sim_args())
        frames = Recorder(m.SensorFrame)
        live.declared.append(live.session.declare_subscriber(keys.sensors(rid), frames.on_sample))
        forger = zenoh_sessions(connect_ports=[port])
        op = Operator(live.session, rid, "op")
        try:
            climb(op, live)
            op.idle(0.8)  # pitch-up ascend: tracks running, flippers on their way
            last = frames.values()[-1]  # (nothing forged yet)
            forged = m.SensorFrame(seq=last.seq + 2, stamp_s=last.stamp_s + 10.0, accel_mps2=(6.0, 0.0, 7.0),
                                   gyro_radps=(0.0, 2.0, 0.0), track_left_m=5.0, track_right_m=5.0,
                                   flipper_front_rad=last.flipper_front_rad + 1.5,
                                   flipper_rear_rad=last.flipper_rear_rad - 1.5)
            t_forged = time.monotonic()
            forger.put(keys.sensors(rid), encode(forged))
            held = op.idle(1.0, lambda: any(e.kind is EventKind.HOLD for e in live.events.values()))
            hold = [e for e in live.events.values() if e.kind is EventKind.HOLD]
            if hold and hold[0].code != HoldReason.UNTRUSTED_SENSOR_STREAM.value:
                live.raise_if_stalled("held for another reason first")
            assert held and hold[0].code == HoldReason.UNTRUSTED_SENSOR_STREAM.value, [e.text for e in hold]
            # normal frames keep coming: the operator resets as soon as the agent lets them
            accepted_at = None
            while time.monotonic() - t_forged < 1.0 and accepted_at is None:
                if op.send("reset").accepted:
                    accepted_at = time.monotonic()
                op.idle(0.03)
            op.idle(0.2)
        finally:
            op.close()
        assert accepted_at is not None, live.diagnose()
        assert accepted_at - t_forged <= 1.0
        # every flipper target from the hold on: within 1° of the newest real measurement before it
        real = [(t, f) for t, f in frames.items if f.stamp_s != forged.stamp_s]  # the driver's frames
        after = [(t, c) for t, c in live.actuators.items if c.stamp_s >= hold[0].stamp_s]
        assert len(after) > 20
        worst = 0.0
        for t, c in after:
            before = [f for tf, f in real if tf <= t]
            meas = before[-1]
            worst = max(worst, abs(c.flipper_front_rad - meas.flipper_front_rad),
                        abs(c.flipper_rear_rad - meas.flipper_rear_rad))
        print(f"\nworst flipper target off the real measurement after the hold: {math.degrees(worst):.3f}°; "
              f"reset accepted {accepted_at - t_forged:.3f} s after the forged frame")
        assert math.degrees(worst) <= 1.0, math.degrees(worst)
        # and none ever went toward the forged angles
        sent = [c for t, c in live.actuators.items if t >= t_forged]
        assert all(abs(c.flipper_front_rad - forged.flipper_front_rad) > 1.0 for c in sent)
        tel = latest(live.telemetry)
        assert tel.phase is Phase.IDLE and tel.supervisor is m.SupervisorState.OK  # reset: disarmed
        live.stop()

    attempt(0)

