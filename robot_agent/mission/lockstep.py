"""The lockstep mission runner: the simulator wired straight to the agent core.

No zenoh, no wall clock: one simulator step (one IMU period) then one core
step, with a scripted operator who takes control, sets the stairs, arms and
starts as a person at the console would, and sends a heartbeat every 0.1 s.
Deterministic from the seed. Stops at completed, at a safe hold (after an
optional linger, to watch what happens while held), at a ground-truth failure
(``sim.failures()``) or at the timeout.

    result = run_mission(MissionConfig(robot, stairs, Direction.ASCEND, seed=3))
    result.outcome, result.as_dict()

Faults are injected at given simulated times (robot_agent.mission.faults):
:class:`ImuDropout`, :class:`HeartbeatStop`, :class:`AbortAt`,
:class:`NonFiniteImu`, :class:`AgentStall`, :class:`StuckImu`, :class:`SensorLag`.
With ``after_hold`` ("continue" or "retreat") the operator recovers from a hold
as a person at the console would: waits, takes control back if it was lost,
resets (again each second while refused), arms the chosen recovery and starts it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from robot_agent.core.agent_core import NO_INPUTS, AgentCore, OperatorInputs
from robot_agent.drivers.sim import Simulator
from robot_agent.mission.faults import (
    AbortAt,
    AgentStall,
    Fault,
    FrameFaults,
    HeartbeatStop,
    ImuDropout,
    NonFiniteImu,
    SensorLag,
    StuckImu,
    describe,
)
from robot_agent.laws.plan import plan, plan_physics_only
from robot_agent.mission.judge import FailureSeen, MissionJudge, Outcome
from shared import messages as m
from shared.messages import Direction, Phase
from shared.profiles import RobotProfile, StairProfile
from shared.robot_geometry import Pose, outline_world
from shared.stair_geometry import edge

RESULT_KEYS = (
    "outcome", "reason", "failures", "phases", "duration_s", "peak_accel_g", "max_free_fall_mm",
    "max_abs_roll_deg", "max_abs_heading_error_deg", "final_pitch_deg", "realtime_factor", "detections",
)
# Added after RESULT_KEYS when the mission has faults or an after-hold recovery.
FAULT_KEYS = ("injected", "holds", "pauses", "after_hold")
# The operator's recovery (after_hold): how long it watches the hold before acting, between
# its steps, and between refused resets; how many resets it tries and holds it recovers from.
RECOVER_AFTER_S = 2.0
RECOVER_STEP_S = 0.5
RESET_RETRY_S = 1.0
RESET_TRIES = 30
MAX_RECOVERIES = 3
HEARTBEAT_PERIOD_S = 0.1
# Initial heading error, uniform within ± this (deg) per noise preset.
HEADING_SPREAD_DEG = {"none": 0.0, "default": 5.0, "harsh": 8.0}
OPERATOR_ID = "operator"
SCRIPT_SESSION = "lockstep-script"  # the session id of the scripted operator's messages
RECOVERY_SEQ0 = 2000  # the recovering operator's commands: after the script's (0..) and aborts' (1000..)
ROBOT_ID = "sim"
TRUTH_EVERY = 4  # sample roll and heading truth every 4 ticks (50 Hz): they change slowly


# ---------------------------------------------------------------- faults (robot_agent.mission.faults)

__all__ = ["AbortAt", "AgentStall", "Fault", "HeartbeatStop", "ImuDropout", "NonFiniteImu", "SensorLag", "StuckImu",
           "MissionConfig", "MissionResult", "RESULT_KEYS", "FAULT_KEYS", "ScriptStep", "default_script", "run_mission"]


# ---------------------------------------------------------------- the scripted operator


@dataclass(frozen=True)
class ScriptStep:
    """Send ``command`` at the first tick at or after t_s (s)."""

    t_s: float
    command: m.Command


def default_script(stairs: StairProfile, direction: Direction, operator_id: str = OPERATOR_ID,
                   start_s: float = 1.0) -> tuple[ScriptStep, ...]:
    """Take control and set the stairs at 0 s, arm at half ``start_s``, start at ``start_s``.

    The commands carry the session :data:`SCRIPT_SESSION` and seqs 0, 1, ...; a live
    run's client stamps its own session and seq on each (shared.client)."""
    n = iter(range(1000))

    def ids() -> dict[str, object]:
        i = next(n)
        return {"request_id": f"{operator_id}-{i}", "operator_id": operator_id, "session_id": SCRIPT_SESSION,
                "seq": i}

    return (
        ScriptStep(0.0, m.TakeControl(**ids())),
        ScriptStep(0.0, m.SetStairs(**ids(), incline_rad=stairs.incline, pitch_m=stairs.pitch, steps=stairs.steps)),
        ScriptStep(start_s / 2.0, m.Arm(**ids(), direction=direction)),
        ScriptStep(start_s, m.Start(**ids())),
    )


