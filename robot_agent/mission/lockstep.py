"""The lockstep mission runner: the simulator wired straight to the agent core.

No zenoh, no wall clock: one simulator step (one IMU period) then one core
step, with a scripted operator who takes control, sets the stairs, arms and
starts as a person at the console would, and sends a heartbeat every 0.1 s.
Deterministic from the seed. Stops at completed, at a safe hold (after an
optional linger, to watch what happens while held), at a ground-truth failure
(``sim.failures()``) or at the timeout.

    result = run_mission(MissionConfig(robot, stairs, Direction.ASCEND, seed=3))
    result.outcome, result.as_dict()

Faults are injected at given simulated times: :class:`ImuDropout`,
:class:`HeartbeatStop`, :class:`AbortAt`, :class:`NonFiniteImu`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from robot_agent.core.agent_core import NO_INPUTS, AgentCore, OperatorInputs
from robot_agent.drivers.sim import Simulator
from robot_agent.laws.plan import plan, plan_physics_only
from robot_agent.mission.judge import FailureSeen, MissionJudge, Outcome
from shared import messages as m
from shared.messages import Direction, Phase
from shared.profiles import RobotProfile, StairProfile
from shared.robot_geometry import Pose, outline_world
from shared.stair_geometry import edge

RESULT_KEYS = (
    "outcome", "reason", "failures", "phases", "duration_s", "peak_accel_g", "max_free_fall_mm",
    "max_abs_roll_deg", "max_abs_heading_error_deg", "final_pitch_deg", "realtime_factor",
)
HEARTBEAT_PERIOD_S = 0.1
# Initial heading error, uniform within ± this (deg) per noise preset.
HEADING_SPREAD_DEG = {"none": 0.0, "default": 5.0, "harsh": 8.0}
OPERATOR_ID = "operator"
ROBOT_ID = "sim"
TRUTH_EVERY = 4  # sample roll and heading truth every 4 ticks (50 Hz): they change slowly


# ---------------------------------------------------------------- faults


@dataclass(frozen=True)
class ImuDropout:
    """No sensor frame arrives in [t_s, t_s + duration_s)."""

    t_s: float
    duration_s: float


@dataclass(frozen=True)
class HeartbeatStop:
    """The operator's console stops sending heartbeats from t_s on."""

    t_s: float


@dataclass(frozen=True)
class AbortAt:
    """The operator sends abort at t_s."""

    t_s: float


@dataclass(frozen=True)
class NonFiniteImu:
    """The first frame sampled at or after t_s carries NaN IMU values."""

    t_s: float


Fault = ImuDropout | HeartbeatStop | AbortAt | NonFiniteImu


# ---------------------------------------------------------------- the scripted operator


@dataclass(frozen=True)
class ScriptStep:
    """Send ``command`` at the first tick at or after t_s (s)."""

    t_s: float
    command: m.Command


def default_script(stairs: StairProfile, direction: Direction, operator_id: str = OPERATOR_ID,
                   start_s: float = 1.0) -> tuple[ScriptStep, ...]:
    """Take control and set the stairs at 0 s, arm at half ``start_s``, start at ``start_s``."""
    rid = iter(f"{operator_id}-{i}" for i in range(1000))
    return (
        ScriptStep(0.0, m.TakeControl(request_id=next(rid), operator_id=operator_id)),
        ScriptStep(0.0, m.SetStairs(request_id=next(rid), operator_id=operator_id, incline_rad=stairs.incline,
                                    pitch_m=stairs.pitch, steps=stairs.steps)),
        ScriptStep(start_s / 2.0, m.Arm(request_id=next(rid), operator_id=operator_id, direction=direction)),
        ScriptStep(start_s, m.Start(request_id=next(rid), operator_id=operator_id)),
    )


