"""Feasibility check and plan: can this robot take these stairs, and with which
thresholds and reference angles (all SI)?

``plan(robot, stairs, direction)`` is pure. A refused plan lists every reason
it found, each a sentence with the figures; a feasible plan carries what the
stair FSM needs (robot_agent.laws.phase_refs reads it). Derivations: docs/laws.md.

The wire's typed preview is built here too: :func:`merged_preview` of both
directions' plans (the SetStairs Ack's), :meth:`Plan.preview` of one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

from robot_agent.laws import ascend as asc
from robot_agent.laws import descend as dsc
from robot_agent.laws.common import pitch_up_front_angle, pitch_up_rear_angle
from shared.messages import AscendPreview, DescendPreview, Direction, PlanPreview
from shared.profiles import RobotProfile, StairProfile
from shared.robot_geometry import cog_offsets, longest_pitch, taper_angles

_FIXED_POINT_ITERATIONS = 8  # the CoG moves with the flipper it sets; converges to 1e-9 rad in ~4


@dataclass(frozen=True)
class AscendPlan:
    """Thresholds and references for climbing up (m, rad, s)."""

    h: float  # free-fall margin used, eq. (10)
    pitch_up_exit_pitch: float  # eq. (9): θs − e_p
    edge_offset: float  # d0 with the flippers as in pitch-down, eq. (11)
    pitch_down_front: float  # eq. (10), sign corrected
    fall_pitch: float  # θp0, eq. (13)
    pitch_down_rear: float  # eq. (12), re-derived
    cog_over_edge_travel: float  # D*, eqs. (14)–(15) re-derived
    normal_entry_offset: float  # travel left to the stair line when eq. (9) fires
    switch_lead: float  # h / sin θs
    switch_distance: float  # D at which eq. (14) fires: D* + entry offset − lead
    front_swing_time: float  # Δf → pitch-down front at the flipper's max rate


@dataclass(frozen=True)
class DescendPlan:
    """Thresholds and references for climbing down (m, rad)."""

    ready_rear: float  # θde, eq. (17)
    ready_pitch: float  # expected tilt on the upper floor with the rear at θde
    ready_level_pitch: float  # eq. (20): −e_p
    normal_entry_front: float | None  # θf* of eqs. (24)–(25); None: eq. (25) dropped
    normal_entry_pitch: float  # eq. (26): θs − e_p
    critical_pitch: float  # eq. (28)
    pitch_down_pitch: float  # eq. (29): critical − e_p
    k_p: float  # eq. (18), rad/rad
    k_i: float  # eq. (18), rad/(rad·s)


@dataclass(frozen=True)
class Plan:
    feasible: bool
    reasons: tuple[str, ...]  # why refused; empty when feasible
    notes: tuple[str, ...]  # what the operator should know even when feasible
    direction: Direction
    incline: float  # θs (rad)
    pitch: float  # p (m)
    steps: int
    speed: float  # main track speed (m/s), + = forward
    delta_f: float  # Δf (rad), exact form of eq. (1)
    delta_r: float
    mu: float
    delta: float  # δ (rad)
    e_p: float  # (rad)
    k_phi: float  # (rad/s)/rad
    max_yaw_rate: float  # rad/s
    tread: float  # m
    flipper_min: float  # rad
    flipper_max: float  # rad
    c_l: float  # C_L (m), flippers in line
    c_h: float  # C_H (m), flippers in line
    ascend: AscendPlan | None = None
    descend: DescendPlan | None = None

    @property
    def normal_front(self) -> float:
        """Front flipper reference (rad) in both normal phases, eq. (5)."""
        return self.delta_f

    @property
    def normal_rear(self) -> float:
        return self.delta_r

    def preview(self) -> PlanPreview:
        """This plan alone as the wire's PlanPreview (the other direction None; its reasons
        as they are): the console's local preview and ``stairpilot plan --json``."""
        up = self.direction is Direction.ASCEND
        return PlanPreview(
            feasible=self.feasible, reasons=list(self.reasons), incline_rad=self.incline, pitch_m=self.pitch,
            steps=self.steps, ascend=ascend_preview(self) if up else None,
            descend=None if up else descend_preview(self),
        )