class ScriptedOperator:
    """Hands the core what an operator would send, tick by tick; with ``after_hold`` it also
    recovers from a hold (reset, arm continue or retreat, start) as a person would."""

    def __init__(self, script: Sequence[ScriptStep], faults: Sequence[Fault], operator_id: str,
                 robot_id: str, after_hold: m.ArmMode | None = None, recover_after_s: float = RECOVER_AFTER_S) -> None:
        steps = list(script) + [ScriptStep(f.t_s, m.Abort(request_id=f"abort-{i}", operator_id=operator_id,
                                                          session_id=SCRIPT_SESSION, seq=1000 + i))
                                for i, f in enumerate(faults) if isinstance(f, AbortAt)]
        self.pending = sorted(steps, key=lambda s: s.t_s)
        self.silent = [(f.t_s, f.t_s + f.duration_s) for f in faults if isinstance(f, HeartbeatStop)]
        self.operator_id, self.robot_id = operator_id, robot_id
        self.next_beat = 0.0
        self.beats = 0
        self.after_hold = after_hold
        self.recover_after_s = recover_after_s
        self.log: list[dict[str, Any]] = []  # the recovery's commands and answers
        self.recoveries = 0
        self.gave_up = ""  # why the recovery was given up ("" while it goes on or succeeded)
        self.gave_up_refused = False
        self._step = "watch"  # watch → wait → (take_control) → reset → arm → start → watch
        self._due = math.inf
        self._sent: dict[str, str] = {}  # request id → step
        self._resets = 0
        self._n = 0

    def beating(self, t: float) -> bool:
        return not any(a - 1e-9 <= t < b - 1e-9 for a, b in self.silent)

    def inputs(self, t: float) -> OperatorInputs:
        eps = 1e-9
        if t + eps < self.next_beat and t + eps < self._due and (not self.pending or t + eps < self.pending[0].t_s):
            return NO_INPUTS  # most ticks: nothing is due (the tests below, done once)
        due = []
        while self.pending and self.pending[0].t_s <= t + eps:
            due.append(self.pending.pop(0).command)
        if self._due <= t + eps and self.beating(t):
            cmd = self._recovery_command()
            if cmd is not None:
                due.append(cmd)
        beats: tuple[m.Heartbeat, ...] = ()
        if t + eps >= self.next_beat and self.beating(t):
            beats = (m.Heartbeat(operator_id=self.operator_id, session_id=SCRIPT_SESSION, seq=self.beats,
                                 stamp_s=t),)
            self.beats += 1
            self.next_beat += HEARTBEAT_PERIOD_S
            if self.next_beat <= t:  # back after a silence: the usual pace, not a burst
                self.next_beat = t + HEARTBEAT_PERIOD_S
        if not due and not beats:
            return NO_INPUTS  # most ticks: nothing arrives
        return OperatorInputs(commands=tuple(due), heartbeats=beats, robot_id=self.robot_id)

    # ------------------------------------------------------------ the recovery

    def observe(self, t: float, phase: Phase, holder: str | None, acks: Sequence[m.Ack]) -> None:
        """What the console shows after a tick: the phase, who holds control, the answers."""
        self._holder = holder
        for ack in acks:
            step = self._sent.pop(ack.request_id, None)
            if step is not None:
                self._answer(t, step, ack)
        if self.after_hold is None or self.gave_up:
            return
        if self._step == "watch" and phase is Phase.SAFE_HOLD:
            if self.recoveries >= MAX_RECOVERIES:
                self._give_up(f"held again after {MAX_RECOVERIES} recoveries", refused=False)
                return
            self.recoveries += 1
            self._step, self._due = "reset", t + self.recover_after_s

    def _recovery_command(self) -> m.Command | None:
        step = self._step
        if step not in ("reset", "arm", "start"):
            return None
        self._due = math.inf  # until the answer
        if step == "reset" and getattr(self, "_holder", None) != self.operator_id:
            step = "take_control"  # the console came back: take control again first
        self._n += 1
        ids = {"request_id": f"recover-{self._n}", "operator_id": self.operator_id,
               "session_id": SCRIPT_SESSION, "seq": RECOVERY_SEQ0 + self._n}
        cmd: m.Command
        if step == "take_control":
            cmd = m.TakeControl(**ids)
        elif step == "reset":
            cmd = m.Reset(**ids)
        elif step == "arm":
            assert self.after_hold is not None
            cmd = m.Arm(**ids, direction=None, mode=self.after_hold)
        else:
            cmd = m.Start(**ids)
        rid = ids["request_id"]
        self._sent[rid] = step  # type: ignore[index]
        return cmd

    def _answer(self, t: float, step: str, ack: m.Ack) -> None:
        self.log.append({"t_s": round(t, 3), "command": step, "accepted": ack.accepted, "text": ack.text})
        if ack.accepted:
            nxt = {"take_control": "reset", "reset": "arm", "arm": "start", "start": "watch"}[step]
            self._step = nxt
            self._due = t + RECOVER_STEP_S if nxt != "watch" else math.inf
            if step == "reset":
                self._resets = 0
            return
        if step in ("reset", "take_control"):
            self._resets += 1
            if self._resets >= RESET_TRIES:
                self._give_up(f"{step} refused {RESET_TRIES} times: {ack.text}", refused=False)
            else:
                self._step, self._due = "reset", t + RESET_RETRY_S
            return
        self._give_up(f"{step} refused: {ack.text}", refused=True)

    def _give_up(self, why: str, *, refused: bool) -> None:
        self.gave_up, self.gave_up_refused = why, refused
        self._step, self._due = "gave_up", math.inf


