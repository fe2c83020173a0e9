"""Phase → flipper references and phase-transition guards, over a feasible Plan.

This is the table of docs/laws.md as code, for the stair FSM: each function
takes the plan and the current estimate (pitch, roll, flipper angle, distance;
rad, m, s) and returns references or a bool. Pure; the guards change nothing.
References are raw law outputs: clamp and rate-limit them with
:func:`robot_agent.laws.common.limit_flipper_refs` before they leave the agent.
"""

from __future__ import annotations

from robot_agent.laws import common as laws
from robot_agent.laws import ascend as laws_ascend
from robot_agent.laws import descend as laws_descend
from robot_agent.laws.common import FlipperRefs, TrackSpeeds
from robot_agent.laws.descend import PIState
from robot_agent.laws.plan import AscendPlan, DescendPlan, Plan
from shared.messages import Phase
from shared.profiles import Geometry


class NotPlanned(ValueError):
    """The plan has no part for this direction (refused, or planned the other way)."""


def _ascend(plan: Plan) -> AscendPlan:
    if plan.ascend is None:
        raise NotPlanned("this plan has no ascent (refused, or planned for descending)")
    return plan.ascend


def _descend(plan: Plan) -> DescendPlan:
    if plan.descend is None:
        raise NotPlanned("this plan has no descent (refused, or planned for ascending)")
    return plan.descend


# ---------------------------------------------------------------- references per phase


def pitch_up_ascend_refs(plan: Plan, pitch: float) -> FlipperRefs:
    """Eqs. (3), (4): front belt at arctan(1/μ), rear belt δ above the floor."""
    return FlipperRefs(
        laws.pitch_up_front_angle(pitch, plan.mu, plan.delta_f),
        laws.pitch_up_rear_angle(pitch, plan.delta_r, plan.delta),
    )


def normal_climbing_refs(plan: Plan) -> FlipperRefs:
    """Eq. (5), both normal phases: flippers in line with the main track."""
    return laws.normal_flipper_angles(plan.delta_f, plan.delta_r)


def pitch_down_ascend_refs(plan: Plan) -> FlipperRefs:
    """Eqs. (10), (12) as re-derived: fixed angles from the plan."""
    a = _ascend(plan)
    return FlipperRefs(a.pitch_down_front, a.pitch_down_rear)


def descend_ready_refs(plan: Plan, pitch: float) -> FlipperRefs:
    """Eqs. (16), (17): front belt δ above the upper floor, rear pushed down to θde."""
    return FlipperRefs(
        laws_descend.descend_ready_front_angle(pitch, plan.delta_f, plan.delta),
        laws_descend.descend_ready_rear_angle(_descend(plan).ready_rear),
    )


def pitch_up_descend_refs(plan: Plan, state: PIState, pitch: float, dt: float) -> tuple[FlipperRefs, PIState]:
    """Eqs. (18), (19): PI on the front flipper toward θs; rear belt along the slope.
    Start each pitch-up descend phase with ``PIState()``; dt (s) is the control period."""
    d = _descend(plan)
    front, state = laws_descend.pitch_up_descend_front_angle(
        state, pitch, plan.incline, dt, d.k_p, d.k_i, plan.flipper_min, plan.flipper_max
    )
    return FlipperRefs(front, laws_descend.pitch_up_descend_rear_angle(pitch, plan.incline, plan.delta_r)), state


def pitch_down_descend_refs(plan: Plan, pitch: float) -> FlipperRefs:
    """Eqs. (3), (4) again (paper §5.7)."""
    return pitch_up_ascend_refs(plan, pitch)


def flipper_refs(
    phase: Phase, plan: Plan, pitch: float, state: PIState = PIState(), dt: float = 0.0
) -> tuple[FlipperRefs, PIState] | None:
    """References for any climbing phase (None for the others: idle, paused, ...)."""
    if phase is Phase.PITCH_UP_ASCEND:
        return pitch_up_ascend_refs(plan, pitch), state
    if phase in (Phase.NORMAL_CLIMBING_UP, Phase.NORMAL_CLIMBING_DOWN):
        return normal_climbing_refs(plan), state
    if phase is Phase.PITCH_DOWN_ASCEND:
        return pitch_down_ascend_refs(plan), state
    if phase is Phase.DESCEND_READY:
        return descend_ready_refs(plan, pitch), state
    if phase is Phase.PITCH_UP_DESCEND:
        return pitch_up_descend_refs(plan, state, pitch, dt)
    if phase is Phase.PITCH_DOWN_DESCEND:
        return pitch_down_descend_refs(plan, pitch), state
    return None


def steered_track_speeds(plan: Plan, roll: float, max_speed: float) -> TrackSpeeds:
    """Eqs. (6)–(8) for the normal phases: heading error from roll, yaw rate
    −k_φ ϕ, belt speeds at the plan's speed, saturated to max_speed (m/s)."""
    phi = laws.heading_error_from_roll(roll, plan.incline)
    omega = laws.yaw_rate_command(phi, plan.k_phi, plan.max_yaw_rate)
    return laws.saturate_track_speeds(laws.track_speeds(plan.speed, omega, plan.tread), max_speed)


# ---------------------------------------------------------------- transition guards


def pitch_up_ascend_complete(plan: Plan, pitch: float) -> bool:
    """→ normal climbing-up, eq. (9)."""
    return laws.pitch_up_ascend_done(pitch, plan.incline, plan.e_p)


def pitch_down_ascend_due(plan: Plan, distance_in_normal: float) -> bool:
    """→ pitch-down ascend, eq. (14): distance (m) travelled since normal climbing-up began."""
    return laws_ascend.pitch_down_ascend_due(distance_in_normal, _ascend(plan).switch_distance)


def descend_ready_tilted(plan: Plan, pitch: float) -> bool:
    """The descend-ready tilt has been seen (remember it: eq. 20 needs it)."""
    return laws_descend.descend_ready_tilted(pitch, plan.e_p)


def descend_ready_complete(plan: Plan, pitch: float, was_tilted: bool) -> bool:
    """→ pitch-up descend, eq. (20)."""
    return laws_descend.descend_ready_done(pitch, plan.e_p, was_tilted)


def pitch_up_descend_complete(plan: Plan, pitch: float, front_angle: float, geometry: Geometry | None = None) -> bool:
    """→ normal climbing-down, eqs. (25)–(26); front_angle is the measured front flipper (rad).

    With the robot's ``geometry`` the threshold of eq. (25) is taken at the measured pitch
    (eq. 25*, :func:`robot_agent.laws.descend.normal_descend_front_threshold_at_pitch`);
    without it, at θs as printed (the plan's ``normal_entry_front``)."""
    d = _descend(plan)
    threshold = d.normal_entry_front if geometry is None else \
        laws_descend.normal_descend_front_threshold_at_pitch(plan.c_l, plan.c_h, pitch, geometry)  # eq. (25*)
    return laws_descend.pitch_up_descend_done(front_angle, pitch, threshold, plan.incline, plan.e_p)


def pitch_down_descend_due(plan: Plan, pitch: float) -> bool:
    """→ pitch-down descend, eq. (29)."""
    return laws_descend.pitch_down_descend_due(pitch, _descend(plan).critical_pitch, plan.e_p)


def climb_complete(plan: Plan, pitch: float) -> bool:
    """End of pitch-down ascend / pitch-down descend: level within e_p (not in the paper;
    the FSM should also require some travel in the phase, docs/laws.md)."""
    return laws.level_reached(pitch, plan.e_p)
