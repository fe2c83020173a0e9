"""``stairpilot mission --live``: the scripted mission of the lockstep runner, over zenoh in real time.

The same operator script (:func:`robot_agent.mission.lockstep.default_script`: take
control and set the stairs at 0 s, arm at 0.5 s, start at 1 s, a heartbeat every
0.1 s) and the same result (:class:`robot_agent.mission.lockstep.MissionResult`, printed
by ``mission_cli.format_result`` or as JSON with the keys of ``RESULT_KEYS``),
but sent through :class:`shared.client.StairpilotClient` to a real-time
``stairpilot sim`` and ``stairpilot agent``. Without ``--robot-id`` the command
starts both as child processes (stopped on exit, Ctrl-C included); with it, it
drives the robot already running under that id. With ``--ros2`` the simulator
child speaks the robot's ROS 2 topics (``sim --ros2``) and a third child,
``stairpilot driver ros2``, bridges them to the agent, as on a ROS 2 robot.
``--mcap FILE`` records the robot's telemetry, events, sensor frames and
actuator commands as ROS 2 MCAP while the mission runs (shared.mcap_tap).

Figures come from the simulator's truth topic when it is there (peak
acceleration, free fall, roll, heading, final pitch, clearance) and are NaN
(null in JSON) when not; ground-truth failures from the simulator's failure
topic (``keys.sim_failures``), whoever started it.
Times are seconds since the script started, on this process's clock (events
are placed with the agent-to-local clock offset seen in telemetry).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import tempfile
import threading
import time
from collections.abc import Callable
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import zenoh

from robot_agent.mission.lockstep import (
    HEARTBEAT_PERIOD_S,
    OPERATOR_ID,
    MissionConfig,
    MissionResult,
    clearance_past_last_edge,
    default_script,
    AgentStall,
    initial_heading_error,
)
from robot_agent.mission.judge import FailureSeen, MissionJudge
from shared.rerun_target import RERUN_CHOICES, grpc_url, parse_rerun, serve_ports
from shared import keys
from shared.client import HeartbeatPacer, StairpilotClient
from shared.errors import UserError
from shared.logs import node_logger
from shared.mcap_tap import McapTap, check_mcap_path
from shared.messages import Direction, EventKind, GroundTruthFailure, Phase, SupervisorState, WireError
from shared.proc import ChildProcess, stairpilot_argv
from shared.wire import decode
from shared.zenoh_config import add_zenoh_arguments, open_local_session, open_session, zenoh_target

POLL_S = 0.01  # the operator loop's period (heartbeats are paced by HeartbeatPacer)
READY_TIMEOUT_S = 90.0  # child start-up: imports alone take seconds on a loaded machine
LINK_TIMEOUT_S = 10.0  # then until commands are served and telemetry shows fresh sensors
FRESH_LINK_S = 0.05  # telemetry link age that says the agent hears the driver
LOG = node_logger("mission")


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The --live flags, added to ``stairpilot mission``'s own."""
    g = p.add_argument_group("live (over zenoh, in real time)")
    g.add_argument("--live", action="store_true",
                   help="run through zenoh against a real-time simulator and agent (started here "
                        "unless --robot-id names running ones)")
    g.add_argument("--robot-id", metavar="ID", help="live: drive this already running robot instead")
    g.add_argument("--rerun", default="off", metavar="MODE",
                   help=f"live: rerun logging of the children: {RERUN_CHOICES} (save=F.rrd: agent F.rrd, "
                        "simulator F.sim.rrd)")
    g.add_argument("--ros2", action="store_true",
                   help="live: the simulator speaks ROS 2 (sim --ros2) and `stairpilot driver ros2` bridges it "
                        "to the agent (a third child)")
    g.add_argument("--mcap", metavar="FILE.mcap",
                   help="live: record telemetry, events, sensor frames and actuator commands as ROS 2 MCAP")
    add_zenoh_arguments(p)


# ---------------------------------------------------------------- truth and failures