def ascend_preview(p: Plan) -> AscendPreview:
    """An ascend plan as the preview's ascend part: SI, None where a refused plan has no value."""
    if p.direction is not Direction.ASCEND:
        raise ValueError(f"ascend_preview of a {p.direction.value} plan")
    a = p.ascend
    return AscendPreview(
        feasible=p.feasible, reasons=list(p.reasons), speed_mps=p.speed,
        normal_front_rad=p.normal_front, normal_rear_rad=p.normal_rear,
        pitch_up_exit_pitch_rad=None if a is None else a.pitch_up_exit_pitch,
        h_m=None if a is None else a.h,
        pitch_down_front_rad=None if a is None else a.pitch_down_front,
        pitch_down_rear_rad=None if a is None else a.pitch_down_rear,
        switch_distance_m=None if a is None else a.switch_distance,
    )


def descend_preview(p: Plan) -> DescendPreview:
    """A descend plan as the preview's descend part: SI, None where a refused plan has no value."""
    if p.direction is not Direction.DESCEND:
        raise ValueError(f"descend_preview of an {p.direction.value} plan")
    d = p.descend
    return DescendPreview(
        feasible=p.feasible, reasons=list(p.reasons), speed_mps=p.speed,
        normal_front_rad=p.normal_front, normal_rear_rad=p.normal_rear,
        ready_rear_rad=None if d is None else d.ready_rear,
        ready_level_pitch_rad=None if d is None else d.ready_level_pitch,
        normal_entry_pitch_rad=None if d is None else d.normal_entry_pitch,
        critical_pitch_rad=None if d is None else d.critical_pitch,
        pitch_down_pitch_rad=None if d is None else d.pitch_down_pitch,
    )


def merged_preview(ascend: Plan, descend: Plan) -> PlanPreview:
    """The agent's one preview of the stairs, both directions' plans (what a SetStairs Ack carries).

    Feasible if either direction is. ``reasons`` (the list the Ack's text gives): every reason of
    a refused direction prefixed with it (``"descend: ..."``); when both are refused, a reason they
    share comes first and unprefixed. Each direction's own reasons stay unprefixed in its part.
    """
    up, down = ascend_preview(ascend), descend_preview(descend)  # ValueError if swapped
    if not ascend.feasible and not descend.feasible:
        common = [r for r in ascend.reasons if r in descend.reasons]
        reasons = common + [f"ascend: {r}" for r in ascend.reasons if r not in common] \
            + [f"descend: {r}" for r in descend.reasons if r not in common]
    else:
        reasons = [f"{p.direction.value}: {r}" for p in (ascend, descend) if not p.feasible for r in p.reasons]
    return PlanPreview(
        feasible=ascend.feasible or descend.feasible, reasons=reasons, incline_rad=ascend.incline,
        pitch_m=ascend.pitch, steps=ascend.steps, ascend=up, descend=down,
    )


def _deg(rad: float) -> str:
    return f"{math.degrees(rad):.1f}°"


def _mm(m: float) -> str:
    return f"{m * 1000.0:.0f} mm"


# Ascending, the largest backward rock at each step edge (m, the drop of the rear onto the
# tread below; backward_rock) the plan accepts. Measured with `stairpilot bench envelope`
# (docs/laws.md, "Feasibility"): Kenaf completed every seed with ≥ 59 mm of clearance up to
# 24 mm of rock (40°/350 mm), and failed (belt slip fooled eq. 14's odometry switch) or ended
# with < 30 mm from 37 mm of rock up (45°/350 mm, 35°/400 mm).
MAX_BACKWARD_ROCK_M = 0.030


def support_margin(robot: RobotProfile, theta_s: float) -> float:
    """How far (m, along the stair line) the CoG's vertical falls ahead of the rear end
    of the support, flippers in line (eq. 5), body on the stair line at θs (rad).

    The rear end is the rear tip pulley's tangent point, l_m/2 + l_r cos Δr behind
    the body origin; the vertical meets the line C_H tan θs behind the CoG. The
    lowest edge the robot rests on lies between 0 and one pitch ahead of the rear
    end; where it lies more than this margin ahead, the CoG is behind it and the
    robot rocks back onto the tread below (:func:`backward_rock`).
    """
    g = robot.geometry
    t = taper_angles(robot)
    c = cog_offsets(robot, t.front, t.rear)
    cog_foot = g.l_m / 2.0 - c.c_l - c.c_h * math.tan(theta_s)
    rear_end = -(g.l_m / 2.0 + g.l_r * math.cos(t.rear))
    return cog_foot - rear_end


