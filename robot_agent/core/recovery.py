"""Continue or retreat after a hold on the flight (docs/autonomy.md, "Continue or retreat").

Pure. When an operator resets a hold that stopped a climb, :func:`held_climb`
keeps what the FSM knew: the course, the climbing phase and its progress (the
odometry the guards count from, the horizontal run, the tilt flag). Arming
``continue`` or ``retreat`` then asks :func:`plan_entry` for the phase to enter
and the progress to enter it with, derived from the paper's phases:

* **continue** re-enters the phase that was held with its progress, so its
  guards fire where they would have;
* **retreat** enters the phase of the *other* direction that has the robot in
  the same configuration: climbing up and climbing down share the normal phase
  (eq. 5), pitch-up ascend and pitch-down descend share eqs. (3)–(4), and near
  the top edge the held phase's progress tells on which side of the edge the
  centre of gravity is.

The robot's place is known from the odometry since the phase began and the
pitch; the arm is refused when either changed since the reset (the robot was
moved) — :func:`place_problem`.
"""

from __future__ import annotations

import math

import msgspec

from robot_agent.core import fsm
from robot_agent.core.fsm import Course, Entry, FsmState
from robot_agent.laws.plan import Plan
from shared.messages import ArmMode, Direction, Phase
from shared.profiles import RobotProfile

# Since the reset the odometry may have moved this much (m) and the pitch changed this much
# (rad) and the robot still counts as where the held climb left it: it stood still, held.
PLACE_TOLERANCE_M = 0.05
PLACE_PITCH_TOLERANCE_RAD = math.radians(5.0)
# Retreat from pitch-down ascend enters descend-ready (a whole descent) once the body has
# driven this far (m) since it first read level on the upper floor, i.e. its rear main pulley
# is surely on the floor (the simulator: 20-90 mm past the edge at the first level, so at
# least 70 mm here); nearer the edge pitch-up descend takes the robot back over it. (Should
# descend-ready start with its rear flipper already past the edge, the nose-up guard
# fsm.rear_dropped_untilted hands over to pitch-up descend.)
LEVEL_TRAVEL_FOR_DESCEND_READY_M = 0.05

OPPOSITE = {Direction.ASCEND: Direction.DESCEND, Direction.DESCEND: Direction.ASCEND}


class HeldClimb(msgspec.Struct, frozen=True):
    """A climb a hold stopped, as the FSM knew it at the reset (SI)."""

    course: Course
    fsm: FsmState  # the FSM in safe hold: climb_phase and the phase's progress
    phase: Phase  # the climbing phase that was held
    distance_m: float  # odometry at the reset
    pitch_rad: float  # pitch at the reset

    @property
    def direction(self) -> Direction:
        return self.course.plan.direction


def held_climb(state: FsmState, course: Course | None, distance_m: float, pitch_rad: float) -> HeldClimb | None:
    """What continue and retreat start from, if the hold stopped a climb (or a pause of one)."""
    phase = state.climb_phase
    if course is None or phase is None or phase not in fsm.CLIMBING_PHASES:
        return None
    return HeldClimb(course, state, phase, distance_m, pitch_rad)


def offered(held: HeldClimb | None, plans: dict[Direction, Plan] | None) -> list[ArmMode]:
    """The recovery modes the held climb allows: continue; retreat when the other direction's
    plan of these stairs is feasible."""
    if held is None:
        return []
    modes = [ArmMode.CONTINUE]
    other = plans.get(OPPOSITE[held.direction]) if plans is not None else None
    if other is not None and other.feasible:
        modes.append(ArmMode.RETREAT)
    return modes


def place_problem(held: HeldClimb, distance_m: float, pitch_rad: float) -> str:
    """Why the robot's place on the flight is no longer known, or "" if it is."""
    moved = abs(distance_m - held.distance_m)
    tilted = abs(pitch_rad - held.pitch_rad)
    parts = []
    if moved > PLACE_TOLERANCE_M:
        parts.append(f"the tracks moved {moved * 1000:.0f} mm")
    if tilted > PLACE_PITCH_TOLERANCE_RAD:
        parts.append(f"the pitch changed from {math.degrees(held.pitch_rad):+.1f}° to {math.degrees(pitch_rad):+.1f}°")
    if not parts:
        return ""
    return ("its place on the flight is no longer known: " + " and ".join(parts)
            + " since the reset; drive it by hand")


