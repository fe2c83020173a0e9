"""``stairpilot demo``: its signal handling and summaries (pure), bad arguments, and the whole
headless demo as a user runs it — an ascent and a descent of paper-30-200 by real sim and
agent processes — leaving no process behind, also when stopped by SIGTERM."""

from __future__ import annotations

import re
import signal
import subprocess
import time
from pathlib import Path
from types import SimpleNamespace

import pytest

from shared.command_result import CommandResult, Outcome
from console.demo.launcher import SETTLE_S, SETTLE_TIMEOUT_S, NotSettled, settle
from console.demo.cli import DemoStopped, Narrator, SignalGate
from shared.messages import Event, EventKind, HoldReason, Phase, SupervisorState
from live_stall import rerun_on_stall, scheduling_holds_in_text, stall_explains
from shared.proc import free_port, stairpilot_argv
from shared.zenoh_config import make_config, open_session

# The whole demo runs real-time processes on a shared 2-core VM: CPU steal stalls them for
# 20-800 ms now and then and the agent rightly holds the robot, which ends that mission. Its
# narration prints the hold ("hold: safe hold: sensor_stale ..."); a failure that follows one
# is a live_stall.LiveStall, and those two tests are rerun for that only. The rest: never.
STARTED = re.compile(r"started (?P<name>\S+) \(pid (?P<pid>\d+)\)")


# ---------------------------------------------------------------- pure parts


def test_a_signal_inside_a_deferred_block_is_raised_when_the_block_ends():
    gate = SignalGate()
    reached_end_of_block = False
    with pytest.raises(DemoStopped) as stopped:
        with gate.deferred():
            gate._handler(signal.SIGTERM, None)  # as if SIGTERM arrived while a child was being started
            reached_end_of_block = True
    assert reached_end_of_block
    assert stopped.value.signum == signal.SIGTERM


def test_a_signal_outside_deferred_blocks_raises_at_once_and_a_second_is_ignored():
    gate = SignalGate()
    with pytest.raises(DemoStopped):
        gate._handler(signal.SIGINT, None)
    gate._handler(signal.SIGTERM, None)  # already stopping: no second unwind
    assert gate.signum == signal.SIGINT


def test_signals_during_cleanup_are_ignored():
    gate = SignalGate()
    gate.cleaning = True
    gate._handler(signal.SIGTERM, None)
    with gate.deferred():
        pass
    assert gate.signum is None


class FakeClient:
    robot_id = "fake"

    def __init__(self, events) -> None:
        self.pending = list(events)
        self.beats = 0

    def events(self):
        out, self.pending = self.pending, []
        return out

    def beat(self) -> None:
        self.beats += 1


def test_the_narrator_prints_phase_changes_holds_and_refusals_and_passes_everything_on():
    def ev(seq, kind, phase, text, t):
        return Event(robot_id="fake", seq=seq, stamp_s=t, kind=kind, phase=phase, text=text)

    events = [ev(1, EventKind.CONTROL, Phase.IDLE, "'operator' holds control", 100.2),
              ev(2, EventKind.PHASE, Phase.ARMED, "idle → armed", 100.5),
              ev(3, EventKind.HOLD, Phase.PITCH_UP_ASCEND, "safe hold: abort (operator abort)", 112.3),
              ev(4, EventKind.REFUSAL, Phase.SAFE_HOLD, "start refused: not armed", 113.0)]
    client = FakeClient(events)
    lines: list[str] = []
    narrated = Narrator(client, "ascend", lines.append, t0_s=100.0)
    assert narrated.events() == events  # the drive still sees every event
    assert lines == ["ascend: t+  0.5 s → armed: idle → armed",
                     "ascend: t+ 12.3 s hold: safe hold: abort (operator abort)",
                     "ascend: t+ 13.0 s refusal: start refused: not armed"]
    narrated.beat()  # everything else goes to the client
    assert client.beats == 1 and narrated.robot_id == "fake"


class FakeClock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t

    def sleep(self, dt: float) -> None:
        self.t += dt