# ---------------------------------------------------------------- configuration and result


@dataclass(frozen=True)
class MissionConfig:
    robot: RobotProfile
    stairs: StairProfile
    direction: Direction
    seed: int = 0
    noise: str = "default"
    shock_mitigation: bool = True
    timeout_s: float = 180.0  # simulated time
    hold_linger_s: float = 0.0  # keep simulating this long after a safe hold (failure watch)
    failure_linger_s: float = 1.0  # after a failure, this long more so the peaks are measured whole
    script: tuple[ScriptStep, ...] | None = None  # None: default_script
    faults: tuple[Fault, ...] = ()
    heading_error_rad: float | None = None  # None: drawn from the seed (HEADING_SPREAD_DEG)
    trace_every: int = 0  # keep a telemetry sample every N ticks (0: none)
    after_hold: m.ArmMode | None = None  # recover from a hold: ArmMode.CONTINUE or RETREAT (None: the hold ends it)
    recover_after_s: float = RECOVER_AFTER_S  # the operator watches a hold this long before recovering
    # The flight the simulator builds when it differs from the one the operator enters
    # (``stairs``): another incline or pitch, other frictions. None: the entered one.
    sim_stairs: StairProfile | None = None
    # Engineering only (the envelope bench; no CLI flag or wire message sets it): False plans
    # with robot_agent.laws.plan.plan_physics_only, whose refusals are not enforced, to see
    # what the physics does on stairs the plan refuses.
    plan_checks: bool = True
    # A stairs_mismatch pause (the agent's stair check) ends the mission like a hold (outcome
    # "aborted", its words the reason). False: it goes on, for a script that corrects the
    # stairs and resumes.
    end_at_mismatch: bool = True
    # The agent's slipping condition (AgentCore(slip_detection=...)): off by default, experimental.
    slip_detection: bool = False