def backward_rock(robot: RobotProfile, theta_s: float, pitch: float) -> float:
    """Largest drop (m, vertical) of the robot's rear onto a tread when, on the flight with its
    flippers in line, its CoG passes behind the lowest edge it rests on (0 if it never does).

    The lowest edge under the robot is u (0 < u ≤ p) ahead of the rear end of the support;
    with the support margin M (:func:`support_margin`) the CoG is behind that edge when
    u > M, and the body then turns back about the edge until the rear end meets the tread
    below it, which lies (p − u) sin θs under the stair line there (treads are horizontal,
    the line rises at θs from the edge behind). The worst case is u just over M:
    (p − M) sin θs. Not a fall: the tread catches the rear at once (a few degrees of
    pitch) — but ascending, each rock makes the belts slip and odometry overstate the
    climb, which eq. (14)'s switch relies on.
    """
    return max(0.0, pitch - support_margin(robot, theta_s)) * math.sin(theta_s)


def max_pitch_for_rock(robot: RobotProfile, theta_s: float, rock: float) -> float:
    """The pitch (m) at which :func:`backward_rock` reaches ``rock`` (m) at θs (rad)."""
    return support_margin(robot, theta_s) + rock / math.sin(theta_s)


def _fixed_point(step: Callable[[float], float | None], start: float) -> float | None:
    x: float | None = start
    for _ in range(_FIXED_POINT_ITERATIONS):
        if x is None:
            return None
        x = step(x)
    return x


class _Checks:
    """Collects refusal reasons and the flipper-range check."""

    def __init__(self, robot: RobotProfile) -> None:
        self.robot = robot
        self.reasons: list[str] = []
        self.notes: list[str] = []

    def angle(self, what: str, value: float) -> None:
        fl = self.robot.flippers
        if not fl.angle_min - 1e-9 <= value <= fl.angle_max + 1e-9:
            self.reasons.append(
                f"{what} needs {_deg(value)}, outside the flipper range {_deg(fl.angle_min)} to {_deg(fl.angle_max)}"
            )


def _basic_checks(robot: RobotProfile, stairs: StairProfile, direction: Direction, ck: _Checks) -> bool:
    """Checks that need no law; False if the stairs are too degenerate to plan at all."""
    c = robot.controller
    ts, p, n = stairs.incline, stairs.pitch, stairs.steps
    if n < 1:
        ck.reasons.append(f"steps {n} breaks n >= 1: a flight needs at least one step")
    if not 0.0 < ts < math.pi / 2.0 or p <= 0.0:
        ck.reasons.append(f"inclination {_deg(ts)} and pitch {_mm(p)} do not make a flight of stairs")
        return False
    if not c.incline_min - 1e-9 <= ts <= c.incline_max + 1e-9:
        ck.reasons.append(
            f"inclination {_deg(ts)} is outside this robot's range {_deg(c.incline_min)} to {_deg(c.incline_max)}"
        )
    g = robot.geometry
    longest = longest_pitch(robot)  # L / 2: the one L >= 2p rule (the console checks the same)
    if direction is Direction.ASCEND:
        if p > longest:
            ck.reasons.append(
                f"pitch {_mm(p)} breaks L >= 2p: L = {_mm(2.0 * longest)} allows at most {_mm(longest)} "
                f"(climbing up, the robot would at times rest on a single step edge)")
        rock = backward_rock(robot, ts, p)
        if rock > MAX_BACKWARD_ROCK_M:
            behind = p - support_margin(robot, ts)
            ck.reasons.append(
                f"pitch {_mm(p)} at {_deg(ts)}, climbing up: at every step edge the robot rocks back (its centre "
                f"of gravity passes {_mm(behind)} behind the lowest edge it rests on, its rear drops {_mm(rock)} "
                f"onto the tread below) and its belts slip, so odometry overstates the climb (eq. 14); the rock "
                f"must stay within {_mm(MAX_BACKWARD_ROCK_M)}: at {_deg(ts)} the pitch must be at most "
                f"{_mm(max_pitch_for_rock(robot, ts, MAX_BACKWARD_ROCK_M))}")
    elif p > g.l_m:
        ck.reasons.append(
            f"pitch {_mm(p)} is longer than the main track (l_m = {_mm(g.l_m)}): climbing down, the robot "
            f"rests on its main track alone when the flippers lift in the pitch-down phase (eqs. 3-4) and it "
            f"must span a pitch; the pitch must be at most {_mm(g.l_m)}")
    return n >= 1