@dataclass
class TruthWatch:
    """The simulator's truth topic: the newest sample and the extremes seen."""

    latest: Any = None
    first: Any = None
    max_abs_roll: float = 0.0
    max_abs_heading: float = 0.0
    count: int = 0

    def on_sample(self, sample: zenoh.Sample) -> None:  # zenoh thread: decode, store
        from robot_agent.drivers.sim.messages import decode_truth

        try:
            truth = decode_truth(sample.payload)
        except WireError:
            return
        self.first = self.first or truth
        self.latest = truth
        self.max_abs_roll = max(self.max_abs_roll, abs(truth.roll_rad))
        self.max_abs_heading = max(self.max_abs_heading, abs(truth.heading_rad))
        self.count += 1


class FailureWatch:
    """The simulator's ground-truth failure topic: every failure it judged, oldest first."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._seen: dict[int, FailureSeen] = {}
        self.bad = 0  # payloads that were not a GroundTruthFailure

    def on_sample(self, sample: zenoh.Sample) -> None:  # zenoh thread: decode, store
        try:
            msg = decode(sample.payload, GroundTruthFailure)
        except WireError:
            self.bad += 1
            return
        with self._lock:
            self._seen[msg.seq] = FailureSeen(msg.mode, msg.t_s, msg.detail)

    def __call__(self) -> list[FailureSeen]:
        with self._lock:
            return [self._seen[k] for k in sorted(self._seen)]


# ---------------------------------------------------------------- the operator loop


class ActuatorWatch:
    """The agent's actuator commands as the driver gets them (a peer on the same loopback):
    (local arrival s, both tracks stopped), for the time of the first safe command after a stall."""

    def __init__(self, clock: Callable[[], float] = time.monotonic) -> None:
        self.clock = clock
        self._lock = threading.Lock()
        self.items: list[tuple[float, bool]] = []

    def on_sample(self, sample: zenoh.Sample) -> None:  # zenoh thread: decode, store
        from shared.messages import ActuatorCommand

        now = self.clock()
        try:
            cmd = decode(sample.payload, ActuatorCommand)
        except WireError:
            return
        with self._lock:
            self.items.append((now, cmd.track_left_mps == 0.0 and cmd.track_right_mps == 0.0))

    def first_safe_after(self, t_s: float) -> float | None:
        """The arrival (s) of the first command with both tracks stopped after ``t_s``, None if none."""
        with self._lock:
            return next((at for at, safe in self.items if at > t_s and safe), None)


@dataclass
class _Run:
    phases: list[dict[str, Any]] = field(default_factory=list)
    acks: list[Any] = field(default_factory=list)
    events: list[Any] = field(default_factory=list)
    stalls: list[tuple[Any, float]] = field(default_factory=list)  # (AgentStall, local time the signal went)


def drive(client: StairpilotClient, cfg: MissionConfig, *, truth: TruthWatch | None = None,
          failures: Callable[[], list[FailureSeen]] = list, clock: Callable[[], float] = time.monotonic,
          sleep: Callable[[float], None] = time.sleep, stall: Callable[[], None] | None = None,
          actuators: ActuatorWatch | None = None) -> MissionResult:
    """Run the scripted operator through ``client`` until the mission ends; see the module doc.
    ``stall()`` stalls the agent's loop (its child's SIGUSR1) at each ``agent_stall`` fault's time;
    ``actuators`` times the first safe command the driver got after it."""
    # the script speaks in the client's name (the agent acts only for the name in the key)
    script = list(cfg.script if cfg.script is not None else default_script(cfg.stairs, cfg.direction,
                                                                           client.operator_id))
    script.sort(key=lambda s: s.t_s)
    pacer = HeartbeatPacer(HEARTBEAT_PERIOD_S)
    run = _Run()
    judge = MissionJudge(cfg.timeout_s, cfg.hold_linger_s, cfg.failure_linger_s)
    first = client.latest_telemetry()
    run.phases.append({"phase": first.telemetry.phase.value if first else Phase.IDLE.value, "t_s": 0.0})
    offset = math.inf  # local arrival − agent stamp, its minimum: the clock offset plus the least transit
    truth0 = truth.latest if truth is not None else None
    stalls = sorted((f for f in cfg.faults if isinstance(f, AgentStall)), key=lambda f: f.t_s)
    if stalls and stall is None:
        raise UserError("--inject agent_stall needs the agent started here (drop --robot-id)")
    t0 = clock()
    t = 0.0
    last_beat: float | None = None
    beat_gap = 0.0  # the longest time between two heartbeats this loop sent (s): was it itself starved?
    while True:
        now = clock()
        t = now - t0
        if pacer.due(now):
            client.beat()
            if last_beat is not None:
                beat_gap = max(beat_gap, now - last_beat)
            last_beat = now
        while stalls and stalls[0].t_s <= t and judge.outcome is None:
            run.stalls.append((stalls.pop(0), clock()))
            assert stall is not None
            stall()
        while script and script[0].t_s <= t and judge.outcome is None:
            result = client.send(script.pop(0).command)
            if result.ack is not None:
                run.acks.append(result.ack)
            if not result.accepted:
                judge.refused(result.describe())
        sample = client.latest_telemetry()
        if sample is not None:
            offset = min(offset, sample.received_s - sample.telemetry.stamp_s)
        for ev in client.events():
            run.events.append(ev)
            if ev.kind is EventKind.PHASE and ev.phase.value != run.phases[-1]["phase"]:
                at = ev.stamp_s + offset - t0 if math.isfinite(offset) else t
                run.phases.append({"phase": ev.phase.value, "t_s": round(max(0.0, at), 3)})
        tel = sample.telemetry if sample is not None else None
        if tel is not None:
            judge.observe(t, held=tel.phase is Phase.SAFE_HOLD or tel.supervisor is SupervisorState.HOLD,
                          hold_text=f"safe hold: {tel.hold_reason.value}", completed=tel.phase is Phase.COMPLETED)
        judge.failures(t, failures())
        if judge.over(t, tel.phase.value if tel is not None else "unknown"):
            break
        sleep(POLL_S)
    result = _result(cfg, judge, run, t, truth, truth0, failures())
    if cfg.faults:
        _fault_keys(result, cfg, run, offset - t0 if math.isfinite(offset) else 0.0, actuators)
    result.trace.append({"operator_beat_gap_max_s": round(beat_gap, 3)})  # debugging only: not in as_dict
    return result


def fault_summary(events: list[Any], to_local_s: float = 0.0) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """(holds, pauses) the agent's events tell, as the lockstep result has them (times: stamp +
    ``to_local_s``, the mission's seconds); the phase a hold stopped is the last moving one."""
    from robot_agent.mission.lockstep import _note_pause

    holds: list[dict[str, Any]] = []
    pauses: list[dict[str, Any]] = []
    phase = Phase.IDLE.value
    for ev in events:
        shifted = ev if to_local_s == 0.0 else _shift(ev, to_local_s)
        if ev.kind is EventKind.PHASE and ev.phase not in (Phase.SAFE_HOLD, Phase.PAUSED):
            phase = ev.phase.value
        if ev.kind is EventKind.HOLD:
            holds.append({"t_s": round(shifted.stamp_s, 3), "reason": ev.code, "phase": phase, "text": ev.text})
        elif ev.kind is EventKind.PAUSE:
            _note_pause(pauses, shifted)
    return holds, pauses


