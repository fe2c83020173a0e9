"""The stair FSM: phases and transitions as tables (docs/autonomy.md).

Two tables, both read top to bottom, declaration order = priority:

* :data:`CLIMB_TRANSITIONS`: climbing phase → next climbing phase, each with
  its guard — a named predicate over an immutable :class:`Snapshot` of the
  estimate and the :class:`Course` (the plan plus the thresholds derived from
  it). Guards change nothing.
* :data:`TRIGGER_TRANSITIONS`: what an operator command or the supervisor does
  to the phase (arm, start, pause, resume, hold, reset, manual on/off,
  auto-disarm), from which phases it may.

Safety is not here: the supervisor (robot_agent.core.supervisor) runs first on every
tick in every phase and pre-empts through the ``hold`` trigger. Pure: the
core feeds snapshots and triggers and keeps the returned :class:`FsmState`.
SI units throughout (m, rad, s).
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable
from dataclasses import dataclass

import msgspec
from msgspec.structs import replace

from robot_agent.laws import common as laws
from robot_agent.laws import phase_refs
from robot_agent.laws.plan import Plan
from shared.messages import AT_REST_PHASES, ArmMode, Direction, PauseReason, Phase  # AT_REST_PHASES: defined once, in shared
from shared.profiles import Geometry, RobotProfile

# Landing after pitch-down ascend: once odometry puts the CoG this far past the
# top edge (beyond the switch lead), the body rests on the upper floor and the
# flippers fold back in line so that it can level (docs/autonomy.md).
LANDING_PAST_EDGE_M = 0.10

# Completion: the whole outline must be this far past the last edge, on top of
# the geometric travel, to absorb odometry error (belt slip overstates travel by
# a few %: 2 % of ~0.5 m is 10 mm) and the stairs' nosing radius.
COMPLETION_MARGIN_M = 0.08

CLIMBING_PHASES = frozenset({
    Phase.PITCH_UP_ASCEND, Phase.NORMAL_CLIMBING_UP, Phase.PITCH_DOWN_ASCEND,
    Phase.DESCEND_READY, Phase.PITCH_UP_DESCEND, Phase.NORMAL_CLIMBING_DOWN, Phase.PITCH_DOWN_DESCEND,
})
FIRST_PHASE = {Direction.ASCEND: Phase.PITCH_UP_ASCEND, Direction.DESCEND: Phase.DESCEND_READY}
# Who may have paused a climb besides an operator: the supervisor, for a short interruption (or
# a slip, which latches a hold instead of going on). The stair check's pause (stairs_mismatch)
# is not among them: like an operator's pause it waits for the holder's resume.
AUTO_PAUSES = frozenset({PauseReason.SENSOR_GAP, PauseReason.LOOP_OVERRUN, PauseReason.SLIPPING})


# ---------------------------------------------------------------- what the guards see


class Snapshot(msgspec.Struct, frozen=True):
    """The estimate as the guards see it at one tick (SI)."""

    t_s: float = 0.0
    pitch_rad: float = 0.0  # nose-up +
    roll_rad: float = 0.0  # left side up +
    flipper_front_rad: float = 0.0  # measured
    flipper_rear_rad: float = 0.0
    travel_in_phase_m: float = 0.0  # odometry since the climbing phase began, + = the plan's driving direction
    was_tilted: bool = False  # descend-ready: the nose-down tilt of eq. (20) has been seen
    run_in_phase_m: float = 0.0  # ∫ cos θp ds over the phase: horizontal run, + = driving direction
    travel_since_level_m: float | None = None  # last phase: travel since the body first read level


@dataclass(frozen=True)
class Course:
    """A feasible plan and the FSM's own thresholds derived from it (m)."""

    plan: Plan
    complete_m: float  # ascend: horizontal run, descend: travel after level (m), to be past the last edge
    shock_mitigation: bool = True  # False: eq. (5) through the pitch-down phases (the baseline)
    geometry: Geometry | None = None  # the robot's: eq. (25*) at the measured pitch (None: eq. 25 as printed)


def outline_rear_x(robot: RobotProfile, theta_r: float) -> float:
    """Body x (m) of the rearmost point of the outline for a rear flipper angle (rad)."""
    g = robot.geometry
    tip = -g.l_m / 2.0 - g.l_r * math.cos(theta_r) - g.r_r
    return min(-g.l_m / 2.0 - g.r_m, tip)


