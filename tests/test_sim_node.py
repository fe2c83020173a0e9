"""The simulator driver node (`stairpilot sim`): its pure core by ticks, then the real node
as a child process on loopback zenoh (multicast off, a port of each test's own)."""

from __future__ import annotations

import math
import statistics
import subprocess
import threading
import time

import msgspec
import pytest

from robot_agent.drivers.sim.messages import SimStatus, decode_status, decode_truth, encode_status
from robot_agent.drivers.gate import (
    CommandGate,
    CommandLimits,
    check_command,
)
from live_stall import rerun_on_stall, stall_explains
from robot_agent.drivers.pairing import AgentPairing
from shared import keys
from shared.security.hwlink import ActuatorSigner
from shared.messages import ActuatorCommand, WireError
from shared.proc import stairpilot_argv
from shared.profiles import load_robot
from shared.wire import encode

# The node's pure core is tested by ticks (never rerun). The live node runs in real time on a
# shared 2-core VM, where CPU steal stalls a process for 20-800 ms now and then: a live test
# that fails while the node reported missed deadlines, or while this test's own loop was not
# scheduled, raises live_stall.LiveStall and is rerun for that only.

KENAF = load_robot("kenaf")
LIMITS = CommandLimits.of(KENAF)  # ±0.8 m/s; flippers −120° .. 170°
FOLDED = KENAF.controller.folded_start


def command(left: float = 0.0, right: float | None = None, front: float = 0.0, rear: float = 0.0,
            seq: int = 1) -> ActuatorCommand:
    return ActuatorCommand(seq=seq, stamp_s=0.0, track_left_mps=left,
                           track_right_mps=left if right is None else right,
                           flipper_front_rad=front, flipper_rear_rad=rear)


def raw(cmd: ActuatorCommand) -> bytes:
    """msgpack without shared.wire's checks: how a buggy agent could send a NaN."""
    return msgspec.msgpack.encode(cmd)


def paired_gate(robot_id: str = "r1") -> tuple[CommandGate, ActuatorSigner]:
    """A gate paired with a fresh agent key (its token seen live), and that key."""
    signer = ActuatorSigner(robot_id)
    gate = CommandGate(LIMITS, timeout_ticks=100, pairing=AgentPairing(robot_id))
    assert "paired with" in gate.token(signer.token_key, True)
    return gate, signer


class FakeAgent:
    """What the agent does towards its driver: a pairing token, and signed actuator commands."""

    def __init__(self, session, robot_id: str) -> None:
        self.signer = ActuatorSigner(robot_id)
        self.token = session.liveliness().declare_token(self.signer.token_key)
        self.pub = session.declare_publisher(keys.actuators(robot_id))

    def put(self, payload: bytes) -> None:
        self.pub.put(payload, attachment=self.signer.sign(payload))


# ---------------------------------------------------------------- command judging


def test_commands_within_the_profile_limits_are_accepted_up_to_the_limit_itself():
    assert LIMITS.max_track_mps == pytest.approx(0.8)
    for cmd in (command(0.8, -0.8), command(0.05, front=math.radians(170), rear=math.radians(-120))):
        assert check_command(raw(cmd), LIMITS) == cmd


@pytest.mark.parametrize(
    ("cmd", "words"),
    [
        (command(float("nan")), ["track_left_mps", "finite"]),
        (command(0.1, front=float("inf")), ["flipper_front_rad", "finite"]),
        (command(0.81), ["track_left_mps", "out of range", "±0.8 m/s"]),
        (command(0.1, right=-1.5), ["track_right_mps", "out of range"]),
        (command(0.1, front=math.radians(171)), ["flipper_front_rad", "out of range", "-120° to 170°"]),
        (command(0.1, rear=math.radians(-121)), ["flipper_rear_rad", "out of range"]),
    ],
)
def test_non_finite_and_out_of_range_commands_are_refused_naming_the_field(cmd, words):
    reason = check_command(raw(cmd), LIMITS)
    assert isinstance(reason, str)
    for word in words:
        assert word in reason