def _shift(ev: Any, by_s: float) -> Any:
    from msgspec.structs import replace

    return replace(ev, stamp_s=ev.stamp_s + by_s)


def _fault_keys(result: MissionResult, cfg: MissionConfig, run: _Run, to_local_s: float,
                actuators: ActuatorWatch | None) -> None:
    """The FAULT_KEYS of a live mission with faults: each agent_stall says when the driver got the
    first safe command after it (``safe_after_ms``: from the signal, on this process's clock)."""
    from robot_agent.mission.faults import describe

    injected = []
    sent = {id(f): at for f, at in run.stalls}
    for f in cfg.faults:
        entry = describe(f)
        if isinstance(f, AgentStall):
            at = sent.get(id(f))
            safe = actuators.first_safe_after(at) if actuators is not None and at is not None else None
            entry["safe_after_ms"] = round((safe - at) * 1000.0, 1) if safe is not None else None
        injected.append(entry)
    result.injected = injected
    result.holds, result.pauses = fault_summary(run.events, to_local_s)


# the agent's own detections among its pause events (the lockstep runner reads them off the core)
DETECTION_KINDS = ("slipping", "stairs_mismatch")


def _result(cfg: MissionConfig, judge: MissionJudge, run: _Run, wall_s: float, truth: TruthWatch | None,
            truth0: Any, found: list[FailureSeen]) -> MissionResult:
    nan = float("nan")
    last = truth.latest if truth is not None else None
    sim_s = (last.t_s - truth0.t_s) if last is not None and truth0 is not None else nan
    t_sim0 = truth0.t_s if truth0 is not None else 0.0
    assert judge.outcome is not None
    return MissionResult(
        outcome=judge.outcome, reason=judge.reason,
        failures=[{"mode": f.mode, "t_s": round(f.t_s - t_sim0, 3), "detail": f.detail} for f in found],
        phases=run.phases, duration_s=round(wall_s, 3),
        peak_accel_g=round(last.accel_peak_g, 3) if last is not None else nan,
        max_free_fall_mm=round(last.free_fall_m * 1000.0, 1) if last is not None else nan,
        max_abs_roll_deg=round(math.degrees(truth.max_abs_roll), 2) if last is not None else nan,
        max_abs_heading_error_deg=round(math.degrees(truth.max_abs_heading), 2) if last is not None else nan,
        final_pitch_deg=round(math.degrees(last.pitch_rad), 2) if last is not None else nan,
        realtime_factor=round(sim_s / wall_s, 2) if wall_s > 0 and math.isfinite(sim_s) else nan,
        hold_t_s=judge.hold_t_s,
        clearance_mm=round(clearance_past_last_edge(cfg.robot, cfg.stairs, cfg.direction, last) * 1000.0, 1)
        if last is not None else nan,
        acks=run.acks, events=run.events,
        detections=[{"t_s": round(ev.stamp_s, 3), "kind": ev.code, "phase": ev.phase.value, "text": ev.text}
                    for ev in run.events if ev.kind is EventKind.PAUSE and ev.text.startswith("paused")
                    and ev.code in DETECTION_KINDS],
    )