class RestingRobot:
    """Telemetry as a just-started robot sends it: in ``phase`` (held while SAFE_HOLD) until a reset,
    after which it is idle, unless ``holds_again``. Fresh telemetry every call, on the fake clock."""

    robot_id = "fake"

    def __init__(self, clock: FakeClock, phase: Phase = Phase.IDLE, holds_again: bool = False,
                 fresh: bool = True) -> None:
        self.clock, self.phase, self.holds_again, self.fresh = clock, phase, holds_again, fresh
        self.sent: list[str] = []

    def latest_telemetry(self):
        held = self.phase is Phase.SAFE_HOLD
        tel = SimpleNamespace(phase=self.phase, supervisor=SupervisorState.HOLD if held else SupervisorState.OK,
                              hold_reason=HoldReason.SENSOR_STALE if held else HoldReason.NONE)
        return SimpleNamespace(telemetry=tel, received_s=self.clock.t if self.fresh else -100.0)

    def beat(self) -> None:
        self.sent.append("beat")

    def _ok(self, name: str) -> CommandResult:
        self.sent.append(name)
        return CommandResult(name, "r", Outcome.ACCEPTED)

    def take_control(self):
        return self._ok("take_control")

    def reset(self):
        if not self.holds_again:
            self.phase = Phase.IDLE
        return self._ok("reset")

    def release_control(self):
        return self._ok("release_control")


def test_a_robot_at_rest_is_left_alone_for_the_settle_time():
    clock = FakeClock()
    robot = RestingRobot(clock)
    assert settle(robot, print, clock=clock, sleep=clock.sleep) == 0
    assert robot.sent == []
    assert SETTLE_S <= clock.t < SETTLE_S + 0.1


def test_a_robot_that_came_up_holding_is_reset_once_like_an_operator_would():
    clock = FakeClock()
    robot = RestingRobot(clock, phase=Phase.SAFE_HOLD)
    lines: list[str] = []
    assert settle(robot, lines.append, clock=clock, sleep=clock.sleep) == 1
    assert [c for c in robot.sent if c != "beat"] == ["take_control", "reset", "release_control"]
    assert robot.sent[0] == "beat"  # a heartbeat before taking control
    assert "sensor_stale" in lines[0]


def test_a_robot_that_keeps_holding_or_never_reports_is_not_settled():
    clock = FakeClock()
    with pytest.raises(NotSettled, match="3 resets"):
        settle(RestingRobot(clock, phase=Phase.SAFE_HOLD, holds_again=True), print, clock=clock, sleep=clock.sleep)
    clock = FakeClock()
    with pytest.raises(NotSettled, match="fresh telemetry"):
        settle(RestingRobot(clock, fresh=False), print, clock=clock, sleep=clock.sleep)
    assert clock.t == pytest.approx(SETTLE_TIMEOUT_S, abs=0.1)


# ---------------------------------------------------------------- bad arguments: nothing is started