@pytest.mark.parametrize("payload", [b"", b"\x00garbage", b"\xc1", raw(command())[:-3], encode(command())[:5]])
def test_garbage_payloads_are_refused_with_one_line(payload):
    reason = check_command(payload, LIMITS)
    assert isinstance(reason, str) and "ActuatorCommand" in reason and "\n" not in reason


# ---------------------------------------------------------------- the motor watchdog, by ticks


def test_before_any_command_the_motors_are_stopped_and_the_flippers_held_where_measured():
    gate, _signer = paired_gate()
    out = gate.command_for(1, 0.005, (FOLDED, FOLDED - 0.1))
    assert gate.stopped(1)
    assert (out.track_left_mps, out.track_right_mps) == (0.0, 0.0)
    assert (out.flipper_front_rad, out.flipper_rear_rad) == (FOLDED, FOLDED - 0.1)


def test_the_newest_valid_command_drives_until_the_timeout_then_tracks_stop_and_flippers_hold():
    gate, signer = paired_gate()

    def offer(payload: bytes, tick: int) -> str | None:
        return gate.offer(payload, tick, signer.sign(payload))

    drive = command(0.1, front=0.5, rear=0.4)
    assert offer(raw(drive), tick=10) is None
    assert offer(raw(command(float("nan"), seq=2)), tick=11) is not None  # refused: the drive stays
    assert gate.command_for(109, 0.0, (0.3, 0.2)) == drive  # 99 ticks after: still fresh
    stop = gate.command_for(110, 0.55, (0.3, 0.2))  # 100 ticks (0.5 s at 200 Hz) without a command
    assert gate.stopped(110)
    assert (stop.track_left_mps, stop.track_right_mps) == (0.0, 0.0)
    # held where the joints were when the timeout began, not where they drift to later
    assert (stop.flipper_front_rad, stop.flipper_rear_rad) == (0.3, 0.2)
    later = gate.command_for(300, 1.5, (0.1, 0.0))
    assert (later.flipper_front_rad, later.flipper_rear_rad) == (0.3, 0.2)
    resumed = command(0.2, front=0.0, rear=0.0, seq=3)
    assert offer(raw(resumed), tick=301) is None
    assert gate.command_for(302, 0.0, (0.1, 0.0)) == resumed
    assert (gate.valid, gate.refused) == (2, 1)
    assert "finite" in gate.last_refusal


# ---------------------------------------------------------------- obeying only the paired agent, by ticks


def test_only_commands_the_paired_agent_signed_count():
    gate, signer = paired_gate()
    drive = encode(command(0.1, seq=5))
    assert "not signed" in gate.offer(drive, 1, None)  # no attachment
    assert "not signed" in gate.offer(drive, 1, b"\x00" * 64)  # a made-up signature
    other = ActuatorSigner("r1")  # another agent, unpaired: its own key signs nothing for this driver
    assert "not signed" in gate.offer(drive, 1, other.sign(drive))
    assert "not signed" in gate.offer(drive, 1, ActuatorSigner("r2").sign(drive))  # nor r2's for r1
    assert gate.stopped(2) and gate.unpaired == 4
    assert gate.offer(drive, 2, signer.sign(drive)) is None and not gate.stopped(3)


def test_a_replayed_or_older_command_of_the_paired_agent_does_nothing():
    gate, signer = paired_gate()
    first, older = encode(command(0.1, seq=7)), encode(command(0.3, seq=6))
    assert gate.offer(first, 1, signer.sign(first)) is None
    assert "not above 7" in gate.offer(first, 2, signer.sign(first))  # the very same, again
    assert "not above 7" in gate.offer(older, 2, signer.sign(older))
    assert gate.command_for(3, 0.0, (0.0, 0.0)).track_left_mps == 0.1