# ---------------------------------------------------------------- children and the command


def stairs_toml(stairs: Any) -> str:
    """A stair profile file for the simulator child (file units: degrees, millimetres)."""
    return (f'name = "{stairs.name}"\nincline_deg = {math.degrees(stairs.incline)!r}\n'
            f"pitch_mm = {stairs.pitch * 1000.0!r}\nsteps = {stairs.steps}\nwidth_mm = {stairs.width * 1000.0!r}\n"
            f'riser = "{stairs.riser}"\ntread_friction = {stairs.tread_friction!r}\n'
            f"nosing_friction = {stairs.nosing_friction!r}\n")


def _rerun_args(text: str, recording_id: str) -> tuple[list[str], list[str]]:
    """(agent's, simulator's) --rerun flags: one recording id, a file each when saving."""
    target = parse_rerun(text)
    if target.kind == "off":
        return [], []
    if target.kind == "save":
        path = Path(target.where)
        sim_path = path.with_name(path.stem + ".sim" + (path.suffix or ".rrd"))
        return (["--rerun", f"save={path}", "--recording-id", recording_id],
                ["--rerun", f"save={sim_path}", "--recording-id", recording_id])
    if target.kind == "serve":  # the agent serves; the simulator streams to its server
        sim_target = f"connect={grpc_url(serve_ports(target.where)[0])}"
    else:
        sim_target = "connect" if target.kind == "spawn" else f"connect={target.where}"  # one viewer for both
    return (["--rerun", text, "--recording-id", recording_id], ["--rerun", sim_target, "--recording-id", recording_id])


