"""Operator commands → Ack (docs/autonomy.md, "Commands").

Pure: :func:`handle` takes the agent's state, one command and what the tick
knows, and returns the new state, the Ack and the notes the core turns into
events. A refused command returns the very same state object: it changes
nothing. Authority (robot_agent.core.authority) is checked first: moving commands
only from the holder, abort and pause from anyone. An abort wins over every
other command in its tick, whatever the order in which they arrived.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

import msgspec
from msgspec.structs import replace

from robot_agent.core import authority as auth
from robot_agent.core import fsm
from robot_agent.core import recovery
from robot_agent.core.fsm import Course, FsmState, Trigger
from robot_agent.core.recovery import HeldClimb
from robot_agent.laws.plan import Plan, merged_preview, plan
from robot_agent.core.supervisor import (
    SupervisorInputs,
    SupervisorLimits,
    SupervisorState,
    motion_allowed,
    request_reset,
    reset_refusal,
)
from shared import messages as m
from shared.messages import AT_REST_PHASES, Ack, ArmMode, Direction, EventKind, PauseReason, Phase, PlanPreview, RefusalCode
from shared.profiles import ProfileError, RobotProfile, StairProfile, stairs_from_values


class AgentState(msgspec.Struct, frozen=True):
    """Everything the commands may change. ``AgentState()`` is the start."""

    fsm: FsmState = msgspec.field(default_factory=FsmState)
    supervisor: SupervisorState = msgspec.field(default_factory=SupervisorState)
    authority: auth.Authority = msgspec.field(default_factory=auth.Authority)
    stairs: StairProfile | None = None  # accepted by set_stairs
    course: Course | None = None  # the armed plan; None when disarmed
    plans: dict[Direction, Plan] | None = None  # both directions' plans of the stairs (set_stairs)
    held: HeldClimb | None = None  # the climb a reset hold stopped on the flight: continue / retreat from it


class StairsPlan(msgspec.Struct, frozen=True):
    """What set_stairs computes from its values alone (:func:`plan_stairs`): the stairs and both
    directions' plans, or why the values make no stairs. Pure and picklable, so an edge may
    compute it ahead, off the control tick (the agent node does, in a worker process), and
    hand it in with the command (``OperatorInputs.plans``)."""

    incline_rad: float
    pitch_m: float
    steps: int
    stairs: StairProfile | None = None
    plans: dict[Direction, Plan] | None = None
    error: str = ""  # the ProfileError's text when the values make no stairs

    def answers(self, cmd: m.SetStairs) -> bool:
        """Planned for exactly this command's values (the edge plans for its one robot)."""
        return (self.incline_rad, self.pitch_m, self.steps) == (cmd.incline_rad, cmd.pitch_m, cmd.steps)


def plan_stairs(robot: RobotProfile, incline_rad: float, pitch_m: float, steps: int,
                planner: Callable[[RobotProfile, StairProfile, Direction], Plan] = plan) -> StairsPlan:
    """The stairs of set_stairs' values and both directions' plans (10-50 ms: the long part of
    set_stairs). Values that make no stairs give the reason instead."""
    try:
        stairs = stairs_from_values(math.degrees(incline_rad), pitch_m * 1000.0, steps, name="operator")
    except ProfileError as exc:
        return StairsPlan(incline_rad, pitch_m, steps, error=str(exc))
    return StairsPlan(incline_rad, pitch_m, steps, stairs,
                      {d: planner(robot, stairs, d) for d in (Direction.ASCEND, Direction.DESCEND)})


class Tick(msgspec.Struct, frozen=True):
    """What a command may look at in this tick (agent clock, SI)."""

    t_s: float
    robot: RobotProfile
    limits: SupervisorLimits
    sup_inputs: SupervisorInputs  # this tick's, as given to supervise (a reset uses the same)
    pitch_rad: float
    roll_rad: float
    distance_m: float  # odometry, signed
    sensors_problem: str = ""  # why the sensors are unusable for arming, "" when fresh and valid
    abort_this_tick: bool = False
    shock_mitigation: bool = True
    plans: tuple[StairsPlan, ...] = ()  # set_stairs plans computed ahead by the edge
    # how stairs are planned: robot_agent.laws.plan.plan, always, on the agent; only the
    # lockstep runner's physics-only mode (the envelope bench) passes plan_physics_only
    planner: Callable[[RobotProfile, StairProfile, Direction], Plan] = plan


