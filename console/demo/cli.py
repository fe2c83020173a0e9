"""``stairpilot demo``: the simulated robot and its agent in the background, the console on them.

Starts ``stairpilot sim`` and ``stairpilot agent`` as children on this
machine's zenoh rendezvous port (zenoh peers on loopback, no router: the
default port, 7448, unless ``--zenoh-port`` or ``$STAIRPILOT_ZENOH_PORT`` says
otherwise), so that ``stairpilot monitor``, ``discover`` and a second console
started with no flags find its robot. The demo must be the hub of that port:
when it is taken (another demo) it refuses in one line, exit 2, before
starting anything. It waits until the agent is discoverable and answers
commands, then opens the console on that port. ``--headless`` instead runs a scripted ascent, then
(on a simulator and agent restarted with the robot on the upper floor, rear to
the stairs) a scripted descent, printing the phase changes and a summary of
each. Every child is stopped by PID when the demo ends, however it ends:
normally, Ctrl-C, SIGTERM, or an error (docs/demo.md).

Exit 0 when the console closed normally or, headless, when both missions
completed; 1 when a mission did not; 2 for bad arguments or a child that
would not start; 128 + the signal when stopped by SIGINT, SIGTERM or SIGHUP.
"""

from __future__ import annotations

import argparse
import asyncio
import math
import signal
import sys
import time
import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from shared import keys, profiles
from shared.client import StairpilotClient
from console.demo.launcher import DemoNodes, NotSettled, settle
from shared.cli_args import seed as parse_seed
from shared.errors import UserError
from shared.logs import node_logger
from shared.messages import Direction, Event, EventKind
from shared.proc import ChildFailed
from shared.rerun_target import DEFAULT_VIEWER_URL, RERUN_CHOICES, RerunTarget, parse_rerun
from shared.zenoh_config import DEFAULT_PORT, LOOPBACK, PORT_ENV, open_hub_session, resolve_port

DEFAULT_STAIRS = "paper-30-200"
MISSION_TIMEOUT_S = 240.0  # wall seconds per climb; the paper's stairs take ~40 s
LOG = node_logger("demo")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--robot", default="kenaf", help="robot profile name or path (default: kenaf)")
    p.add_argument("--stairs", default=DEFAULT_STAIRS, help=f"stair profile name or path (default: {DEFAULT_STAIRS})")
    p.add_argument("--seed", default="0", metavar="N", help="simulator seed (default 0)")
    p.add_argument("--headless", action="store_true",
                   help="no console: run a scripted ascent, then a descent, and print their summaries")
    p.add_argument("--rerun", default="off", metavar="MODE",
                   help=f"rerun: {RERUN_CHOICES}. serve: the demo hosts rerun's gRPC server and web viewer on "
                        "127.0.0.1 (the URL is on the console's status line) and the simulator and the agent "
                        "stream to it; save=F: each child writes F's stem + .<child>.rrd (default off)")
    p.add_argument("--zenoh-port", metavar="PORT",
                   help=f"loopback rendezvous port the demo holds, where monitors and consoles find it "
                        f"(default ${PORT_ENV} or {DEFAULT_PORT}); refused when taken")


def say(line: str) -> None:
    """Progress notes (and the children's PIDs) on the log (stderr); mission lines go to stdout.
    A terminal that is gone (SIGHUP) is the logging module's to ignore: cleanup goes on."""
    LOG.info(line)


def show(line: str) -> None:
    """A mission line on stdout (headless)."""
    try:
        print(line, flush=True)
    except (OSError, ValueError):
        pass  # the terminal is gone (SIGHUP): cleanup must go on regardless


def child_rerun_args(target: RerunTarget, served_url: str, recording_id: str, name: str) -> list[str]:
    """The ``--rerun`` flags of the demo's child ``name`` (pure): one recording id for all; streams go to
    the demo's own server (serve), a viewer (connect, spawn: the demo's spawned one) or, with save, a
    file per child (``run.rrd`` -> ``run.agent.rrd``, ``run.sim-ascend.rrd``: a restarted child does
    not overwrite another's)."""
    if target.kind == "off":
        return []

    def per_child(path: str) -> str:
        p = Path(path)
        return str(p.with_name(f"{p.stem}.{name}{p.suffix or '.rrd'}"))

    if target.kind == "save":
        mode = f"save={per_child(target.where)}"
    else:
        url = served_url if target.kind == "serve" else DEFAULT_VIEWER_URL if target.kind == "spawn" else target.where
        mode = f"connect={url}" + (f",save={per_child(target.save)}" if target.save else "")
    return ["--rerun", mode, "--recording-id", recording_id]


def status_line(port: int, web_url: str = "", grpc_url: str = "") -> str:
    """The console's status line: where this robot is found (zenoh) and seen (rerun)."""
    line = f"zenoh {LOOPBACK}:{port}"
    if web_url:
        line += f"  │  rerun web viewer {web_url}"
    elif grpc_url:
        line += f"  │  rerun {grpc_url}"
    return line