def start_children(stack: ExitStack, args: argparse.Namespace, cfg: MissionConfig, robot_id: str,
                   zenoh_flags: list[str], log_dir: Path) -> tuple[ChildProcess, ChildProcess]:
    """Start the simulator and the agent, and with ``args.ros2`` the ROS 2 driver between them
    (all stopped when ``stack`` closes); (simulator, agent) are returned. An ``agent_stall``
    fault starts the agent with ``--stall-on-signal`` (its SIGUSR1 stalls the loop)."""
    if args.stairs and cfg.sim_stairs is None:
        stairs_arg = args.stairs
    else:  # the simulator builds the flight as it is (--actual-*, --*-friction), not as entered
        stairs_file = log_dir / "stairs.toml"
        stairs_file.write_text(stairs_toml(cfg.sim_stairs if cfg.sim_stairs is not None else cfg.stairs))
        stairs_arg = str(stairs_file)
    heading = cfg.heading_error_rad if cfg.heading_error_rad is not None else initial_heading_error(cfg.seed, cfg.noise)
    agent_rerun, sim_rerun = _rerun_args(args.rerun, f"mission-{robot_id}")
    ros2 = getattr(args, "ros2", False)
    sim = ChildProcess(stairpilot_argv(
        "sim", "--robot", args.robot, "--stairs", stairs_arg, "--seed", str(cfg.seed), "--noise", cfg.noise,
        "--placement", cfg.direction.value, "--heading-error", repr(math.degrees(heading)), "--robot-id", robot_id,
        *sim_rerun, *zenoh_flags, *(["--ros2"] if ros2 else [])), name="sim", log_dir=log_dir)
    children = [sim]
    if ros2:
        children.append(ChildProcess(stairpilot_argv(
            "driver", "ros2", "--robot", args.robot, "--robot-id", robot_id, *zenoh_flags), name="driver",
            log_dir=log_dir))
    stall_s = {f.duration_s for f in cfg.faults if isinstance(f, AgentStall)}
    if len(stall_s) > 1:
        raise UserError("--live: every --inject agent_stall must stall as long (one --stall-on-signal for the "
                        f"agent), got {', '.join(f'{s:g} s' for s in sorted(stall_s))}")
    stall_flags = ["--stall-on-signal", repr(stall_s.pop())] if stall_s else []
    agent = ChildProcess(stairpilot_argv(
        "agent", "--robot", args.robot, "--robot-id", robot_id, *agent_rerun, *zenoh_flags, *stall_flags,
        *([] if cfg.shock_mitigation else ["--no-shock-mitigation"])), name="agent", log_dir=log_dir)
    if parse_rerun(args.rerun).kind == "serve":  # the simulator streams to the agent's server: agent first
        stack.enter_context(agent).wait_for_line(r"ready", READY_TIMEOUT_S)
    else:
        children.append(agent)
    for child in children:  # started together (imports take seconds), then each waited for
        stack.enter_context(child)
    for child in children:
        child.wait_for_line(r"ready", READY_TIMEOUT_S)
    return sim, agent


def wait_for_link(session: zenoh.Session, client: StairpilotClient, robot_id: str) -> None:
    """Until the agent serves commands and its telemetry shows fresh sensor frames, for as long as
    its level calibration averages (LEVEL_WINDOW_S: an arm before that is refused); UserError if not."""
    from robot_agent.estimation.estimator import LEVEL_WINDOW_S

    if not client.wait_until_served(LINK_TIMEOUT_S):
        raise UserError(f"no agent serves robot {robot_id!r} (nothing answers on its command keys)")
    deadline = time.monotonic() + LINK_TIMEOUT_S + LEVEL_WINDOW_S
    first: float | None = None  # the agent's stamp of the first telemetry with fresh frames
    while time.monotonic() < deadline:
        sample = client.latest_telemetry()
        if sample is not None and sample.telemetry.link_age_s < FRESH_LINK_S:
            first = sample.telemetry.stamp_s if first is None else first
            if sample.telemetry.stamp_s - first >= LEVEL_WINDOW_S + 0.1:
                return
        time.sleep(POLL_S)
    raise UserError(f"robot {robot_id!r}: the agent's telemetry shows no fresh sensor frames "
                    f"within {LINK_TIMEOUT_S:g} s (is its driver running?)")