class Note(NamedTuple):
    """Something for the event stream."""

    kind: EventKind
    text: str
    code: str = ""


Outcome = tuple[AgentState, Ack, list[Note]]


def tag_of(cmd: object) -> str:
    cfg = getattr(type(cmd), "__struct_config__", None)
    tag = getattr(cfg, "tag", None)
    return tag if isinstance(tag, str) else type(cmd).__name__


def _ack(cmd: object, accepted: bool, code: RefusalCode, text: str, plan_: PlanPreview | None = None) -> Ack:
    request_id = getattr(cmd, "request_id", "")
    return Ack(request_id=request_id if isinstance(request_id, str) else "", command=tag_of(cmd)[:64],
               accepted=accepted, code=code, text=text, plan=plan_)


def refuse(state: AgentState, cmd: object, code: RefusalCode, text: str,
           plan_: PlanPreview | None = None) -> Outcome:
    """The refusal: the same state, an Ack with the code, a refusal event."""
    return state, _ack(cmd, False, code, text, plan_), [Note(EventKind.REFUSAL, text, code.value)]


def accept(state: AgentState, cmd: object, text: str, notes: list[Note] | None = None,
           plan_: PlanPreview | None = None) -> Outcome:
    return state, _ack(cmd, True, RefusalCode.NONE, text, plan_), notes or []


def _to(state: AgentState, trigger: Trigger, tick: Tick, why: str,
        direction: Direction | None = None, **kw: object) -> tuple[AgentState, Note]:
    new_fsm = fsm.fire(state.fsm, trigger, tick.t_s, tick.distance_m, direction, **kw)  # type: ignore[arg-type]
    course = state.course if new_fsm.armed else None
    note = Note(EventKind.PHASE, f"{state.fsm.phase.value} → {new_fsm.phase.value}: {why}")
    return replace(state, fsm=new_fsm, course=course), note


def _deg(rad: float) -> str:
    return f"{math.degrees(rad):.1f}°"


# ---------------------------------------------------------------- set stairs