@dataclass
class MissionResult:
    outcome: Outcome
    reason: str
    failures: list[dict[str, Any]]
    phases: list[dict[str, Any]]
    duration_s: float
    peak_accel_g: float
    max_free_fall_mm: float
    max_abs_roll_deg: float
    max_abs_heading_error_deg: float
    final_pitch_deg: float
    realtime_factor: float
    # the agent's own slip and stair-mismatch detections: [{t_s, kind, phase, text}]
    detections: list[dict[str, Any]] = field(default_factory=list)
    hold_t_s: float | None = None  # when the safe hold latched, if it did
    cpu_realtime_factor: float = 0.0  # simulated s per s of this process's CPU (what one core can do)
    clearance_mm: float = float("nan")  # truth at the end: how far the whole outline is past the last edge
    trace: list[dict[str, float | str]] = field(default_factory=list)  # debugging only, not in as_dict
    acks: list[m.Ack] = field(default_factory=list)
    events: list[m.Event] = field(default_factory=list)
    # with faults or an after-hold recovery (FAULT_KEYS; None: neither was asked for)
    injected: list[dict[str, Any]] | None = None  # the faults: kind, t_s, arg
    holds: list[dict[str, Any]] | None = None  # every hold: t_s, reason, phase (the one it stopped), text
    pauses: list[dict[str, Any]] | None = None  # every automatic pause: t_s, reason, duration_s (None: not over)
    after_hold: dict[str, Any] | None = None  # the recovery: mode, steps, final place (null without one)

    def as_dict(self) -> dict[str, Any]:
        """:data:`RESULT_KEYS` (what ``stairpilot mission --json`` prints), followed by
        :data:`FAULT_KEYS` when the mission had faults or an after-hold recovery."""
        out = {k: getattr(self, k) for k in RESULT_KEYS}
        if self.injected is not None:
            out.update({k: getattr(self, k) for k in FAULT_KEYS})
        return out


def initial_heading_error(seed: int, noise: str) -> float:
    """Seeded initial heading error (rad): uniform within ±HEADING_SPREAD_DEG[noise]."""
    spread = math.radians(HEADING_SPREAD_DEG[noise])
    if spread == 0.0:
        return 0.0
    rng = np.random.default_rng((seed, 0x4E41))  # its own stream: the simulator's stays untouched
    return float(rng.uniform(-spread, spread))


# ---------------------------------------------------------------- the runner


Tap = Callable[[m.SensorFrame | None, OperatorInputs, float, m.ActuatorCommand], None]