def test_the_first_agent_to_appear_is_the_one_obeyed_and_its_going_stops_the_motors():
    gate, first = paired_gate()
    second = ActuatorSigner("r1")
    assert gate.token(second.token_key, True) == ""  # a later agent is only a candidate
    drive = encode(command(0.2, seq=1))
    assert gate.offer(drive, 1, second.sign(drive)) is not None
    assert gate.offer(drive, 1, first.sign(drive)) is None
    assert gate.command_for(2, 0.0, (0.4, 0.3)).track_left_mps == 0.2
    note = gate.token(first.token_key, False)  # the paired agent's token goes (killed)
    assert "gone" in note and "paired with agent " + second.key_id[:12] in note
    assert gate.stopped(3)  # at once, not after the command timeout
    stop = gate.command_for(3, 0.0, (0.4, 0.3))
    assert (stop.track_left_mps, stop.flipper_front_rad, stop.flipper_rear_rad) == (0.0, 0.4, 0.3)
    assert gate.offer(drive, 4, first.sign(drive)) is not None  # the old agent's commands no longer count
    assert gate.offer(drive, 4, second.sign(drive)) is None  # the next one's, from a fresh seq, do
    assert gate.pairing.lost == 1


def test_tokens_of_another_robot_or_not_a_key_id_are_ignored():
    gate = CommandGate(LIMITS, timeout_ticks=100, pairing=AgentPairing("r1"))
    assert gate.token(ActuatorSigner("r2").token_key, True) == ""
    assert gate.token("stairpilot/r1/hw/agent/nothex", True) == ""
    assert gate.token("stairpilot/r1/hw/agent/*", True) == ""
    assert gate.pairing.key_id is None


def test_sim_status_round_trips_and_refuses_what_is_not_one():
    status = SimStatus(robot_id="r1", seq=3, sim_time_s=1.5, wall_time_s=1.5, frames_published=300,
                       commands_valid=2, commands_refused=1, commands_dropped=0, motors_stopped=True,
                       missed_deadlines=0, skipped_ticks=0, tick_p50_s=1e-4, tick_p99_s=4e-4,
                       tick_max_s=1e-3, late_p99_s=2e-4, cpu_s=0.1, last_refusal="bad")
    assert decode_status(encode_status(status)) == status
    with pytest.raises(WireError):
        decode_status(b"\x00garbage")
    with pytest.raises(WireError):
        decode_status(encode_status(msgspec.structs.replace(status, cpu_s=float("nan"))))
    with pytest.raises(WireError):
        decode_status(msgspec.msgpack.encode({**msgspec.structs.asdict(status), "extra": 1}))


# ---------------------------------------------------------------- bad input at the CLI


def _bad_inputs(tmp_path, port: int) -> list[tuple[list[str], str]]:
    bad_stairs = tmp_path / "steep.toml"
    bad_stairs.write_text('name = "steep"\nincline_deg = 95.0\npitch_mm = 200.0\nsteps = 4\nwidth_mm = 900.0\n'
                          'riser = "vertical"\ntread_friction = 0.74\nnosing_friction = 1.5\n')
    bad_config = tmp_path / "zenoh.json5"
    bad_config.write_text("{ mode: 'peer', conect: {} }")
    p = ["--zenoh-port", str(port)]
    return [
        (["--stairs", str(bad_stairs), *p], "incline"),
        (["--stairs", "no-such-stairs", *p], "no-such-stairs"),
        (["--robot", "no-such-robot", "--stairs", "paper-30-200", *p], "no-such-robot"),
        (["--stairs", "paper-30-200", "--robot-id", "bad id!", *p], "robot id"),
        (["--stairs", "paper-30-200", "--zenoh-config", str(bad_config)], "zenoh config"),
        (["--stairs", "paper-30-200", "--noise", "loud", *p], "--noise"),
        (["--stairs", "paper-30-200", "--rerun", "sideways", *p], "--rerun"),
        (["--stairs", "paper-30-200", "--heading-error", "95", *p], "--heading-error"),
        (["--stairs", "paper-30-200", "--duration", "-1", *p], "--duration"),
        (["--stairs", "paper-30-200", "--rerun", f"save={tmp_path}/no/such/dir/a.rrd", *p], "cannot write"),
    ]


