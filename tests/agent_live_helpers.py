"""Helpers of the agent's live tests (not a test module): processes on a port of their own,
an operator whose heartbeats come from the test's own loop, and recorders of what flowed."""

from __future__ import annotations

import functools
import math
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import zenoh

from live_stall import SCHEDULING_HOLDS, LiveStall, scheduling_holds, stall_explains
from shared import keys
from shared import messages as m
from shared.client import HeartbeatPacer, StairpilotClient
from shared.discovery import wait_for_queryable
from shared.proc import ChildProcess, realtime_prefix, stairpilot_argv
from shared.profiles import load_robot, load_stairs
from shared.wire import WireError, decode

ROBOT = load_robot("kenaf")
STAIRS = load_stairs("paper-30-200")
SEED = 0


READY_TIMEOUT_S = 90.0  # imports take seconds on a loaded 2-core machine
LOOP_S = 0.005  # the test operator's loop period


@dataclass
class Recorder:
    """Every message of one type seen on a key, with the local arrival time (s, monotonic)."""

    type_: Any
    items: list[tuple[float, Any]] = field(default_factory=list)
    bad: int = 0

    def on_sample(self, sample: zenoh.Sample) -> None:  # zenoh thread: decode, append
        now = time.monotonic()
        try:
            self.items.append((now, decode(sample.payload, self.type_)))
        except WireError:
            self.bad += 1

    def values(self) -> list[Any]:
        return [v for _t, v in list(self.items)]


@dataclass
class Live:
    port: int
    robot_id: str
    session: zenoh.Session
    agent: ChildProcess
    sim: ChildProcess | None = None
    driver: ChildProcess | None = None  # the stand-in driver, when there is no simulator
    telemetry: Recorder = field(default_factory=lambda: Recorder(m.Telemetry))
    events: Recorder = field(default_factory=lambda: Recorder(m.Event))
    actuators: Recorder = field(default_factory=lambda: Recorder(m.ActuatorCommand))
    heartbeats: Recorder = field(default_factory=lambda: Recorder(m.Heartbeat))
    truth: list[tuple[float, Any]] = field(default_factory=list)  # (arrival s, sim Truth)
    declared: list[Any] = field(default_factory=list)

    def record(self) -> None:
        s, rid = self.session, self.robot_id
        for rec, key in ((self.telemetry, keys.telemetry(rid)), (self.events, keys.events(rid)),
                         (self.actuators, keys.actuators(rid)),
                         (self.heartbeats, keys.any_operator_heartbeat(rid))):
            self.declared.append(s.declare_subscriber(key, rec.on_sample))
        self.declared.append(s.declare_subscriber(keys.truth(rid), self._on_truth))

    def _on_truth(self, sample: zenoh.Sample) -> None:
        from robot_agent.drivers.sim.messages import decode_truth

        self.truth.append((time.monotonic(), decode_truth(sample.payload)))

    def diagnose(self) -> str:
        """For a failure message: the holds the agent announced and the children's last lines."""
        holds = [f"{e.stamp_s:.3f} {e.text}" for e in self.events.values() if e.kind is m.EventKind.HOLD]
        tails = [f"{c.name}: " + " | ".join(c.stderr_text().strip().splitlines()[-3:])
                 for c in (self.agent, self.sim, self.driver) if c is not None]
        return "; ".join([f"holds: {holds}", *tails])

    def mark(self) -> int:
        """Where the events stand now: for :meth:`stalls` since then (a module's agent lives on)."""
        return len(self.events.items)

    def stalls(self, since: int = 0) -> list[str]:
        """The agent's scheduling holds (sensor_stale, loop_overrun) since ``mark()``."""
        return scheduling_holds(v for _t, v in self.events.items[since:])

    def raise_if_stalled(self, why: str, since: int = 0) -> None:
        """LiveStall if the agent held for a scheduling reason since ``since``: ``why`` and what showed."""
        if self.stalls(since):
            raise LiveStall(f"{why}: {self.diagnose()}")

    def stall_explains(self, since: int = 0):
        """A failure inside is a LiveStall if the agent held for a scheduling reason since ``since``."""
        return stall_explains(lambda: self.stalls(since))

    def moving(self) -> bool:
        """The newest actuator command drives the tracks."""
        cmd = latest(self.actuators)
        return cmd is not None and (cmd.track_left_mps != 0.0 or cmd.track_right_mps != 0.0)

    def stop(self) -> None:
        """Undeclare the recorders and stop the children (the fixture would, later)."""
        self.close()
        for child in (self.agent, self.sim, self.driver):
            if child is not None:
                child.stop()

    def close(self) -> None:
        for d in self.declared:
            d.undeclare()