def run_mission(cfg: MissionConfig, *, tap: Tap | None = None) -> MissionResult:
    """Run one mission in lockstep; see the module docstring.

    ``tap(frame, inputs, t, command)``, if given, sees every core step (benchmarks
    record a mission with it to replay its parts alone)."""
    if cfg.noise not in HEADING_SPREAD_DEG:
        raise ValueError(f"noise {cfg.noise!r} unknown; allowed: {', '.join(HEADING_SPREAD_DEG)}")
    wall0, cpu0 = time.perf_counter(), time.process_time()
    robot = cfg.robot
    built = cfg.sim_stairs if cfg.sim_stairs is not None else cfg.stairs
    sim = Simulator(robot, built, seed=cfg.seed, noise=cfg.noise)
    heading = cfg.heading_error_rad if cfg.heading_error_rad is not None else initial_heading_error(cfg.seed, cfg.noise)
    placement = "ascend" if cfg.direction is Direction.ASCEND else "descend"
    frame = sim.reset(cfg.seed, placement=placement, heading_error_rad=heading,
                      flipper_rad=robot.controller.folded_start)
    for f in cfg.faults:
        if isinstance(f, ImuDropout):
            sim.inject_imu_dropout(f.t_s, f.duration_s)
        elif isinstance(f, NonFiniteImu):
            sim.inject_imu_nonfinite(f.t_s)
    frame_faults = FrameFaults(cfg.faults)
    stalls = sorted((f for f in cfg.faults if isinstance(f, AgentStall)), key=lambda f: f.t_s)
    script = cfg.script if cfg.script is not None else default_script(cfg.stairs, cfg.direction)
    op = ScriptedOperator(script, cfg.faults, OPERATOR_ID, ROBOT_ID, cfg.after_hold, cfg.recover_after_s)
    core = AgentCore(robot, robot_id=ROBOT_ID, shock_mitigation=cfg.shock_mitigation, stamps_on_agent_clock=True,
                     slip_detection=cfg.slip_detection,
                     planner=plan if cfg.plan_checks else plan_physics_only)

    phases: list[dict[str, Any]] = [{"phase": core.phase.value, "t_s": 0.0}]
    acks: list[m.Ack] = []
    events: list[m.Event] = []
    holds: list[dict[str, Any]] = []
    pauses: list[dict[str, Any]] = []
    trace: list[dict[str, float | str]] = []
    max_roll = max_heading = 0.0
    judge = MissionJudge(cfg.timeout_s, cfg.hold_linger_s, cfg.failure_linger_s, recovering=cfg.after_hold is not None)
    t = 0.0
    tick = 0
    script_ids = {s.command.request_id for s in script}
    faulty = frame_faults.active  # else frames pass straight through
    frame = frame_faults(frame, t) if faulty else frame
    inputs = op.inputs(t)
    cmd = core.step(frame, inputs, t)
    if tap is not None:
        tap(frame, inputs, t, cmd)
    climbing_phase = core.phase
    stalled_since: float | None = None
    stalled_frames: list[m.SensorFrame] = []
    stalled_inputs: list[OperatorInputs] = []
    stepped = True
    while True:
        phase = core.phase
        if stepped:
            for ack in core.acks:
                acks.append(ack)
                if not ack.accepted and ack.request_id in script_ids:
                    judge.refused(ack.text)
            for ev in core.events:
                events.append(ev)
                if ev.kind is m.EventKind.PHASE and ev.phase.value != phases[-1]["phase"]:
                    phases.append({"phase": ev.phase.value, "t_s": round(ev.stamp_s, 3)})
                if ev.kind is m.EventKind.HOLD:
                    holds.append({"t_s": round(ev.stamp_s, 3), "reason": ev.code, "phase": climbing_phase.value,
                                  "text": ev.text})
                elif ev.kind is m.EventKind.PAUSE:
                    _note_pause(pauses, ev)
            op.observe(t, phase, core.state.authority.holder, core.acks)
            if op.gave_up:
                judge.gave_up(t, op.gave_up, refused=op.gave_up_refused)
            if phase is not Phase.SAFE_HOLD:  # the phase a hold stops: the climb's (also when paused)
                climbing_phase = core.state.fsm.climb_phase if phase is Phase.PAUSED and \
                    core.state.fsm.climb_phase is not None else phase
            held, completed = phase is Phase.SAFE_HOLD, phase is Phase.COMPLETED
            # a stairs_mismatch pause (the agent's stair check) ends the mission like a hold
            mismatch = phase is Phase.PAUSED and cfg.end_at_mismatch and cfg.after_hold is None \
                and core.state.fsm.paused_by is m.PauseReason.STAIRS_MISMATCH
            if held or completed or mismatch:  # else observe has nothing to note: the text only then
                sup = core.state.supervisor
                judge.observe(t, held=held or mismatch,
                              hold_text=f"paused: stairs_mismatch ({core.detections[-1]['text']})" if mismatch
                              else f"safe hold: {sup.reason.value} ({sup.detail})",
                              completed=completed)
        if sim.failure_count and judge.outcome not in ("failed", "refused"):  # copied once there is one
            judge.failures(t, [_seen(f) for f in sim.failures()])
        if judge.over(t, phase.value):
            break
        if tick % TRUTH_EVERY == 0:
            roll, heading = sim.roll_and_heading()  # Truth's two fields, without the rest
            max_roll = max(max_roll, abs(roll))
            max_heading = max(max_heading, abs(heading))
            if cfg.trace_every and tick % cfg.trace_every == 0:
                trace.append(_trace_row(core, sim.truth()))
        frame = sim.step(cmd)
        t = sim.t
        if faulty:
            frame = frame_faults(frame, t)
        tick += 1
        inputs = op.inputs(t)
        if stalls and stalls[0].t_s <= t + 1e-9 < stalls[0].t_s + stalls[0].duration_s:
            # the agent stalls: the simulator runs on with the last command; what arrives waits
            if stalled_since is None:
                stalled_since = t
            if frame is not None:
                stalled_frames.append(frame)
            stalled_inputs.append(inputs)
            stepped = False
            continue
        late = 0.0
        if stalled_since is not None:  # the first tick after the stall: it started that late
            late = t - stalled_since
            if frame is not None:
                stalled_frames.append(frame)
            for f in stalled_frames[:-1]:  # every sample reaches the filters, as in the node
                core.estimator.update(f)
            frame = stalled_frames[-1] if stalled_frames else None
            inputs = _merged(stalled_inputs + [inputs], ROBOT_ID)
            stalled_since, stalled_frames, stalled_inputs = None, [], []
            stalls.pop(0)
        cmd = core.step(frame, inputs, t, loop_overrun=late > 0.0, loop_late_s=late)
        if tap is not None:
            tap(frame, inputs, t, cmd)
        stepped = True
    truth = sim.truth()
    max_roll = max(max_roll, abs(truth.roll_rad))
    max_heading = max(max_heading, abs(truth.heading_rad))
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    assert judge.outcome is not None
    faulted = bool(cfg.faults) or cfg.after_hold is not None
    return MissionResult(
        outcome=judge.outcome,
        reason=judge.reason,
        failures=[{"mode": f.mode, "t_s": round(f.t_s, 3), "detail": f.detail} for f in sim.failures()],
        phases=phases,
        duration_s=round(t, 3),
        peak_accel_g=round(truth.accel_peak_g, 3),
        max_free_fall_mm=round(truth.free_fall_m * 1000.0, 1),
        max_abs_roll_deg=round(math.degrees(max_roll), 2),
        max_abs_heading_error_deg=round(math.degrees(max_heading), 2),
        final_pitch_deg=round(math.degrees(truth.pitch_rad), 2),
        realtime_factor=round(t / wall, 1) if wall > 0 else 0.0,
        detections=list(core.detections),
        cpu_realtime_factor=round(t / cpu, 1) if cpu > 0 else 0.0,
        hold_t_s=judge.hold_t_s,
        clearance_mm=round(clearance_past_last_edge(robot, built, cfg.direction, truth) * 1000.0, 1),
        trace=trace,
        acks=acks,
        events=events,
        injected=[describe(f) for f in cfg.faults] if faulted else None,
        holds=holds if faulted else None,
        pauses=pauses if faulted else None,
        after_hold=_after_hold(cfg, op, truth, phases) if faulted and cfg.after_hold is not None else None,
    )