def _one_error_line(stderr: str, word: str) -> None:
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("stairpilot sim: error:") and word in lines[0], lines
    assert "Traceback" not in stderr


def test_a_bad_stair_profile_exits_2_with_one_clear_line_and_no_traceback(tmp_path, zenoh_port):
    args, word = _bad_inputs(tmp_path, zenoh_port)[0]
    r = subprocess.run(stairpilot_argv("sim", *args), capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    _one_error_line(r.stderr, word)
    assert "95" in r.stderr  # names the value


def test_bad_profiles_ids_configs_and_flags_exit_2_with_one_clear_line(tmp_path, zenoh_port, capsys):
    from shared.cli import main as cli_main

    for args, word in _bad_inputs(tmp_path, zenoh_port):
        assert cli_main(["sim", *args]) == 2, args
        _one_error_line(capsys.readouterr().err, word)


# ---------------------------------------------------------------- the live node


class Collector:
    """Sensor frames (arrival time, seq), newest truth and status, from zenoh callbacks."""

    def __init__(self, session, robot_id: str) -> None:
        self.frames: list[tuple[float, int]] = []
        self.truth = None
        self.status: SimStatus | None = None
        self._lock = threading.Lock()
        self._subs = [
            session.declare_subscriber(keys.sensors(robot_id), self._on_frame),
            session.declare_subscriber(keys.truth(robot_id), self._on_truth),
            session.declare_subscriber(keys.sim_status(robot_id), self._on_status),
        ]

    def _on_frame(self, sample) -> None:  # zenoh thread: record only
        now = time.monotonic()
        seq = msgspec.msgpack.decode(sample.payload.to_bytes())["seq"]
        with self._lock:
            self.frames.append((now, seq))

    def _on_truth(self, sample) -> None:
        self.truth = decode_truth(sample.payload)

    def _on_status(self, sample) -> None:
        self.status = decode_status(sample.payload)

    def stalls(self, loop_gap_s: float = 0.0, loop_limit_s: float = math.inf) -> list[str]:
        """What shows a stalled machine: deadlines the node says it missed (a tick a whole period
        late) or skipped, or this test's own loop not scheduled for more than ``loop_limit_s``."""
        found = []
        if self.status is not None and (self.status.missed_deadlines or self.status.skipped_ticks):
            found.append(f"the node missed {self.status.missed_deadlines} deadlines and skipped "
                         f"{self.status.skipped_ticks} ticks")
        if loop_gap_s > loop_limit_s:
            found.append(f"this test's loop was not run for {loop_gap_s * 1e3:.0f} ms")
        return found

    def wait(self, predicate, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if predicate():
                return True
            time.sleep(0.02)
        return predicate()


@rerun_on_stall
@pytest.mark.live
def test_a_valid_command_drives_the_robot_silence_stops_the_motors_and_sigterm_exits_0(sim_node):
    child, session = sim_node("--seed", "3", "--noise", "none", robot_id="sim-watchdog")
    seen = Collector(session, "sim-watchdog")
    pub = FakeAgent(session, "sim-watchdog")
    assert seen.wait(lambda: seen.truth is not None, 5.0)
    x0 = seen.truth.x_m
    speed, drive_s = 0.1, 1.5
    t_end = time.monotonic() + drive_s
    seq, last_put, gap = 0, time.monotonic(), 0.0
    while time.monotonic() < t_end:  # an agent at 50 Hz, flippers kept folded
        seq += 1
        pub.put(encode(command(speed, front=FOLDED, rear=FOLDED, seq=seq)))
        now = time.monotonic()
        gap, last_put = max(gap, now - last_put), now
        time.sleep(0.02)
    # a silence of KENAF.supervisor.driver_command_timeout from this loop (not scheduled) stops the motors mid-drive
    with stall_explains(lambda: seen.stalls(gap, loop_limit_s=KENAF.supervisor.driver_command_timeout / 2)):
        assert seen.truth.belt_speed_mps == pytest.approx(speed, rel=0.05)
        assert seen.wait(lambda: seen.truth.belt_speed_mps == 0.0, 2.0)  # 0.2 s silence + 0.2 s ramp down
        assert seen.wait(lambda: seen.status is not None and seen.status.motors_stopped, 2.0)
        moved = seen.truth.x_m - x0
        # 1.5 s at 0.1 m/s (0.15 m), then the last command runs KENAF.supervisor.driver_command_timeout more before the
        # watchdog stops it (0.05 m); the 0.2 s ramps at 0.5 m/s² take and give back 0.01 m: ≈ 0.20 m
        assert moved == pytest.approx(speed * (drive_s + KENAF.supervisor.driver_command_timeout), rel=0.15)
    assert seen.status.commands_valid == seq and seen.status.commands_refused == 0
    assert child.running
    assert child.stop() == 0  # SIGTERM: a clean exit, with its summary line
    assert "stopped at t =" in child.stderr_text() and "Traceback" not in child.stderr_text()


@pytest.mark.live
def test_a_failure_the_simulator_judges_is_published_on_its_failure_key(sim_node):
    """Spinning in place turns the heading past the profile's 20° limit: a direction_error,
    which reaches a subscriber as a typed GroundTruthFailure (nobody reads the node's log)."""
    from robot_agent.mission.live import FailureWatch

    child, session = sim_node("--seed", "1", "--noise", "none", robot_id="sim-fails")
    watch = FailureWatch()
    sub = session.declare_subscriber(keys.sim_failures("sim-fails"), watch.on_sample)
    pub = FakeAgent(session, "sim-fails")
    seen = Collector(session, "sim-fails")
    assert seen.wait(lambda: seen.truth is not None, 5.0)
    deadline = time.monotonic() + 5.0
    seq = 0
    while not watch() and time.monotonic() < deadline:  # an agent at 50 Hz turning left on the spot
        seq += 1
        pub.put(encode(command(-0.2, 0.2, front=FOLDED, rear=FOLDED, seq=seq)))
        time.sleep(0.02)
    found = watch()
    sub.undeclare()
    assert found, child.stderr_text()[-1500:]
    assert found[0].mode == "direction_error" and "heading" in found[0].detail
    assert 0.0 < found[0].t_s < seen.truth.t_s + 1.0 and watch.bad == 0


@rerun_on_stall
@pytest.mark.live
@pytest.mark.slow
def test_acceptance_60_s_real_time_at_200_hz_and_bad_commands_are_refused_and_counted(sim_node):
    """issue "mock robot": the driver node runs for 60 s in real time with a subscriber receiving
    sensor frames at 200 Hz ± 5 %; a bad command is refused and counted, not crashing it."""
    rid = "sim-accept"
    child, session = sim_node("--seed", "1", robot_id=rid)
    seen = Collector(session, rid)
    pub = FakeAgent(session, rid)
    assert seen.wait(lambda: len(seen.frames) > 10 and seen.truth is not None, 5.0)
    run_s, rate_hz = 60.0, KENAF.imu.rate
    bad = {10.0: raw(command(float("nan"))), 12.0: encode(command(5.0)), 14.0: b"\x00garbage"}
    drive_from, drive_to, speed = 20.0, 24.0, 0.05
    start = time.monotonic()
    first = len(seen.frames)
    x_before = x_after = None
    status_after_bad = None
    seq = 0
    while (now := time.monotonic() - start) < run_s:
        for at in [a for a in bad if now >= a]:
            pub.put(bad.pop(at))
        if 17.0 <= now and status_after_bad is None:
            status_after_bad = seen.status
        if drive_from <= now < drive_to:
            if x_before is None:
                x_before = seen.truth.x_m
            seq += 1
            pub.put(encode(command(speed, front=FOLDED, rear=FOLDED, seq=seq)))
        elif now >= drive_to + 1.5 and x_after is None:
            x_after = seen.truth.x_m
        time.sleep(0.02)
    elapsed = time.monotonic() - start
    frames = seen.frames[first:]
    assert child.running, child.stderr_text()[-2000:]

    # rate over the whole minute, and in every whole second of it
    rate = len(frames) / elapsed
    windows = [0] * int(elapsed)
    for t, _ in frames:
        i = int(t - start)
        if 0 <= i < len(windows):
            windows[i] += 1
    intervals = sorted(b[0] - a[0] for a, b in zip(frames, frames[1:]))
    p50, p99 = intervals[len(intervals) // 2], intervals[int(0.99 * len(intervals))]
    seqs = [s for _, s in frames]
    gaps = [b - a for a, b in zip(seqs, seqs[1:])]
    status = seen.status
    print(f"\nreceived {len(frames)} frames in {elapsed:.2f} s = {rate:.2f} Hz; per-second min {min(windows)} "
          f"max {max(windows)}; inter-frame p50 {p50 * 1e3:.2f} ms p99 {p99 * 1e3:.2f} ms max "
          f"{intervals[-1] * 1e3:.2f} ms, stdev {statistics.pstdev(intervals) * 1e3:.2f} ms; largest seq gap "
          f"{max(gaps)}; node: missed {status.missed_deadlines}, skipped {status.skipped_ticks}, tick p50 "
          f"{status.tick_p50_s * 1e3:.2f} ms p99 {status.tick_p99_s * 1e3:.2f} ms, late p99 "
          f"{status.late_p99_s * 1e3:.2f} ms, cpu {100 * status.cpu_s / status.wall_time_s:.1f} %")
    # The acceptance figure is the rate over the minute. These 2-core VMs lose the CPU now and
    # then for hundreds of ms (steal), which empties a second's window whatever the node does;
    # so the windows are held to the same ±5 % in the median and in 90 % of the seconds, not in
    # every one. A stall the node reports (missed deadlines) or that held up this test's receiving
    # thread (frames 10 periods apart) makes a miss here a LiveStall.
    with stall_explains(lambda: seen.stalls(intervals[-1], loop_limit_s=10.0 / rate_hz)):
        assert rate == pytest.approx(rate_hz, rel=0.05)
        in_band = [abs(n - rate_hz) <= 0.05 * rate_hz for n in windows]
        assert abs(statistics.median(windows) - rate_hz) <= 0.05 * rate_hz, windows
        assert sum(in_band) >= 0.9 * len(windows), windows
        assert min(gaps) == 1 and max(gaps) <= 3 and seqs[-1] - seqs[0] + 1 - len(seqs) <= 0.002 * len(seqs)

    # the three bad commands: refused, counted, and the node kept publishing
    assert status_after_bad is not None and status_after_bad.commands_refused == 3
    assert status.commands_refused == 3 and status.commands_valid == seq
    assert sum(windows[15:]) > 0.95 * rate_hz * (len(windows) - 15)
    refusals = [line for line in child.stderr_text().splitlines() if "refused actuator command" in line]
    assert len(refusals) == 3 and "finite" in refusals[0] and "out of range" in refusals[1]

    # a valid command moved the robot: 4 s at 0.05 m/s on the floor and the watchdog's 0.2 s
    assert x_before is not None and x_after is not None
    assert x_after - x_before == pytest.approx(speed * (drive_to - drive_from + KENAF.supervisor.driver_command_timeout), rel=0.15)