@pytest.mark.parametrize("argv, says", [
    (["--seed", "-3"], "--seed must be a whole number ≥ 0, got '-3'"),
    (["--stairs", "nope"], "no stair profile named 'nope'"),
    (["--robot", "nope"], "no robot profile named 'nope'"),
    (["--zenoh-port", "99999"], "--zenoh-port: zenoh port '99999' is not allowed; use an integer 1-65535"),
    (["--rerun", "serve=1"], "--rerun 'serve=1' is not allowed"),
])
def test_bad_arguments_exit_2_with_one_line(argv, says):
    out = subprocess.run(stairpilot_argv("demo", "--headless", *argv), capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1, out.stderr
    assert says in lines[0]
    assert "started" not in out.stderr


def test_a_taken_rendezvous_port_is_refused_in_one_line_before_anything_starts(tmp_path):
    port = free_port()
    other_hub = open_session(make_config(listen_port=port))  # another demo holds the port
    try:
        out = subprocess.run(stairpilot_argv("demo", "--headless", "--zenoh-port", str(port)),
                             capture_output=True, text=True, timeout=60, cwd=tmp_path)
    finally:
        other_hub.close()
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1, out.stderr
    assert f"zenoh rendezvous port {port} on 127.0.0.1 is taken" in lines[0]
    assert "--zenoh-port" in lines[0] and not STARTED.search(out.stderr)  # no child was started


def test_the_demo_holds_the_default_rendezvous_port_unless_told_otherwise():
    from console.demo import cli as demo_cli
    from shared.zenoh_config import DEFAULT_PORT, resolve_port
    import argparse

    p = argparse.ArgumentParser()
    demo_cli.add_arguments(p)
    assert resolve_port(p.parse_args([]).zenoh_port, env={}) == DEFAULT_PORT == 7448
    assert resolve_port(p.parse_args([]).zenoh_port, env={"STAIRPILOT_ZENOH_PORT": "7600"}) == 7600
    assert resolve_port(p.parse_args(["--zenoh-port", "7601"]).zenoh_port, env={"STAIRPILOT_ZENOH_PORT": "7600"}) == 7601


def test_the_console_status_line_names_the_zenoh_port_and_the_rerun_web_viewer():
    from console.demo.cli import status_line

    assert status_line(7448) == "zenoh 127.0.0.1:7448"
    url = "http://127.0.0.1:9090/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A9876%2Fproxy"
    line = status_line(7448, url, "rerun+http://127.0.0.1:9876/proxy")
    assert line == f"zenoh 127.0.0.1:7448  │  rerun web viewer {url}" and len(line) < 118  # one line at 120 columns
    assert status_line(7448, "", "rerun+http://127.0.0.1:9876/proxy").endswith("│  rerun rerun+http://127.0.0.1:9876/proxy")


def test_each_child_streams_to_the_demos_server_in_one_recording():
    from console.demo.cli import child_rerun_args
    from shared.rerun_target import parse_rerun

    url = "rerun+http://127.0.0.1:9876/proxy"
    assert child_rerun_args(parse_rerun("off"), "", "rid", "agent") == []
    assert child_rerun_args(parse_rerun("serve"), url, "rid", "agent") == \
        ["--rerun", f"connect={url}", "--recording-id", "rid"]
    assert child_rerun_args(parse_rerun("serve,save=out/run.rrd"), url, "rid", "sim-ascend") == \
        ["--rerun", f"connect={url},save=out/run.sim-ascend.rrd", "--recording-id", "rid"]
    assert child_rerun_args(parse_rerun("save=run.rrd"), "", "rid", "agent-descend") == \
        ["--rerun", "save=run.agent-descend.rrd", "--recording-id", "rid"]
    assert child_rerun_args(parse_rerun("connect=9000"), "", "rid", "agent")[1] == \
        "connect=rerun+http://127.0.0.1:9000/proxy"
    assert child_rerun_args(parse_rerun("spawn"), "", "rid", "agent")[1] == f"connect={url}"  # the demo's viewer


# ---------------------------------------------------------------- the whole demo


def gone(pid: int) -> bool:
    """No such process, or a zombie (this container does not reap orphans: a zombie runs nothing)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except (FileNotFoundError, ProcessLookupError):
        return True
    return stat.rsplit(")", 1)[1].split()[0] in ("Z", "X")


def started_pids(stderr: str) -> dict[str, int]:
    return {m["name"]: int(m["pid"]) for m in STARTED.finditer(stderr)}


def wait_gone(pids, timeout_s: float = 10.0) -> list[int]:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        left = [p for p in pids if not gone(p)]
        if not left:
            return []
        time.sleep(0.1)
    return left


@rerun_on_stall
@pytest.mark.slow
@pytest.mark.live
def test_headless_demo_climbs_up_and_down_and_leaves_no_process(tmp_path):
    # a port of the test's own: never the default one a user's demo may hold
    out = subprocess.run(stairpilot_argv("demo", "--headless", "--stairs", "paper-30-200",
                                         "--zenoh-port", str(free_port())),
                         capture_output=True, text=True, timeout=600, cwd=tmp_path)
    pids = started_pids(out.stderr)
    assert pids and wait_gone(pids.values(), 2.0) == [], out.stderr  # the demo waited for them before it exited
    with stall_explains(lambda: scheduling_holds_in_text(out.stdout)):
        check_both_missions(out, pids)


def without_automatic_pauses(phases: list[str]) -> list[str]:
    """The phase sequence less the supervisor's short pauses (a sensor gap on a busy machine: paused,
    then the same phase again by itself, docs/safety.md); a pause that does not go back stays."""
    out: list[str] = []
    for p in phases:
        if out and out[-1] == "paused" and len(out) >= 2 and out[-2] == p:
            out.pop()  # paused → the phase it paused: as if it never paused
        else:
            out.append(p)
    return out


def check_both_missions(out: subprocess.CompletedProcess, pids: dict[str, int]) -> None:
    assert out.returncode == 0, out.stdout + out.stderr
    # the ascent's sim and agent, then the descent's: four processes, each reported with its PID
    assert set(pids) == {"sim-ascend", "agent-ascend", "sim-descend", "agent-descend"}, out.stderr
    assert "demo: both missions completed (ascend completed, descend completed)" in out.stdout
    # a summary per mission (robot_agent.mission.cli.format_result): the outcome and the figures
    assert "kenaf ascend on paper-30-200" in out.stdout and "kenaf descend on paper-30-200" in out.stdout
    assert out.stdout.count("COMPLETED: ") == 2, out.stdout
    # phase changes were printed as they happened, in the paper's order for each direction
    phases = re.findall(r"^(ascend|descend): t\+\s*[\d.]+ s → (\w+)", out.stdout, re.M)
    up = without_automatic_pauses([p for d, p in phases if d == "ascend"])
    down = without_automatic_pauses([p for d, p in phases if d == "descend"])
    assert up == ["armed", "pitch_up_ascend", "normal_climbing_up", "pitch_down_ascend", "completed"], out.stdout
    assert down == ["armed", "descend_ready", "pitch_up_descend", "normal_climbing_down", "pitch_down_descend",
                    "completed"], out.stdout
    # the simulator's truth reached the summaries: a mitigated landing stays far below the 2.3 g of an
    # unmitigated one (docs/simulator.md)
    peaks = [float(g) for g in re.findall(r"peak acceleration ([\d.]+) g", out.stdout)]
    assert len(peaks) == 2 and all(0.0 < g < 2.0 for g in peaks), out.stdout


@rerun_on_stall
@pytest.mark.slow
@pytest.mark.live
def test_sigterm_stops_the_demo_and_every_process_it_started(tmp_path):
    err_path = tmp_path / "demo.stderr"
    with open(err_path, "w") as err, open(tmp_path / "demo.stdout", "w") as out:
        demo = subprocess.Popen(stairpilot_argv("demo", "--headless", "--zenoh-port", str(free_port())),
                                stdout=out, stderr=err, cwd=tmp_path)
    try:
        deadline = time.monotonic() + 120
        # wait until the climb is under way: both children started, the robot has left "armed"
        stdout = tmp_path / "demo.stdout"
        with stall_explains(lambda: scheduling_holds_in_text(stdout.read_text())):  # held before the climb
            while "→ pitch_up_ascend" not in stdout.read_text():
                assert demo.poll() is None, err_path.read_text()
                assert time.monotonic() < deadline, err_path.read_text()
                time.sleep(0.1)
        demo.send_signal(signal.SIGTERM)
        status = demo.wait(30)
    finally:
        if demo.poll() is None:
            demo.kill()
            demo.wait()
    stderr = err_path.read_text()
    pids = list(started_pids(stderr).values())
    assert len(pids) == 2, stderr
    assert wait_gone(pids, 2.0) == [], stderr
    assert status == 128 + signal.SIGTERM
    assert "stopped by SIGTERM" in stderr
    assert "ascend: STOPPED" in (tmp_path / "demo.stdout").read_text()