def _set_stairs(state: AgentState, cmd: m.SetStairs, tick: Tick) -> Outcome:
    correcting = state.fsm.phase is Phase.PAUSED and state.fsm.paused_by is PauseReason.STAIRS_MISMATCH
    if state.fsm.phase not in AT_REST_PHASES and not correcting:
        return refuse(state, cmd, RefusalCode.NOT_IDLE,
                      f"set_stairs refused: the stairs can only change at rest (idle or completed), "
                      f"not in {state.fsm.phase.value}")
    values = (cmd.incline_rad, cmd.pitch_m)
    if not all(isinstance(v, (int, float)) and math.isfinite(v) for v in values):
        return refuse(state, cmd, RefusalCode.INVALID_STAIRS,
                      f"set_stairs refused: incline {cmd.incline_rad!r} rad and pitch {cmd.pitch_m!r} m "
                      "must be finite numbers")
    # plans made ahead by the edge are the agent's planner's; another (the envelope bench's
    # physics-only mode, lockstep only) plans here
    ready = next((p for p in tick.plans if p.answers(cmd)), None) if tick.planner is plan else None
    planned = ready if ready is not None else plan_stairs(tick.robot, cmd.incline_rad, cmd.pitch_m, cmd.steps,
                                                          tick.planner)
    if planned.stairs is None or planned.plans is None:
        return refuse(state, cmd, RefusalCode.INVALID_STAIRS, f"set_stairs refused: {planned.error}")
    stairs = planned.stairs
    up, down = planned.plans[Direction.ASCEND], planned.plans[Direction.DESCEND]
    preview = merged_preview(up, down)
    shown = f"θs {_deg(stairs.incline)}, p {stairs.pitch * 1000:.0f} mm, n {stairs.steps}"
    if not preview.feasible:
        return refuse(state, cmd, RefusalCode.INVALID_STAIRS,
                      f"set_stairs refused ({shown}): " + "; ".join(preview.reasons), preview)
    ways = [d.value for d, p in ((Direction.ASCEND, up), (Direction.DESCEND, down)) if p.feasible]
    text = f"stairs set ({shown}); feasible to {' and '.join(ways)}"
    if len(ways) == 1:
        text += "; " + "; ".join(preview.reasons)
    plans = {Direction.ASCEND: up, Direction.DESCEND: down}
    if correcting:  # the stair check paused the climb: the course takes the corrected stairs, progress kept
        assert state.course is not None and state.fsm.direction is not None
        planned = plans[state.fsm.direction]
        if not planned.feasible:
            return refuse(state, cmd, RefusalCode.INVALID_STAIRS,
                          f"set_stairs refused ({shown}): {state.fsm.direction.value} not feasible: "
                          + "; ".join(planned.reasons), preview)
        course = fsm.course_for(tick.robot, planned, state.course.shock_mitigation)
        text = f"stairs corrected ({shown}) in the paused {state.fsm.climb_phase.value if state.fsm.climb_phase else ''}" \
               f"; resume to go on"
        return accept(replace(state, stairs=stairs, plans=plans, course=course, held=None), cmd, text,
                      [Note(EventKind.INFO, text)], preview)
    held = state.held
    if held is not None and (held.course.plan.incline, held.course.plan.pitch, held.course.plan.steps) != (
            stairs.incline, stairs.pitch, stairs.steps):
        held = None
        text += "; the held climb is forgotten (other stairs): continue and retreat are off"
    return accept(replace(state, stairs=stairs, plans=plans, held=held), cmd, text, [Note(EventKind.INFO, text)],
                  preview)


# ---------------------------------------------------------------- arm, start, pause, resume


def _level_problem(tick: Tick) -> str:
    tol = tick.robot.arming_tilt_limit()  # the floor's tolerance plus a believable IMU bias
    parts = [f"|{name}| {_deg(abs(v))} beyond {_deg(tol)}"
             for name, v in (("pitch", tick.pitch_rad), ("roll", tick.roll_rad)) if not abs(v) <= tol]
    return ", ".join(parts)


def _arm(state: AgentState, cmd: m.Arm, tick: Tick) -> Outcome:
    if cmd.mode is ArmMode.START:
        return _arm_start(state, cmd, tick)
    return _arm_recovery(state, cmd, tick)


def _at_rest_problems(state: AgentState) -> list[tuple[RefusalCode, str]]:
    problems: list[tuple[RefusalCode, str]] = []
    if state.fsm.phase not in AT_REST_PHASES:
        problems.append((RefusalCode.NOT_IDLE, f"the robot is in {state.fsm.phase.value}, not idle"))
    if not motion_allowed(state.supervisor):
        sup = state.supervisor
        problems.append((RefusalCode.HOLD_ACTIVE, "the supervisor holds the robot"
                         + (f" ({sup.reason.value})" if sup.holding else
                            f" (paused: {sup.pause.value})" if sup.pausing else
                            " until it has seen the robot disarmed after the reset")))
    return problems