def operator_name(config: zenoh.Config | None) -> str:
    """The operator this run speaks as: the common name of the certificate a ``--zenoh-config``
    connects with (a secured router lets it use no other), else OPERATOR_ID."""
    from shared.security.policy import certificate_path

    cert = certificate_path(config)
    if cert:
        try:
            from shared.security.certs import common_name_of, load_certificate

            return keys.check_name(common_name_of(load_certificate(cert)))
        except (OSError, ValueError, IndexError):
            pass
    return OPERATOR_ID


def run_live(args: argparse.Namespace, cfg: MissionConfig) -> MissionResult:
    """The live mission for ``stairpilot mission --live`` (children started unless --robot-id)."""
    if args.robot_id is not None:
        try:
            keys.check_robot_id(args.robot_id)
        except keys.BadRobotId as exc:
            raise UserError(f"--robot-id: {exc}") from None
    if getattr(args, "ros2", False) and args.robot_id is not None:
        raise UserError("--ros2 says which children to start; with --robot-id none are started (drop one)")
    mcap = getattr(args, "mcap", None)
    if mcap is not None:
        check_mcap_path("--mcap", mcap)
    robot_id = args.robot_id or f"mission-{os.getpid()}"
    config, port = zenoh_target(args)
    if config is not None:
        zenoh_flags, opener = ["--zenoh-config", args.zenoh_config], lambda: open_session(config)
    else:
        zenoh_flags, opener = ["--zenoh-port", str(port)], lambda: open_local_session(port)
    with ExitStack() as stack:
        session = stack.enter_context(opener())
        if mcap is not None:  # closed after the children stopped: their last commands are in it
            tap = stack.enter_context(McapTap(session, robot_id, mcap))
            stack.callback(lambda: LOG.info(tap.summary()))
        truth = TruthWatch()
        stack.callback(session.declare_subscriber(keys.truth(robot_id), truth.on_sample).undeclare)
        failures = FailureWatch()
        stack.callback(session.declare_subscriber(keys.sim_failures(robot_id), failures.on_sample).undeclare)
        actuators = None  # decoding 200 commands a second costs the operator's loop: only to time a stall
        if any(isinstance(f, AgentStall) for f in cfg.faults):
            actuators = ActuatorWatch()
            stack.callback(session.declare_subscriber(keys.actuators(robot_id), actuators.on_sample).undeclare)
        client = stack.enter_context(StairpilotClient(session, robot_id, operator_name(config)))
        stall = None
        if args.robot_id is None:
            log_dir = Path(tempfile.mkdtemp(prefix="stairpilot-mission-"))
            _sim, agent = start_children(stack, args, cfg, robot_id, zenoh_flags, log_dir)
            stall = lambda: agent.signal(signal.SIGUSR1)  # noqa: E731
        wait_for_link(session, client, robot_id)
        return drive(client, cfg, truth=truth, failures=failures, stall=stall, actuators=actuators)


def _json_safe(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_json_safe(v) for v in value]
    return value


def run(args: argparse.Namespace) -> int:
    """``stairpilot mission --live``: exit codes as the lockstep mission's."""
    from robot_agent.mission.cli import EXIT_CODES, config_from_args, format_result

    cfg = config_from_args(args)
    result = run_live(args, cfg)
    if args.json:
        print(json.dumps(_json_safe(result.as_dict())))
    else:
        print(format_result(cfg, result).replace("simulated", "live"))
    return EXIT_CODES[result.outcome]


__all__ = ["Direction", "FailureWatch", "TruthWatch", "add_arguments", "drive", "run", "run_live"]