def _outline_front_x(robot: RobotProfile, theta_f: float) -> float:
    """Body x (m) of the foremost point of the outline for a front flipper angle (rad)."""
    g = robot.geometry
    tip = g.l_m / 2.0 + g.l_f * math.cos(theta_f) + g.r_f
    return max(g.l_m / 2.0 + g.r_m, tip)


def final_flippers(plan: Plan, shock_mitigation: bool = True) -> laws.FlipperRefs:
    """Flipper angles (rad) the robot ends its last phase with, level on the floor:
    in line (eq. 5) after ascending (the landing of robot_agent.core.control);
    eqs. (3)–(4) at θp = 0 after descending; in line for the baseline."""
    if plan.direction is Direction.ASCEND or not shock_mitigation:
        return phase_refs.normal_climbing_refs(plan)
    return phase_refs.pitch_down_descend_refs(plan, 0.0)


def ascend_completion_run(robot: RobotProfile, plan: Plan, shock_mitigation: bool = True) -> float:
    """Horizontal run (m) of the body origin in pitch-down ascend after which the whole
    robot, level, is past the top edge E by COMPLETION_MARGIN_M.

    At the switch of eq. (14) the body lies on the stair line at θs with the
    CoG's vertical the switch lead h/sin θs short of E, so E sits at body
    (e, −r_m), e = l_m/2 − C_L − C_H tan θs + lead (flippers in line), and the
    origin is e cos θs + r_m sin θs behind E. The run is measured as
    ∫ cos θp ds (belt travel projected on the horizontal: the body turns from θs
    to level meanwhile, and travel along a tilted body is not travel over the
    floor). Done when that run carries the rearmost point of the level outline
    past E.
    """
    rear = outline_rear_x(robot, final_flippers(plan, shock_mitigation).rear)
    return switch_origin_behind_edge(robot, plan) - rear + COMPLETION_MARGIN_M


def switch_origin_behind_edge(robot: RobotProfile, plan: Plan) -> float:
    """How far (m, horizontally) the body origin is behind the top edge E at the switch of
    eq. (14): e cos θs + r_m sin θs with e = l_m/2 − C_L − C_H tan θs + h/sin θs (the body on
    the stair line, the CoG's vertical the switch lead short of E, flippers in line)."""
    g, a = robot.geometry, plan.ascend
    assert a is not None, "needs a feasible ascent plan"
    ts = plan.incline
    e = g.l_m / 2.0 - plan.c_l - plan.c_h * math.tan(ts) + a.switch_lead
    return e * math.cos(ts) + g.r_m * math.sin(ts)


def descend_completion_travel(robot: RobotProfile, plan: Plan, shock_mitigation: bool = True) -> float:
    """Travel (m) in pitch-down descend after the body first reads level after which the
    whole robot is past the first riser (x = 0) by COMPLETION_MARGIN_M.

    The body cannot lie level while its main track still rests on edge 1 (the
    edge is p sin θs above the floor the track stands on), so at the first level
    tick the front main axle is at most at the riser; the foremost point of the
    outline (front flipper as in the last phase) is ahead of it by
    front − l_m/2. If the riser is so low that resting on edge 1 could read
    level (p sin θs ≤ L sin e_p), a whole robot length L is added.
    """
    g = robot.geometry
    length = g.l_f + g.l_m + g.l_r
    extra = _outline_front_x(robot, final_flippers(plan, shock_mitigation).front) - g.l_m / 2.0
    if plan.pitch * math.sin(plan.incline) <= length * math.sin(plan.e_p):
        extra += length
    return extra + COMPLETION_MARGIN_M


def course_for(robot: RobotProfile, plan: Plan, shock_mitigation: bool = True) -> Course:
    """The Course of a feasible plan."""
    if not plan.feasible:
        raise ValueError("a course needs a feasible plan")
    if plan.direction is Direction.ASCEND:
        need = ascend_completion_run(robot, plan, shock_mitigation)
    else:
        need = descend_completion_travel(robot, plan, shock_mitigation)
    return Course(plan, need, shock_mitigation, robot.geometry)


# ---------------------------------------------------------------- guards (named, pure)

Guard = Callable[[Course, Snapshot], bool]