def direction_for(held: HeldClimb, mode: ArmMode) -> Direction:
    """The direction the robot drives in: the held climb's to continue, the other to retreat."""
    return held.direction if mode is ArmMode.CONTINUE else OPPOSITE[held.direction]


def _travel(held: HeldClimb, distance_m: float) -> float:
    """Travel (m) in the held phase up to now, in its driving direction."""
    sign = 1.0 if held.course.plan.speed >= 0.0 else -1.0
    return sign * (distance_m - held.fsm.climb_travel0_m)


def _settles(phase: Phase, landing: bool) -> bool:
    """Whether tracks wait for the flippers before driving: not in pitch-up descend (its PI
    sets the front flipper from the pitch as it goes) nor in the landing (it folds while driving)."""
    return phase is not Phase.PITCH_UP_DESCEND and not landing


def _continue(held: HeldClimb, distance_m: float) -> Entry:
    f, course = held.fsm, held.course
    travel = _travel(held, distance_m)
    landing = held.phase is Phase.PITCH_DOWN_ASCEND and course.plan.ascend is not None and \
        travel >= course.plan.ascend.switch_lead + fsm.LANDING_PAST_EDGE_M
    return Entry(ArmMode.CONTINUE, held.phase, 1.0 if course.plan.speed >= 0 else -1.0, travel_m=travel,
                 run_m=f.run_m, was_tilted=f.was_tilted, level_travel_m=f.level_travel0_m,
                 climb_t_s=f.climb_t_s, settle=_settles(held.phase, landing),
                 why=f"{held.phase.value} again, {travel * 1000:.0f} mm into it")


def _retreat_from_ascent(held: HeldClimb, robot: RobotProfile, down: Course, distance_m: float) -> Entry:
    """Back to the lower landing: a descent from where the ascent stopped."""
    up = held.course.plan
    assert up.ascend is not None and down.plan.descend is not None
    travel = _travel(held, distance_m)
    mode, sign = ArmMode.RETREAT, -1.0
    if held.phase is Phase.PITCH_UP_ASCEND:  # eqs. (3)-(4) both ways: back off the first steps
        return Entry(mode, Phase.PITCH_DOWN_DESCEND, sign, why="off the first steps (eqs. 3-4 both ways)")
    if held.phase is Phase.NORMAL_CLIMBING_UP:  # on the flight, flippers in line (eq. 5) both ways
        return Entry(mode, Phase.NORMAL_CLIMBING_DOWN, sign, why="on the flight (eq. 5 both ways)")
    lead = up.ascend.switch_lead
    if travel < lead:  # the centre of gravity has not reached the top edge: still on the stair line
        return Entry(mode, Phase.NORMAL_CLIMBING_DOWN, sign,
                     why=f"centre of gravity {(lead - travel) * 1000:.0f} mm short of the top edge")
    # Past the edge the body pivots on it until its rear main pulley rolls onto the upper floor:
    # the body first reads level then (the simulator: the rear axle 20-90 mm past the edge). The
    # horizontal run since the switch is no landmark here: it errs by up to ±0.1 m (slip before
    # the switch, the pivoting body), the level is one.
    level = held.fsm.level_travel0_m
    since = travel - level if level is not None else None
    if since is not None and since >= LEVEL_TRAVEL_FOR_DESCEND_READY_M:  # on the upper floor: a whole descent
        return Entry(mode, Phase.DESCEND_READY, sign,
                     why=f"on the upper floor, level for {since * 1000:.0f} mm")
    where = "not yet level" if since is None else f"level {since * 1000:.0f} mm ago"
    return Entry(mode, Phase.PITCH_UP_DESCEND, sign, settle=False,
                 why=f"centre of gravity past the top edge, rear main pulley on or near it ({where})")