def _robot_id(robot: profiles.RobotProfile) -> str:
    try:
        return keys.check_robot_id(robot.name)
    except keys.BadRobotId:
        return "demo"


class DemoStopped(BaseException):
    """SIGINT, SIGTERM or SIGHUP arrived: unwind to the cleanup (a BaseException, so nothing swallows it)."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


class SignalGate:
    """SIGINT/SIGTERM/SIGHUP handling of the demo.

    The first signal stops the demo: in the console it asks the app to exit (from
    inside the event loop, thread-safe); elsewhere it raises DemoStopped, except
    inside :meth:`deferred` blocks (starting a child, so none is left untracked),
    which raise it when they end. Once cleanup began, signals are ignored.
    """

    def __init__(self) -> None:
        self.signum: int | None = None
        self.app = None  # the console app while it runs
        self._deferring = 0
        self.cleaning = False
        self._previous: dict[int, object] = {}

    SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)  # SIGHUP: the terminal was closed

    def install(self) -> None:
        for sig in self.SIGNALS:
            self._previous[sig] = signal.signal(sig, self._handler)

    def restore(self) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)

    def _handler(self, signum: int, _frame: object) -> None:
        if self.signum is not None or self.cleaning:
            return  # already stopping
        self.signum = signum
        if self.app is not None and (loop := asyncio._get_running_loop()) is not None:
            loop.call_soon_threadsafe(self.app.exit)
            return
        if not self._deferring:
            raise DemoStopped(signum)

    @contextmanager
    def deferred(self) -> Iterator[None]:
        self._deferring += 1
        try:
            yield
        finally:
            self._deferring -= 1
        if not self._deferring and self.signum is not None and not self.cleaning:
            raise DemoStopped(self.signum)


def run(args: argparse.Namespace) -> int:
    robot = profiles.load_robot(args.robot)
    stairs = profiles.load_stairs(args.stairs)
    seed = parse_seed(args.seed)
    robot_id = _robot_id(robot)
    port = resolve_port(args.zenoh_port)
    rerun = parse_rerun(args.rerun)
    from robot_agent.mission.lockstep import initial_heading_error  # once the arguments are good: numpy, pymunk

    # the start heading drawn from the seed as `stairpilot mission` draws it, so both run the same mission
    heading_deg = math.degrees(initial_heading_error(seed, "default"))
    # the hub of the rendezvous port, or a one-line refusal (exit 2) before anything is started
    with open_hub_session(port) as session:
        viewer = _open_viewer(rerun, robot_id, stairs)  # a serve port that is taken: one line, exit 2
        try:
            return _run(args, session, port, robot, stairs, seed, robot_id, heading_deg, rerun, viewer)
        finally:
            if viewer is not None:
                viewer.close()  # after the children: the web viewer stops last


def _open_viewer(rerun: RerunTarget, robot_id: str, stairs: profiles.StairProfile):
    """The demo's own rerun stream: with ``serve`` it hosts the server (and web viewer) the children
    stream to; with ``spawn`` it starts the one viewer they connect to. None otherwise."""
    if rerun.kind not in ("serve", "spawn"):
        return None
    from shared.rerun_log import blueprint, log_view_coordinates, open_recording

    recording = open_recording(rerun._replace(save=""), f"demo-{robot_id}-{uuid.uuid4().hex[:12]}",
                               blueprint=blueprint(robot_id, stairs), warn=say)
    if recording is not None:
        log_view_coordinates(recording.rec, robot_id)
        say(f"rerun: {recording.describe()}")
    return recording


def _run(args: argparse.Namespace, session, port: int, robot: profiles.RobotProfile,
         stairs: profiles.StairProfile, seed: int, robot_id: str, heading_deg: float, rerun: RerunTarget,
         viewer) -> int:
    gate = SignalGate()
    if (rerun.kind in ("serve", "spawn")) and viewer is None:
        rerun = RerunTarget("off")  # no viewer to stream to (said already)
    recording_id = viewer.rec.get_recording_id() if viewer is not None else f"demo-{robot_id}-{uuid.uuid4().hex[:12]}"
    served = viewer.grpc_url if viewer is not None else ""
    nodes = DemoNodes(robot=args.robot, stairs=args.stairs, seed=seed, robot_id=robot_id, port=port, say=say,
                      guard=gate.deferred, heading_error_deg=heading_deg,
                      rerun_args=lambda name: child_rerun_args(rerun, served, recording_id, name))
    gate.install()
    try:
        say(f"zenoh rendezvous port {port} (loopback peers, no router); robot id {robot_id!r}; seed {seed} "
            f"(start heading error {heading_deg:+.1f}°); logs in {nodes.log_dir}")
        if args.headless:
            return _headless(session, nodes, robot, stairs, seed)
        status = status_line(port, viewer.web_url if viewer else "", served)
        return _console(session, nodes, gate, robot, args.stairs, status=status)
    except DemoStopped as stop:
        say(f"stopped by {stop}")
        return 128 + stop.signum
    except ChildFailed as exc:
        why, _, tail = str(exc).partition("; stderr ends:\n")
        last = next((line for line in reversed(tail.splitlines()) if line.strip()), "")
        raise UserError(f"a demo process did not start: {why}; its stderr ends {last.strip()!r} "
                        f"(logs in {nodes.log_dir})") from None
    finally:
        gate.cleaning = True
        nodes.stop_all()
        gate.restore()


def _start(nodes: DemoNodes, session, placement: str, agent_name: str = "agent") -> None:
    nodes.start_sim(placement)
    nodes.start_agent(session, agent_name)
    say(f"agent {nodes.robot_id!r} is discoverable and answers commands")


def _console(session, nodes: DemoNodes, gate: SignalGate, robot: profiles.RobotProfile, stairs_name: str,
             status: str = "") -> int:
    from console.app import make_app  # Textual loads only for the console
    from console.cli import default_operator, initial_form

    _start(nodes, session, "ascend")
    app = make_app(session, nodes.robot_id, default_operator(), False, robot=robot,
                   initial_form=initial_form(stairs_name), status_note=status,
                   open_loopback=True)  # the demo: loopback, no TLS
    gate.app = app
    try:
        app.run()
    finally:
        gate.app = None
    if gate.signum is not None:
        say(f"stopped by {signal.Signals(gate.signum).name}")
        return 128 + gate.signum
    return 0


class Narrator:
    """The client as ``mission_live.drive`` uses it, printing each event as the drive drains it.

    ``say(line)`` gets phase changes, holds and refusals, timed in seconds since
    ``t0_s`` (the agent stamps events with this machine's monotonic clock).
    """

    def __init__(self, client: StairpilotClient, label: str, say: Callable[[str], None], t0_s: float) -> None:
        self._client, self._label, self._say, self._t0_s = client, label, say, t0_s

    def __getattr__(self, name: str):
        return getattr(self._client, name)

    def events(self) -> list[Event]:
        events = self._client.events()
        for ev in events:
            t = ev.stamp_s - self._t0_s
            if ev.kind is EventKind.PHASE:
                self._say(f"{self._label}: t+{t:5.1f} s → {ev.phase.value}: {ev.text}")
            elif ev.kind in (EventKind.HOLD, EventKind.REFUSAL):
                self._say(f"{self._label}: t+{t:5.1f} s {ev.kind.value}: {ev.text}")
        return events


def _headless(session, nodes: DemoNodes, robot: profiles.RobotProfile, stairs: profiles.StairProfile,
              seed: int) -> int:
    from robot_agent.mission import live as mission_live
    from robot_agent.mission.lockstep import OPERATOR_ID, MissionConfig
    from robot_agent.mission.cli import format_result

    outcomes: list[tuple[Direction, str]] = []
    for direction in (Direction.ASCEND, Direction.DESCEND):
        if direction is Direction.DESCEND:
            # The robot is carried to the top and switched on again, rear to the stairs: a
            # fresh simulator placed for the descent and a fresh agent (whose estimator
            # calibrates on the floor it starts on).
            say("restarting the simulator (placement descend) and the agent for the descent")
            nodes.stop_all()
        _start(nodes, session, direction.value, f"agent-{direction.value}")
        cfg = MissionConfig(robot, stairs, direction, seed=seed, timeout_s=MISSION_TIMEOUT_S)
        truth = mission_live.TruthWatch()
        truth_sub = session.declare_subscriber(keys.truth(nodes.robot_id), truth.on_sample)
        failures = mission_live.FailureWatch()  # the simulator's ground-truth failures, on zenoh
        failures_sub = session.declare_subscriber(keys.sim_failures(nodes.robot_id), failures.on_sample)
        try:
            with StairpilotClient(session, nodes.robot_id, OPERATOR_ID) as client:
                mission_live.wait_for_link(session, client, nodes.robot_id)
                try:
                    settle(client, say)
                except NotSettled as exc:
                    show(f"{direction.value}: NOT STARTED: {exc}")
                    outcomes.append((direction, "not started"))
                    break
                client.events()  # what settling caused (a reset) was reported already: not part of the mission
                narrated = Narrator(client, direction.value, show, time.monotonic())
                try:
                    result = mission_live.drive(narrated, cfg, truth=truth, failures=failures)
                except DemoStopped:
                    # stopped mid-climb: stop the robot first, then let the demo unwind
                    r = client.abort(timeout_s=0.5)
                    show(f"{direction.value}: STOPPED: the demo was stopped; {r.describe()}")
                    raise
        finally:
            truth_sub.undeclare()
            failures_sub.undeclare()
        show(format_result(cfg, result))
        outcomes.append((direction, result.outcome))
        if result.outcome != "completed":
            break
    ok = [o for _d, o in outcomes] == ["completed", "completed"]
    show(f"demo: {'both missions completed' if ok else 'NOT completed'} "
         f"({', '.join(f'{d.value} {o}' for d, o in outcomes)})")
    return 0 if ok else 1