def pitch_reached_incline(c: Course, s: Snapshot) -> bool:
    """Eq. (9): θp ≥ θs − e_p, the body lies on the flight."""
    return phase_refs.pitch_up_ascend_complete(c.plan, s.pitch_rad)  # eq. (9)


def cog_near_top_edge(c: Course, s: Snapshot) -> bool:
    """Eq. (14) re-derived: travel in normal climbing-up reached D* + entry − lead."""
    return phase_refs.pitch_down_ascend_due(c.plan, s.travel_in_phase_m)  # eq. (14)


def past_top_edge_and_level(c: Course, s: Snapshot) -> bool:
    """Ascend completion: the horizontal run carried the whole robot past the top edge
    (:func:`ascend_completion_run`) and the body is level within e_p."""
    return s.run_in_phase_m >= c.complete_m and phase_refs.climb_complete(c.plan, s.pitch_rad)


def past_first_riser_and_level(c: Course, s: Snapshot) -> bool:
    """Descend completion: level within e_p, and driven far enough since the body first
    read level that the whole robot is past the first riser (:func:`descend_completion_travel`)."""
    return (s.travel_since_level_m is not None and s.travel_since_level_m >= c.complete_m
            and phase_refs.climb_complete(c.plan, s.pitch_rad))


def cog_over_upper_floor(c: Course, s: Snapshot) -> bool:
    """Pitch-down ascend, landing: odometry puts the CoG LANDING_PAST_EDGE_M past the top
    edge (travel in the phase ≥ switch lead + that), so it rests on the upper floor."""
    a = c.plan.ascend
    return a is not None and s.travel_in_phase_m >= a.switch_lead + LANDING_PAST_EDGE_M


def rear_dropped_past_top_edge(c: Course, s: Snapshot) -> bool:
    """Eq. (20): level again (θp ≥ −e_p) after the descend-ready tilt was seen."""
    return phase_refs.descend_ready_complete(c.plan, s.pitch_rad, s.was_tilted)  # eq. (20)


def rear_dropped_untilted(c: Course, s: Snapshot) -> bool:
    """Not in the paper: the body pitched nose-up beyond e_p in descend-ready without the tilt of
    eq. (20) — the rear went over the top edge before the rear flipper found the floor behind it.
    Only a descend-ready entered with the rear near the edge (a retreat, docs/autonomy.md) can do
    this: from a landing the tilt always comes first, and eq. (20)'s guard takes priority."""
    return not s.was_tilted and s.pitch_rad > c.plan.e_p


def cog_past_top_edge_on_slope(c: Course, s: Snapshot) -> bool:
    """Eqs. (25)–(26): the front flipper rose past θf* and θp > θs − e_p; with shock
    mitigation θf* is taken at the measured pitch (eq. 25*, docs/laws.md)."""
    geometry = c.geometry if c.shock_mitigation else None
    return phase_refs.pitch_up_descend_complete(c.plan, s.pitch_rad, s.flipper_front_rad, geometry)  # eqs. (25)-(26)


def rear_on_lower_floor(c: Course, s: Snapshot) -> bool:
    """Eq. (29): the pitch fell below the critical pitch of eq. (28) by e_p."""
    return phase_refs.pitch_down_descend_due(c.plan, s.pitch_rad)  # eq. (29)


@dataclass(frozen=True)
class Transition:
    source: Phase
    target: Phase
    guard: Guard
    why: str  # for the phase event, e.g. "eq. (9): pitch reached θs − e_p"