def _merged(many: list[OperatorInputs], robot_id: str) -> OperatorInputs:
    """What queued up during a stall, as one tick's inputs (the newest manual setpoint wins)."""
    commands = tuple(c for i in many for c in i.commands)
    beats = tuple(b for i in many for b in i.heartbeats)
    manual = next((i.manual for i in reversed(many) if i.manual is not None), None)
    if not commands and not beats and manual is None:
        return NO_INPUTS
    return OperatorInputs(commands=commands, heartbeats=beats, manual=manual, robot_id=robot_id)


def _note_pause(pauses: list[dict[str, Any]], ev: m.Event) -> None:
    """A pause event: the start of one (``paused: …``) or the end of the last (``pause over …``)."""
    if ev.text.startswith("paused"):
        pauses.append({"t_s": round(ev.stamp_s, 3), "reason": ev.code, "duration_s": None})
    elif pauses and pauses[-1]["duration_s"] is None:
        pauses[-1]["duration_s"] = round(ev.stamp_s - pauses[-1]["t_s"], 3)


def landing_place(robot: RobotProfile, stairs: StairProfile, truth: Any) -> tuple[str, float]:
    """Ground truth: where the whole robot stands — "lower_landing" (outline before the first
    riser), "upper_landing" (past the top edge) or "flight" — and by how much (m; for the
    flight, the negative of the shorter way off it)."""
    pose = Pose(truth.x_m, truth.z_m, truth.pitch_rad)
    xs = [p[0] for p in outline_world(robot, truth.flipper_front_rad, truth.flipper_rear_rad, pose, 24)]
    lower, upper = -max(xs), min(xs) - edge(stairs, stairs.steps)[0]
    if lower >= 0.0:
        return "lower_landing", lower
    if upper >= 0.0:
        return "upper_landing", upper
    return "flight", max(lower, upper)