def _retreat_from_descent(held: HeldClimb, robot: RobotProfile, up: Course, distance_m: float) -> Entry:
    """Back to the upper landing: an ascent from where the descent stopped."""
    a = up.plan.ascend
    down = held.course.plan
    assert a is not None and down.descend is not None
    travel = _travel(held, distance_m)  # backward travel in the held phase
    mode, sign = ArmMode.RETREAT, 1.0
    landing = a.switch_lead + fsm.LANDING_PAST_EDGE_M  # pitch-down ascend travel that means "landing"
    if held.phase is Phase.DESCEND_READY:
        # on the upper floor: drive forward the run it backed, flippers folding in line (the landing)
        return Entry(mode, Phase.PITCH_DOWN_ASCEND, sign, travel_m=landing, run_m=up.complete_m - max(0.0, travel),
                     settle=False, why=f"on the upper floor, {max(0.0, travel) * 1000:.0f} mm back to where it armed")
    if held.phase is Phase.PITCH_UP_DESCEND:
        # eq. (20) fired when the body read level again: the rear flipper had dropped over the top
        # edge and the rear main pulley come onto it, so the body origin was l_m/2 past the edge
        # (the simulator: within 15 mm). Since then it backed held.fsm.run_m (horizontal). The
        # forward run that puts the level outline (flippers in line) past the edge by the margin:
        need = (fsm.COMPLETION_MARGIN_M - fsm.outline_rear_x(robot, fsm.final_flippers(up.plan).rear)
                - robot.geometry.l_m / 2.0 + max(0.0, held.fsm.run_m))
        return Entry(mode, Phase.PITCH_DOWN_ASCEND, sign, travel_m=landing, run_m=up.complete_m - need,
                     settle=False, why=f"centre of gravity over the upper floor, {need * 1000:.0f} mm of run to go")
    if held.phase is Phase.NORMAL_CLIMBING_DOWN:
        # The phase began with the centre of gravity at the top edge (eqs. 25-26; the simulator:
        # 35-42 mm above it): it is `travel` below it now. An ascent's normal climbing-up begins
        # with it switch_distance + lead below the edge (the rear main pulley in the corner).
        if travel - a.switch_lead >= a.switch_distance:  # down there already: eq. (9) is ahead
            return Entry(mode, Phase.PITCH_UP_ASCEND, sign,
                         why=f"centre of gravity {travel * 1000:.0f} mm below the top edge: the rear on the lower floor")
        if travel >= a.switch_lead:
            done = max(0.0, a.switch_distance - (travel - a.switch_lead))
            return Entry(mode, Phase.NORMAL_CLIMBING_UP, sign, travel_m=done,
                         why=f"on the flight, centre of gravity {travel * 1000:.0f} mm below the top edge")
        return Entry(mode, Phase.PITCH_DOWN_ASCEND, sign, travel_m=max(0.0, a.switch_lead - travel),
                     why=f"centre of gravity {travel * 1000:.0f} mm below the top edge: flippers for pitch-down first")
    # pitch-down descend: eqs. (3)-(4) both ways, climb from the lower floor again
    return Entry(mode, Phase.PITCH_UP_ASCEND, sign, why="rear on the lower floor (eqs. 3-4 both ways)")


def plan_entry(held: HeldClimb, mode: ArmMode, robot: RobotProfile, plans: dict[Direction, Plan] | None,
               distance_m: float, shock_mitigation: bool = True) -> tuple[Course, Entry] | str:
    """The course and entry of a continue or retreat from the held climb, or why not."""
    if mode is ArmMode.CONTINUE:
        return held.course, _continue(held, distance_m)
    if mode is not ArmMode.RETREAT:
        return f"{mode.value} is not a recovery"
    other = OPPOSITE[held.direction]
    planned = plans.get(other) if plans is not None else None
    if planned is None or not planned.feasible:
        why = "; ".join(planned.reasons) if planned is not None else "not planned"
        return f"retreat needs the {other.value} plan of these stairs, and it is refused: {why}"
    course = fsm.course_for(robot, planned, shock_mitigation)
    if held.direction is Direction.ASCEND:
        return course, _retreat_from_ascent(held, robot, course, distance_m)
    return course, _retreat_from_descent(held, robot, course, distance_m)