CLIMB_TRANSITIONS: tuple[Transition, ...] = (
    Transition(Phase.PITCH_UP_ASCEND, Phase.NORMAL_CLIMBING_UP, pitch_reached_incline,
               "eq. (9): pitch reached θs − e_p"),
    Transition(Phase.NORMAL_CLIMBING_UP, Phase.PITCH_DOWN_ASCEND, cog_near_top_edge,
               "eq. (14): the centre of gravity is about to pass the top edge"),
    Transition(Phase.PITCH_DOWN_ASCEND, Phase.COMPLETED, past_top_edge_and_level,
               "past the top edge and level on the upper floor"),
    Transition(Phase.DESCEND_READY, Phase.PITCH_UP_DESCEND, rear_dropped_past_top_edge,
               "eq. (20): level again after the tilt: the rear is over the top edge"),
    Transition(Phase.DESCEND_READY, Phase.PITCH_UP_DESCEND, rear_dropped_untilted,
               "nose up without the tilt: the rear went over the top edge"),
    Transition(Phase.PITCH_UP_DESCEND, Phase.NORMAL_CLIMBING_DOWN, cog_past_top_edge_on_slope,
               "eqs. (25)-(26): centre of gravity past the top edge, pitch on the slope"),
    Transition(Phase.NORMAL_CLIMBING_DOWN, Phase.PITCH_DOWN_DESCEND, rear_on_lower_floor,
               "eq. (29): the rear reached the lower floor; no backward fall after the switch"),
    Transition(Phase.PITCH_DOWN_DESCEND, Phase.COMPLETED, past_first_riser_and_level,
               "past the bottom edge and level on the lower floor"),
)


# ---------------------------------------------------------------- operator and supervisor triggers


class Trigger(str, enum.Enum):
    ARM = "arm"
    START = "start"
    PAUSE = "pause"
    RESUME = "resume"
    HOLD = "hold"  # the supervisor latched a hold
    RESET = "reset"  # the supervisor accepted a reset
    MANUAL_ON = "manual_on"
    MANUAL_OFF = "manual_off"
    DISARM = "disarm"  # armed but not started for robot.supervisor.auto_disarm
    AUTO_PAUSE = "auto_pause"  # the supervisor paused motion (a short interruption)
    AUTO_RESUME = "auto_resume"  # the supervisor's pause is over: the climb goes on by itself


_NOT_HOLDING = frozenset(Phase) - {Phase.SAFE_HOLD}

# trigger -> (phases it may fire from, target; None = decided by the state: START
# goes to the direction's first phase (or an armed recovery's entry phase), RESUME
# and AUTO_RESUME to the phase the pause stopped). PAUSE from PAUSED turns an
# automatic pause into the operator's.
TRIGGER_TRANSITIONS: dict[Trigger, tuple[frozenset[Phase], Phase | None]] = {
    Trigger.HOLD: (_NOT_HOLDING, Phase.SAFE_HOLD),
    Trigger.RESET: (frozenset({Phase.SAFE_HOLD}), Phase.IDLE),
    Trigger.ARM: (AT_REST_PHASES, Phase.ARMED),
    Trigger.DISARM: (frozenset({Phase.ARMED}), Phase.IDLE),
    Trigger.START: (frozenset({Phase.ARMED}), None),
    Trigger.PAUSE: (CLIMBING_PHASES | {Phase.PAUSED}, Phase.PAUSED),
    Trigger.RESUME: (frozenset({Phase.PAUSED}), None),
    Trigger.AUTO_PAUSE: (CLIMBING_PHASES, Phase.PAUSED),
    Trigger.AUTO_RESUME: (frozenset({Phase.PAUSED}), None),
    Trigger.MANUAL_ON: (_NOT_HOLDING - {Phase.MANUAL}, Phase.MANUAL),
    Trigger.MANUAL_OFF: (frozenset({Phase.MANUAL}), Phase.IDLE),
}


class Entry(msgspec.Struct, frozen=True):
    """Where an armed continue or retreat enters the climb (docs/autonomy.md, "Continue or
    retreat"): the climbing phase and the progress its guards count from (SI, in the
    course's driving direction)."""

    mode: ArmMode
    phase: Phase
    sign: float = 1.0  # the course's driving direction: +1 forward (ascend), −1 backward (descend)
    travel_m: float = 0.0  # travel already made in the phase
    run_m: float = 0.0  # horizontal run already made in the phase
    was_tilted: bool = False
    level_travel_m: float | None = None  # travel in the phase at which the body first read level
    climb_t_s: float | None = None  # keep the phase's start (its PI goes on); None: starts now
    settle: bool = True  # tracks stand until the flippers reached the phase's angles
    why: str = ""  # how the place was judged, for the events