class ScriptedOperator:
    """Hands the core what an operator would send, tick by tick."""

    def __init__(self, script: Sequence[ScriptStep], faults: Sequence[Fault], operator_id: str,
                 robot_id: str) -> None:
        steps = list(script) + [ScriptStep(f.t_s, m.Abort(request_id=f"abort-{i}", operator_id=operator_id))
                                for i, f in enumerate(faults) if isinstance(f, AbortAt)]
        self.pending = sorted(steps, key=lambda s: s.t_s)
        stops = [f.t_s for f in faults if isinstance(f, HeartbeatStop)]
        self.heartbeat_stop = min(stops) if stops else math.inf
        self.operator_id, self.robot_id = operator_id, robot_id
        self.next_beat = 0.0
        self.beats = 0

    def inputs(self, t: float) -> OperatorInputs:
        eps = 1e-9
        due = []
        while self.pending and self.pending[0].t_s <= t + eps:
            due.append(self.pending.pop(0).command)
        beats: tuple[m.Heartbeat, ...] = ()
        if t + eps >= self.next_beat and t < self.heartbeat_stop - eps:
            beats = (m.Heartbeat(operator_id=self.operator_id, seq=self.beats, stamp_s=t),)
            self.beats += 1
            self.next_beat += HEARTBEAT_PERIOD_S
        if not due and not beats:
            return NO_INPUTS  # most ticks: nothing arrives
        return OperatorInputs(commands=tuple(due), heartbeats=beats, robot_id=self.robot_id)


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
    # The flight the simulator builds when it differs from the one the operator enters
    # (``stairs``): another incline or pitch, other frictions. None: the entered one.
    sim_stairs: StairProfile | None = None
    # Engineering only (the envelope bench; no CLI flag or wire message sets it): False plans
    # with robot_agent.laws.plan.plan_physics_only, whose refusals are not enforced, to see
    # what the physics does on stairs the plan refuses.
    plan_checks: bool = True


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
    hold_t_s: float | None = None  # when the safe hold latched, if it did
    cpu_realtime_factor: float = 0.0  # simulated s per s of this process's CPU (what one core can do)
    clearance_mm: float = float("nan")  # truth at the end: how far the whole outline is past the last edge
    trace: list[dict[str, float | str]] = field(default_factory=list)  # debugging only, not in as_dict
    acks: list[m.Ack] = field(default_factory=list)
    events: list[m.Event] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        """Exactly :data:`RESULT_KEYS` (what ``stairpilot mission --json`` prints)."""
        return {k: getattr(self, k) for k in RESULT_KEYS}


def initial_heading_error(seed: int, noise: str) -> float:
    """Seeded initial heading error (rad): uniform within ±HEADING_SPREAD_DEG[noise]."""
    spread = math.radians(HEADING_SPREAD_DEG[noise])
    if spread == 0.0:
        return 0.0
    rng = np.random.default_rng((seed, 0x4E41))  # its own stream: the simulator's stays untouched
    return float(rng.uniform(-spread, spread))


# ---------------------------------------------------------------- the runner


def run_mission(cfg: MissionConfig) -> MissionResult:
    """Run one mission in lockstep; see the module docstring."""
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
    script = cfg.script if cfg.script is not None else default_script(cfg.stairs, cfg.direction)
    op = ScriptedOperator(script, cfg.faults, OPERATOR_ID, ROBOT_ID)
    core = AgentCore(robot, robot_id=ROBOT_ID, shock_mitigation=cfg.shock_mitigation,
                     planner=plan if cfg.plan_checks else plan_physics_only)

    phases: list[dict[str, Any]] = [{"phase": core.phase.value, "t_s": 0.0}]
    acks: list[m.Ack] = []
    events: list[m.Event] = []
    trace: list[dict[str, float | str]] = []
    max_roll = max_heading = 0.0
    judge = MissionJudge(cfg.timeout_s, cfg.hold_linger_s, cfg.failure_linger_s)
    t = 0.0
    tick = 0
    script_ids = {s.command.request_id for s in script}
    cmd = core.step(frame, op.inputs(t), t)
    while True:
        for ack in core.acks:
            acks.append(ack)
            if not ack.accepted and ack.request_id in script_ids:
                judge.refused(ack.text)
        for ev in core.events:
            events.append(ev)
            if ev.kind is m.EventKind.PHASE and ev.phase.value != phases[-1]["phase"]:
                phases.append({"phase": ev.phase.value, "t_s": round(ev.stamp_s, 3)})
        sup = core.state.supervisor
        judge.observe(t, held=core.phase is Phase.SAFE_HOLD, hold_text=f"safe hold: {sup.reason.value} ({sup.detail})",
                      completed=core.phase is Phase.COMPLETED)
        if judge.outcome not in ("failed", "refused"):
            judge.failures(t, [_seen(f) for f in sim.failures()])
        if judge.over(t, core.phase.value):
            break
        if tick % TRUTH_EVERY == 0:
            tr = sim.truth()
            max_roll = max(max_roll, abs(tr.roll_rad))
            max_heading = max(max_heading, abs(tr.heading_rad))
            if cfg.trace_every and tick % cfg.trace_every == 0:
                trace.append(_trace_row(core, tr))
        frame = sim.step(cmd)
        t = sim.t
        tick += 1
        cmd = core.step(frame, op.inputs(t), t)
    truth = sim.truth()
    max_roll = max(max_roll, abs(truth.roll_rad))
    max_heading = max(max_heading, abs(truth.heading_rad))
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    assert judge.outcome is not None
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
        cpu_realtime_factor=round(t / cpu, 1) if cpu > 0 else 0.0,
        hold_t_s=judge.hold_t_s,
        clearance_mm=round(clearance_past_last_edge(robot, built, cfg.direction, truth) * 1000.0, 1),
        trace=trace,
        acks=acks,
        events=events,
    )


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