def _common_angle_checks(plan_ts: float, d_f: float, d_r: float, robot: RobotProfile, ck: _Checks) -> None:
    c = robot.controller
    ck.angle("normal climbing front flipper (eq. 5)", d_f)
    ck.angle("normal climbing rear flipper (eq. 5)", d_r)
    for pitch in (0.0, plan_ts):  # eqs. (3), (4) are linear in the pitch: the ends bound them
        ck.angle(f"pitch-up/down front flipper at pitch {_deg(pitch)} (eq. 3)", pitch_up_front_angle(pitch, c.mu, d_f))
        ck.angle(f"pitch-up/down rear flipper at pitch {_deg(pitch)} (eq. 4)", pitch_up_rear_angle(pitch, d_r, c.delta))


def _plan_ascend(robot: RobotProfile, stairs: StairProfile, ck: _Checks) -> AscendPlan | None:
    g, c, fl = robot.geometry, robot.controller, robot.flippers
    ts, t = stairs.incline, taper_angles(robot)
    h = robot.free_fall_margin_at(ts)
    if h > c.h_max:
        ck.reasons.append(f"free-fall margin h = {_mm(h)} exceeds h_max = {_mm(c.h_max)}")

    def d0_for(theta_f: float) -> float:
        cog = cog_offsets(robot, theta_f, t.rear)  # body on the stair line: rear in line (Fig. 10a)
        return asc.edge_offset_behind_centre(cog.c_l, cog.c_h, ts, g.l_m)

    front = _fixed_point(lambda tf: asc.pitch_down_ascend_front_angle(h, d0_for(tf), ts, g), t.front)
    if front is None:
        ck.reasons.append(
            f"the front flipper ({_mm(g.l_f)}) cannot put its tip {_mm(h)} above the upper floor when the centre "
            f"of gravity passes the top edge (eq. 10 has no solution)"
        )
        return None
    d0 = d0_for(front)
    ck.angle("pitch-down ascend front flipper (eq. 10)", front)
    fall = asc.pitch_after_forward_fall(front, d0, ts, g)
    if fall is None:
        ck.reasons.append("after tipping over the top edge the front never meets the upper floor (eq. 13)")
        return None
    rear = asc.pitch_down_ascend_rear_angle(robot, stairs, d0, fall, t.rear)
    ck.angle("pitch-down ascend rear flipper (eq. 12)", rear)
    cog = cog_offsets(robot, t.front, t.rear)
    d_star = asc.cog_over_top_edge_travel(cog.c_l, cog.c_h, ts, stairs.pitch, stairs.steps, g)
    entry = asc.normal_climb_entry_offset(ts - c.e_p, stairs, g)
    lead = asc.pitch_down_switch_lead(h, ts)
    switch = max(0.0, d_star + entry - lead)
    swing = abs(front - t.front) / fl.max_rate
    lead_time = lead / abs(c.ascend_speed)
    if swing > lead_time:
        ck.reasons.append(
            f"the front flipper needs {swing:.2f} s to swing to {_deg(front)} at {_deg(fl.max_rate)}/s, but the "
            f"switch lead of {_mm(lead)} leaves only {lead_time:.2f} s at {_mm(c.ascend_speed)}/s"
        )
    return AscendPlan(
        h=h, pitch_up_exit_pitch=ts - c.e_p, edge_offset=d0, pitch_down_front=front, fall_pitch=fall,
        pitch_down_rear=rear, cog_over_edge_travel=d_star, normal_entry_offset=entry, switch_lead=lead,
        switch_distance=switch, front_swing_time=swing,
    )