def start_live(start_child: Callable[..., ChildProcess], open_session: Callable[..., zenoh.Session], port: int,
               robot_id: str, *, sim_args: list[str] | None = None, agent_args: tuple[str, ...] = ()) -> Live:
    """Agent (and, given ``sim_args``, the simulator) as children on ``port``; the test's session
    listens on it. Without a simulator a stand-in driver in this process sends level frames."""
    session = open_session(listen_port=port)
    flags = ["--zenoh-port", str(port), "--robot-id", robot_id]
    sim = start_child(realtime_prefix() + stairpilot_argv("sim", *flags, *sim_args), name=f"sim-{robot_id}") \
        if sim_args is not None else None
    agent = start_child(realtime_prefix() + stairpilot_argv("agent", *flags, *agent_args), name=f"agent-{robot_id}")
    for child in (c for c in (sim, agent) if c is not None):
        child.wait_for_line(r"ready", READY_TIMEOUT_S)
    # any operator's name: the agent serves cmd/*/* (a querier's declaration sends nothing)
    assert wait_for_queryable(session, keys.operator_command(robot_id, "abort", "helper"), 10.0)
    live = Live(port, robot_id, session, agent, sim)
    if sim is None:  # a level robot at rest that follows its flipper targets (robot_agent.bench.latency)
        live.driver = start_child(realtime_prefix() + [sys.executable, "-m", "robot_agent.bench.latency", "standin", str(port),
                                        robot_id], name=f"standin-{robot_id}")
        live.driver.wait_for_line("stand-in ready", READY_TIMEOUT_S)
    live.record()
    fresh = wait_until(lambda: (t := latest(live.telemetry)) is not None and t.link_age_s < 0.05, 10.0)
    assert fresh, f"the agent's telemetry shows no fresh sensor frames: {latest(live.telemetry)}"
    # the level calibration averages the last LEVEL_WINDOW_S of frames before it lets an arm through:
    # wait (on the agent's own stamps) until that much has arrived
    from robot_agent.estimation.estimator import LEVEL_WINDOW_S

    first = latest(live.telemetry).stamp_s
    settled = wait_until(lambda: latest(live.telemetry).stamp_s - first >= LEVEL_WINDOW_S + 0.1, 10.0)
    assert settled, "the agent's telemetry stopped"
    t = latest(live.telemetry)
    if t.phase is m.Phase.SAFE_HOLD and t.hold_reason.value in SCHEDULING_HOLDS:
        raise LiveStall(f"the agent held {t.hold_reason.value} while starting, before the test began "
                        "(frames or ticks late on a busy machine)")
    return live


def sim_args(seed: int = SEED) -> list[str]:
    """The simulator's flags for the paper's 30° flight, as the lockstep runner would set it up."""
    from robot_agent.mission.lockstep import initial_heading_error

    heading = initial_heading_error(seed, "default")  # as the lockstep runner draws it
    return ["--stairs", STAIRS.name, "--seed", str(seed), "--noise", "default", "--placement", "ascend",
            "--heading-error", repr(math.degrees(heading))]


def script_start(op: Operator, live: Live) -> None:
    """What the lockstep runner's scripted operator does: control and stairs, arm, start."""
    for step in (lambda: op.send("take_control"),
                 lambda: op.send("set_stairs", STAIRS.incline, STAIRS.pitch, STAIRS.steps),
                 lambda: op.idle(0.5) or op.send("arm", m.Direction.ASCEND),
                 lambda: op.idle(0.5) or op.send("start")):
        result = step()
        if not result.accepted:
            live.raise_if_stalled(result.describe())
        assert result.accepted, f"{result.describe()}; {live.diagnose()}"


class Operator:
    """A client whose heartbeats come from this test's own loop (:meth:`idle`)."""

    def __init__(self, session: zenoh.Session, robot_id: str, operator_id: str) -> None:
        self.client = StairpilotClient(session, robot_id, operator_id).open()
        self.pacer = HeartbeatPacer()
        self.beating = True

    def beat(self) -> None:
        if self.beating and self.pacer.due(time.monotonic()):
            self.client.beat()

    def idle(self, seconds: float, until: Callable[[], bool] | None = None) -> bool:
        """Beat for ``seconds`` (s) or until ``until()``; True if ``until`` came true."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.beat()
            if until is not None and until():
                return True
            time.sleep(LOOP_S)
        return until is not None and until()

    def send(self, name: str, *args: Any) -> Any:
        self.beat()
        return getattr(self.client, name)(*args)

    def close(self) -> None:
        self.client.close()


def latest(rec: Recorder) -> Any:
    return rec.items[-1][1] if rec.items else None


def wait_until(predicate: Callable[[], bool], timeout_s: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.005)
    return True


def phases_of(events: list[m.Event]) -> list[str]:
    """The phase sequence the agent's phase events tell, repeated phases folded; an automatic
    pause (a sensor gap or loop overrun on a busy machine, which goes on by itself) is left out."""
    out: list[str] = []
    for ev in events:
        if ev.kind is not m.EventKind.PHASE:
            continue
        if ev.phase is m.Phase.PAUSED and ev.code in (m.PauseReason.SENSOR_GAP.value, m.PauseReason.LOOP_OVERRUN.value):
            continue
        if not out or out[-1] != ev.phase.value:
            out.append(ev.phase.value)
    return out


class Ticker(threading.Thread):
    """Calls ``fn`` every ``period_s`` (s) until stopped: a heartbeat loop for tests that block."""

    def __init__(self, fn: Callable[[], None], period_s: float) -> None:
        super().__init__(daemon=True)
        self.fn, self.period_s, self.stop = fn, period_s, threading.Event()

    def run(self) -> None:
        while not self.stop.wait(self.period_s):
            self.fn()