def _after_hold(cfg: MissionConfig, op: ScriptedOperator, truth: Any, phases: list[dict[str, Any]]) -> dict[str, Any]:
    place, clearance = landing_place(cfg.robot, cfg.stairs, truth)
    start = "lower_landing" if cfg.direction is Direction.ASCEND else "upper_landing"
    goal = start if cfg.after_hold is m.ArmMode.RETREAT else ("upper_landing" if start == "lower_landing"
                                                              else "lower_landing")
    level = abs(truth.pitch_rad) <= cfg.robot.controller.e_p
    assert cfg.after_hold is not None
    return {
        "mode": cfg.after_hold.value,
        "recoveries": op.recoveries,
        "steps": op.log,
        "gave_up": op.gave_up,
        "final_place": place,
        "goal": goal,
        "place_clearance_mm": round(clearance * 1000.0, 1),
        "level": level,
        "reached": place == goal and level and phases[-1]["phase"] == Phase.COMPLETED.value,
    }


def clearance_past_last_edge(robot: RobotProfile, stairs: StairProfile, direction: Direction, truth: Any) -> float:
    """Ground truth (m): how far the robot's whole side outline lies beyond the last edge
    it had to pass — the top edge ascending, the first riser (x = 0) descending.
    Negative while any part of the robot is still over the flight."""
    pose = Pose(truth.x_m, truth.z_m, truth.pitch_rad)
    xs = [p[0] for p in outline_world(robot, truth.flipper_front_rad, truth.flipper_rear_rad, pose, 24)]
    if direction is Direction.ASCEND:
        return min(xs) - edge(stairs, stairs.steps)[0]
    return -max(xs)


def _seen(failure: Any) -> FailureSeen:
    return FailureSeen(str(failure.mode), failure.t_s, failure.detail)


def _trace_row(core: AgentCore, tr: Any) -> dict[str, float | str]:
    est, refs = core.estimate, core.refs
    return {
        "t": round(tr.t_s, 3), "phase": core.phase.value, "x": round(tr.x_m, 3), "z": round(tr.z_m, 3),
        "pitch": round(math.degrees(tr.pitch_rad), 1), "est_pitch": round(math.degrees(est.pitch_rad), 1),
        "ff": round(math.degrees(tr.flipper_front_rad), 1), "fr": round(math.degrees(tr.flipper_rear_rad), 1),
        "ref_f": round(math.degrees(refs.front), 1) if refs else float("nan"),
        "ref_r": round(math.degrees(refs.rear), 1) if refs else float("nan"),
        "dist": round(est.distance_m, 3), "travel": round(tr.travel_m, 3),
        "heading": round(math.degrees(tr.heading_rad), 2), "accel": round(tr.accel_filtered_g, 2),
        "region": tr.region,
    }