def _plan_descend(robot: RobotProfile, stairs: StairProfile, ck: _Checks) -> DescendPlan | None:
    g, c, fl = robot.geometry, robot.controller, robot.flippers
    ts, t = stairs.incline, taper_angles(robot)
    ck.angle("descend-ready rear flipper (eq. 17)", c.theta_de)
    tilt = dsc.descend_ready_pitch(robot, c.theta_de)
    if tilt >= -c.e_p:
        ck.reasons.append(
            f"with the rear flipper at θde = {_deg(c.theta_de)} the body tilts only {_deg(tilt)}, within the pitch "
            f"detection error e_p = {_deg(c.e_p)}: the top edge could not be detected (eq. 20)"
        )
    for pitch in (tilt, 0.0):
        ck.angle(f"descend-ready front flipper at pitch {_deg(pitch)} (eq. 16)", dsc.descend_ready_front_angle(pitch, t.front, c.delta))
    ck.angle("pitch-up descend rear flipper at pitch 0° (eq. 19)", dsc.pitch_up_descend_rear_angle(0.0, ts, t.rear))

    def threshold_for(theta_f: float) -> float | None:
        cog = cog_offsets(robot, theta_f, t.rear)
        return dsc.normal_descend_front_threshold(cog.c_l, cog.c_h, ts, g)

    entry_front = _fixed_point(threshold_for, t.front)
    if entry_front is None:
        ck.notes.append(
            f"eq. (25) dropped: the front flipper ({_mm(g.l_f)}) cannot reach the upper floor when the centre of "
            f"gravity passes the top edge; the switch to normal climbing-down waits for the pitch alone (eq. 26)"
        )
    elif entry_front < max(fl.angle_min, dsc.front_flipper_lowest_reach(ts)):
        ck.notes.append(
            f"eq. (25) always holds: its threshold {_deg(entry_front)} lies below the front flipper's reach"
        )
    critical = dsc.critical_descend_pitch(stairs.pitch, ts, t.rear, g)
    if critical is None or critical - c.e_p <= 0.0:
        shown = "none" if critical is None else _deg(critical)
        ck.reasons.append(
            f"the switch to pitch-down descend would never fire: eq. (28) gives critical pitch {shown}, "
            f"not above e_p = {_deg(c.e_p)} (eq. 29)"
        )
        return None
    return DescendPlan(
        ready_rear=c.theta_de, ready_pitch=tilt, ready_level_pitch=-c.e_p, normal_entry_front=entry_front,
        normal_entry_pitch=ts - c.e_p, critical_pitch=critical, pitch_down_pitch=critical - c.e_p,
        k_p=c.k_p_descend, k_i=c.k_i_descend,
    )


def plan(robot: RobotProfile, stairs: StairProfile, direction: Direction) -> Plan:
    """Check the stairs against the robot and, if they are feasible, plan the climb."""
    return _plan(robot, stairs, direction, enforce=True)


def plan_physics_only(robot: RobotProfile, stairs: StairProfile, direction: Direction) -> Plan:
    """Engineering only: the plan with its refusals not enforced, for the envelope bench's
    physics-only runs (``MissionConfig(plan_checks=False)`` in the lockstep runner).

    Every reason :func:`plan` would refuse with is kept, prefixed "not enforced: ", among
    the notes; the plan is feasible whenever its laws could be computed at all (a flight
    of stairs, eq. 10 solvable, eq. 13 meets the floor, eq. 28 fires). No command, wire
    message, console or CLI flag reaches this function (tests/test_envelope.py checks).
    """
    return _plan(robot, stairs, direction, enforce=False)


def _plan(robot: RobotProfile, stairs: StairProfile, direction: Direction, *, enforce: bool) -> Plan:
    c, t = robot.controller, taper_angles(robot)
    cog = cog_offsets(robot, t.front, t.rear)
    ck = _Checks(robot)
    ascend = descend = None
    if _basic_checks(robot, stairs, direction, ck):
        _common_angle_checks(stairs.incline, t.front, t.rear, robot, ck)
        if direction is Direction.ASCEND:
            ascend = _plan_ascend(robot, stairs, ck)
        else:
            descend = _plan_descend(robot, stairs, ck)
    reasons, notes = tuple(ck.reasons), tuple(ck.notes)
    if not enforce:
        computed = (ascend if direction is Direction.ASCEND else descend) is not None
        notes = tuple(f"not enforced: {r}" for r in reasons) + notes
        reasons = () if computed else reasons
    feasible = not reasons
    return Plan(
        feasible=feasible,
        reasons=reasons,
        notes=notes,
        direction=direction,
        incline=stairs.incline,
        pitch=stairs.pitch,
        steps=stairs.steps,
        speed=c.ascend_speed if direction is Direction.ASCEND else c.descend_speed,
        delta_f=t.front,
        delta_r=t.rear,
        mu=c.mu,
        delta=c.delta,
        e_p=c.e_p,
        k_phi=c.k_phi,
        max_yaw_rate=robot.tracks.max_yaw_rate,
        tread=robot.geometry.tread,
        flipper_min=robot.flippers.angle_min,
        flipper_max=robot.flippers.angle_max,
        c_l=cog.c_l,
        c_h=cog.c_h,
        ascend=ascend if feasible else None,
        descend=descend if feasible else None,
    )