class FsmState(msgspec.Struct, frozen=True):
    """The FSM between ticks. ``FsmState()`` is the start: idle, nothing armed."""

    phase: Phase = Phase.IDLE
    direction: Direction | None = None  # armed direction; None when disarmed
    phase_t_s: float = 0.0  # when the current phase began
    climb_phase: Phase | None = None  # the climbing phase in progress (kept while paused)
    climb_t_s: float = 0.0  # when that climbing phase began
    climb_travel0_m: float = 0.0  # odometry distance (signed, m) when it began
    was_tilted: bool = False  # descend-ready: eq. (20)'s tilt has been seen
    run_m: float = 0.0  # ∫ cos θp ds since the climbing phase began (driving direction)
    last_distance_m: float = 0.0  # odometry at the last observed tick
    level_travel0_m: float | None = None  # phase travel at which the body first read level (last phases)
    paused_by: PauseReason = PauseReason.NONE  # in paused: the operator, or the supervisor's reason
    entry: Entry | None = None  # armed as a continue or retreat: where start enters
    settling: bool = False  # entered by a continue or retreat: tracks stand until the flippers are set

    @property
    def armed(self) -> bool:
        return self.direction is not None

    @property
    def armed_or_moving(self) -> bool:
        """What the supervisor must know: anything but idle or completed."""
        return self.phase not in AT_REST_PHASES


def may_fire(state: FsmState, trigger: Trigger) -> bool:
    return state.phase in TRIGGER_TRANSITIONS[trigger][0]


def _enter(state: FsmState, phase: Phase, t_s: float, distance_m: float) -> FsmState:
    """``state`` in ``phase`` from t_s; a climbing phase also restarts its travel and flags."""
    if phase in CLIMBING_PHASES:
        return replace(state, phase=phase, phase_t_s=t_s, climb_phase=phase, climb_t_s=t_s,
                       climb_travel0_m=distance_m, was_tilted=False, run_m=0.0, last_distance_m=distance_m,
                       level_travel0_m=None, settling=False)
    return replace(state, phase=phase, phase_t_s=t_s)


def _enter_at(state: FsmState, e: Entry, t_s: float, distance_m: float) -> FsmState:
    """``state`` in the entry's climbing phase, with the progress the entry says was made."""
    return replace(state, phase=e.phase, phase_t_s=t_s, climb_phase=e.phase,
                   climb_t_s=e.climb_t_s if e.climb_t_s is not None else t_s,
                   climb_travel0_m=distance_m - e.sign * e.travel_m, was_tilted=e.was_tilted, run_m=e.run_m,
                   last_distance_m=distance_m, level_travel0_m=e.level_travel_m, entry=None,
                   paused_by=PauseReason.NONE, settling=e.settle)


def fire(state: FsmState, trigger: Trigger, t_s: float, distance_m: float = 0.0,
         direction: Direction | None = None, *, entry: Entry | None = None,
         paused_by: PauseReason = PauseReason.OPERATOR) -> FsmState:
    """The state after ``trigger`` at t_s (odometry distance_m, signed); ``direction`` (and an
    ``entry`` for a continue or retreat) for ARM; ``paused_by`` for AUTO_PAUSE.

    Raises ValueError if the trigger may not fire from this phase: the command
    handler checks :func:`may_fire` first and refuses instead.
    """
    sources, target = TRIGGER_TRANSITIONS[trigger]
    if state.phase not in sources:
        raise ValueError(f"{trigger.value} may not fire in {state.phase.value}")
    if trigger is Trigger.ARM:
        if direction is None:
            raise ValueError("arm needs a direction")
        return replace(_enter(state, Phase.ARMED, t_s, distance_m), direction=direction, climb_phase=None,
                       entry=entry)
    if trigger is Trigger.START:
        assert state.direction is not None
        if state.entry is not None:
            return _enter_at(state, state.entry, t_s, distance_m)
        return _enter(state, FIRST_PHASE[state.direction], t_s, distance_m)
    if trigger is Trigger.PAUSE and state.phase is Phase.PAUSED:
        return replace(state, paused_by=PauseReason.OPERATOR)  # the operator's now: only resume goes on
    if trigger in (Trigger.PAUSE, Trigger.AUTO_PAUSE):
        who = PauseReason.OPERATOR if trigger is Trigger.PAUSE else paused_by
        return replace(state, phase=Phase.PAUSED, phase_t_s=t_s, paused_by=who)
    if trigger in (Trigger.RESUME, Trigger.AUTO_RESUME):
        assert state.climb_phase is not None
        # travel and flags kept
        return replace(state, phase=state.climb_phase, phase_t_s=t_s, paused_by=PauseReason.NONE)
    assert target is not None
    out = _enter(state, target, t_s, distance_m)
    if target in (Phase.IDLE, Phase.MANUAL):  # disarmed: the operator must arm anew
        out = replace(out, direction=None, climb_phase=None, entry=None, paused_by=PauseReason.NONE, settling=False)
    elif target is Phase.SAFE_HOLD:
        out = replace(out, paused_by=PauseReason.NONE)
    return out