def _arm_start(state: AgentState, cmd: m.Arm, tick: Tick) -> Outcome:
    if cmd.direction is None:
        return refuse(state, cmd, RefusalCode.MALFORMED, "arm start refused: a direction (ascend or descend) is needed")
    problems = _at_rest_problems(state)
    planned: Plan | None = None
    if state.stairs is None:
        problems.append((RefusalCode.NO_STAIRS, "no stairs are set (send set_stairs first)"))
    else:
        cached = state.plans.get(cmd.direction) if state.plans is not None else None
        planned = cached if cached is not None else tick.planner(tick.robot, state.stairs, cmd.direction)
        if not planned.feasible:
            problems.append((RefusalCode.INVALID_STAIRS, "; ".join(planned.reasons)))
    if tick.sensors_problem:
        problems.append((RefusalCode.SENSORS_STALE, tick.sensors_problem))
    level = _level_problem(tick)
    if level and state.held is not None:
        modes = " or ".join(mo.value for mo in recovery.offered(state.held, state.plans))
        problems.append((RefusalCode.NOT_LEVEL, f"on the flight (pitch {math.degrees(tick.pitch_rad):+.1f}°): "
                         f"arm {modes}"))
    elif level:
        problems.append((RefusalCode.NOT_LEVEL, f"not level: {level}"))
    if problems:
        text = f"arm {cmd.direction.value} refused: " + "; ".join(t for _c, t in problems)
        return refuse(state, cmd, problems[0][0], text)
    assert planned is not None
    course = fsm.course_for(tick.robot, planned, tick.shock_mitigation)
    new, note = _to(replace(state, course=course), Trigger.ARM, tick, f"armed to {cmd.direction.value}",
                    cmd.direction)
    text = f"armed to {cmd.direction.value}; send start within {tick.robot.supervisor.auto_disarm:.0f} s"
    if state.held is not None:
        text += "; the held climb is forgotten (a new climb from this landing)"
        new = replace(new, held=None)
    return accept(new, cmd, text, [note])


def _arm_recovery(state: AgentState, cmd: m.Arm, tick: Tick) -> Outcome:
    """Arm continue or retreat: pre-arm checks that fit a robot on the slope."""
    mode, held = cmd.mode, state.held
    problems = _at_rest_problems(state)
    direction: Direction | None = None
    if held is None:
        problems.append((RefusalCode.NO_RECOVERY, f"nothing to {mode.value}: no climb was held on the flight "
                         "(on a landing, arm start)"))
    else:
        direction = recovery.direction_for(held, mode)
        if cmd.direction is not None and cmd.direction is not direction:
            problems.append((RefusalCode.NO_RECOVERY, f"{mode.value} of the held {held.direction.value} drives "
                             f"to {direction.value}, not {cmd.direction.value}"))
    if tick.sensors_problem:
        problems.append((RefusalCode.SENSORS_STALE, tick.sensors_problem))
    attitude = _attitude_problem(tick)
    if attitude:
        problems.append((RefusalCode.NOT_LEVEL, f"attitude beyond the limits: {attitude}"))
    if held is not None:
        place = recovery.place_problem(held, tick.distance_m, tick.pitch_rad)
        if place:
            problems.append((RefusalCode.NO_RECOVERY, place))
    planned = None
    if held is not None and not problems:
        planned = recovery.plan_entry(held, mode, tick.robot, state.plans, tick.distance_m, tick.shock_mitigation)
        if isinstance(planned, str):
            problems.append((RefusalCode.INVALID_STAIRS, planned))
    if problems:
        text = f"arm {mode.value} refused: " + "; ".join(t for _c, t in problems)
        return refuse(state, cmd, problems[0][0], text)
    assert held is not None and direction is not None and planned is not None and not isinstance(planned, str)
    course, entry = planned
    why = f"armed to {mode.value} ({direction.value}): {entry.phase.value}, {entry.why}"
    new, note = _to(replace(state, course=course), Trigger.ARM, tick, why, direction, entry=entry)
    return accept(new, cmd, f"{why}; send start within {tick.robot.supervisor.auto_disarm:.0f} s", [note])


def _attitude_problem(tick: Tick) -> str:
    lim = tick.limits
    parts = [f"|{name}| {_deg(abs(v))} beyond {_deg(limit)}"
             for name, v, limit in (("pitch", tick.pitch_rad, lim.pitch_limit_rad),
                                    ("roll", tick.roll_rad, lim.roll_limit_rad)) if not abs(v) <= limit]
    return ", ".join(parts)