# ---------------------------------------------------------------- the climbing step


def _sign(course: Course) -> float:
    return 1.0 if course.plan.speed >= 0.0 else -1.0


def snapshot(state: FsmState, course: Course, t_s: float, pitch: float, roll: float,
             flipper_front: float, flipper_rear: float, distance_m: float, share: float = 1.0) -> Snapshot:
    """The guards' snapshot: travel counted from the climbing phase's start in the plan's
    driving direction (descending drives backward, so the signed distance falls), times
    ``share``, the part of the belt travel that was progress (1: odometry as counted;
    robot_agent.estimation.progress.progress_share)."""
    travel = _sign(course) * (distance_m - state.climb_travel0_m) * share
    since_level = None if state.level_travel0_m is None else travel - state.level_travel0_m
    return Snapshot(t_s, pitch, roll, flipper_front, flipper_rear, travel, state.was_tilted,
                    state.run_m, since_level)


_LAST_PHASES = frozenset({Phase.PITCH_DOWN_ASCEND, Phase.PITCH_DOWN_DESCEND})
# Phases whose horizontal run is kept: the last phases' completion needs it; pitch-up
# descend's tells a retreat how far the robot has backed over the top edge.
_RUN_PHASES = _LAST_PHASES | {Phase.PITCH_UP_DESCEND}


def observe(state: FsmState, course: Course, s: Snapshot, distance_m: float) -> FsmState:
    """Memory the guards need, updated once per tick: descend-ready's tilt (eq. 20);
    in the last phases (and pitch-up descend) the horizontal run ∫ cos θp ds, and in
    the last phases where the body first read level."""
    if state.phase is Phase.DESCEND_READY:
        if not state.was_tilted and phase_refs.descend_ready_tilted(course.plan, s.pitch_rad):
            return replace(state, was_tilted=True)
        return state
    if state.phase not in _RUN_PHASES:
        return state
    ds = _sign(course) * (distance_m - state.last_distance_m)
    level0 = state.level_travel0_m
    if level0 is None and state.phase in _LAST_PHASES and phase_refs.climb_complete(course.plan, s.pitch_rad):
        level0 = s.travel_in_phase_m
    # built field by field: this runs every tick of the last phases, replace() costs 3x more
    return FsmState(phase=state.phase, direction=state.direction, phase_t_s=state.phase_t_s,
                    climb_phase=state.climb_phase, climb_t_s=state.climb_t_s, climb_travel0_m=state.climb_travel0_m,
                    was_tilted=state.was_tilted, run_m=state.run_m + ds * math.cos(s.pitch_rad),
                    last_distance_m=distance_m, level_travel0_m=level0, paused_by=state.paused_by,
                    entry=state.entry, settling=state.settling)


def next_transition(state: FsmState, course: Course, s: Snapshot) -> Transition | None:
    """The first climbing transition out of the current phase whose guard holds."""
    for tr in CLIMB_TRANSITIONS:
        if tr.source is state.phase and tr.guard(course, s):
            return tr
    return None


def climb_step(state: FsmState, course: Course, s: Snapshot, distance_m: float, share: float = 1.0
               ) -> tuple[FsmState, Transition | None]:
    """One tick of a climbing phase: remember what the guards need, then take at most
    one transition. Returns the new state and the transition taken (or None)."""
    if state.phase not in CLIMBING_PHASES:
        return state, None
    new = observe(state, course, s, distance_m)
    if new is not state:
        s = snapshot(new, course, s.t_s, s.pitch_rad, s.roll_rad, s.flipper_front_rad, s.flipper_rear_rad,
                     distance_m, share)
        state = new
    tr = next_transition(state, course, s)
    if tr is None:
        return state, None
    out = _enter(state, tr.target, s.t_s, distance_m)
    if tr.target is Phase.COMPLETED:
        out = replace(out, direction=None, climb_phase=None)
    return out, tr