def _start(state: AgentState, cmd: m.Start, tick: Tick) -> Outcome:
    if not fsm.may_fire(state.fsm, Trigger.START):
        return refuse(state, cmd, RefusalCode.NOT_ARMED,
                      f"start refused: the robot is in {state.fsm.phase.value}, not armed")
    if not motion_allowed(state.supervisor):
        _code, why = _at_rest_problems(replace(state, fsm=FsmState()))[0]
        return refuse(state, cmd, RefusalCode.HOLD_ACTIVE, f"start refused: {why}")
    entry = state.fsm.entry
    if entry is not None:  # a continue or retreat: the held climb is taken up now
        new, note = _to(replace(state, held=None), Trigger.START, tick, f"started to {entry.mode.value}: {entry.why}")
        settle = "; tracks wait until the flippers are set" if entry.settle else ""
        return accept(new, cmd, f"started to {entry.mode.value}: {new.fsm.phase.value}{settle}", [note])
    new, note = _to(state, Trigger.START, tick, "started")
    return accept(new, cmd, f"started: {new.fsm.phase.value}", [note])


def _disarm(state: AgentState, cmd: m.Disarm, tick: Tick) -> Outcome:
    if not fsm.may_fire(state.fsm, Trigger.DISARM):
        return refuse(state, cmd, RefusalCode.NOT_ARMED,
                      f"disarm refused: the robot is in {state.fsm.phase.value}, not armed")
    new, note = _to(state, Trigger.DISARM, tick, f"disarmed by {cmd.operator_id}")
    return accept(new, cmd, "disarmed: idle, nothing moves; arm again to climb", [note])


def _pause(state: AgentState, cmd: m.Pause, tick: Tick) -> Outcome:
    f = state.fsm
    if f.phase is Phase.PAUSED and f.paused_by in fsm.AUTO_PAUSES:
        new, note = _to(state, Trigger.PAUSE, tick, f"paused by {cmd.operator_id}")
        return accept(new, cmd, f"paused by {cmd.operator_id}: the supervisor's pause ({f.paused_by.value}) is now "
                      "the operator's; it will not go on by itself: resume to go on", [note])
    if not fsm.may_fire(f, Trigger.PAUSE) or f.phase is Phase.PAUSED:
        return refuse(state, cmd, RefusalCode.NOT_RUNNING,
                      f"pause refused: the robot is in {f.phase.value}, not climbing")
    new, note = _to(state, Trigger.PAUSE, tick, f"paused by {cmd.operator_id}")
    return accept(new, cmd, f"paused in {state.fsm.phase.value}: tracks stopped, flippers held", [note])


def _resume(state: AgentState, cmd: m.Resume, tick: Tick) -> Outcome:
    if not fsm.may_fire(state.fsm, Trigger.RESUME):
        return refuse(state, cmd, RefusalCode.NOT_PAUSED,
                      f"resume refused: the robot is in {state.fsm.phase.value}, not paused")
    sup = state.supervisor
    if state.fsm.paused_by in fsm.AUTO_PAUSES:
        return refuse(state, cmd, RefusalCode.HOLD_ACTIVE,
                      f"resume refused: the supervisor paused the climb ({state.fsm.paused_by.value}); it goes on "
                      f"by itself once that is over, or holds after {tick.limits.sensor_grace_s:.2f} s")
    if sup.pausing:
        return refuse(state, cmd, RefusalCode.HOLD_ACTIVE,
                      f"resume refused: the supervisor pauses motion ({sup.pause.value}: {sup.pause_detail})")
    if not motion_allowed(sup):
        return refuse(state, cmd, RefusalCode.HOLD_ACTIVE, "resume refused: the supervisor holds the robot")
    new, note = _to(state, Trigger.RESUME, tick, "resumed")
    return accept(new, cmd, f"resumed {new.fsm.phase.value}", [note])


# ---------------------------------------------------------------- abort, reset


def _abort(state: AgentState, cmd: m.Abort, tick: Tick) -> Outcome:
    # The core told the supervisor (abort_requested) before any command ran: it holds already.
    return accept(state, cmd, f"abort from {cmd.operator_id}: safe hold, tracks stopped, flippers held; "
                  "reset to clear")


def _reset(state: AgentState, cmd: m.Reset, tick: Tick) -> Outcome:
    sup: SupervisorState = state.supervisor
    if not sup.holding or state.fsm.phase is not Phase.SAFE_HOLD:
        return refuse(state, cmd, RefusalCode.NOT_HOLDING, "reset refused: the robot is not in safe hold")
    code, why = reset_refusal(sup, tick.sup_inputs, tick.limits)
    new_sup, accepted, text = request_reset(sup, tick.sup_inputs, tick.limits)
    if not accepted:
        return refuse(state, cmd, code, why or text)
    held = recovery.held_climb(state.fsm, state.course, tick.distance_m, tick.pitch_rad) or state.held
    if held is not None:
        modes = " or ".join(mo.value for mo in recovery.offered(held, state.plans))
        climb = "ascent" if held.direction is Direction.ASCEND else "descent"
        text = (f"reset accepted (was holding for {sup.reason.value}); the {climb} was held in "
                f"{held.phase.value}: arm {modes} to move")
    new, note = _to(replace(state, supervisor=new_sup, held=held), Trigger.RESET, tick, "reset: disarmed")
    return accept(new, cmd, text, [Note(EventKind.RESET, text), note])


# ---------------------------------------------------------------- manual override, control


def _manual(state: AgentState, cmd: m.ManualOverride, tick: Tick) -> Outcome:
    if not cmd.enable:
        if state.fsm.phase is not Phase.MANUAL:
            return accept(state, cmd, "manual override was not on")
        new, note = _to(state, Trigger.MANUAL_OFF, tick, "manual override off: disarmed")
        return accept(new, cmd, "manual override off: idle, arm again to climb", [note])
    if state.fsm.phase is Phase.MANUAL:
        return accept(state, cmd, "manual override is already on")
    if not motion_allowed(state.supervisor) or not fsm.may_fire(state.fsm, Trigger.MANUAL_ON):
        return refuse(state, cmd, RefusalCode.HOLD_ACTIVE,
                      "manual_override refused: the supervisor holds the robot; reset first")
    new, note = _to(state, Trigger.MANUAL_ON, tick, f"manual override by {cmd.operator_id}")
    text = "manual override on: drive with the deadman held"
    if state.held is not None:  # driven by hand, its place on the flight is no longer known
        text += "; the held climb is forgotten: continue and retreat are off"
        new = replace(new, held=None)
    return accept(new, cmd, text, [note])


def _take(state: AgentState, cmd: m.TakeControl, tick: Tick) -> Outcome:
    d = auth.take_control(state.authority, cmd.operator_id, tick.t_s, tick.limits.heartbeat_timeout_s)
    if not d.accepted:
        return refuse(state, cmd, d.code, d.text)
    return accept(replace(state, authority=d.state), cmd, d.text, [Note(EventKind.CONTROL, d.text)])


def _release(state: AgentState, cmd: m.ReleaseControl, tick: Tick) -> Outcome:
    d = auth.release_control(state.authority, cmd.operator_id, tick.t_s)
    if not d.accepted:
        return refuse(state, cmd, d.code, d.text)
    return accept(replace(state, authority=d.state), cmd, d.text, [Note(EventKind.CONTROL, d.text)])


_HANDLERS = {
    m.SetStairs: _set_stairs, m.Arm: _arm, m.Start: _start, m.Pause: _pause, m.Resume: _resume,
    m.Abort: _abort, m.Reset: _reset, m.ManualOverride: _manual, m.TakeControl: _take,
    m.ReleaseControl: _release, m.Disarm: _disarm,
}


def handle(state: AgentState, cmd: object, tick: Tick) -> Outcome:
    """One command: authority first, then abort-wins, then the command's own rules."""
    handler = _HANDLERS.get(type(cmd))
    if handler is None:
        return refuse(state, cmd, RefusalCode.UNKNOWN_COMMAND,
                      f"unknown command {tag_of(cmd)!r}; known: {', '.join(sorted(m.COMMANDS))}")
    name = tag_of(cmd)
    allowed, code, text = auth.may_command(state.authority, cmd.operator_id, name)  # type: ignore[attr-defined]
    if not allowed:
        return refuse(state, cmd, code, text)
    if tick.abort_this_tick and not isinstance(cmd, m.Abort):
        return refuse(state, cmd, RefusalCode.HOLD_ACTIVE,
                      f"{name} refused: an abort arrived in the same tick and wins")
    return handler(state, cmd, tick)
