"""Phase → actuator command: flipper references and main-track speeds (docs/autonomy.md).

Pure functions over the plan and the estimate (SI: m, m/s, rad, rad/s, s).
The flipper references come from robot_agent.laws.phase_refs (the laws), clamped to
the joint range and rate limited to ``robot.flippers.max_rate`` by
:func:`robot_agent.laws.common.limit_flipper_refs`, always starting from what was sent
last tick, so no phase change, pause or hold ever makes a reference jump.
"""

from __future__ import annotations

import math

import msgspec

from robot_agent.laws import common as laws
from robot_agent.laws import descend as laws_descend
from robot_agent.laws import phase_refs
from robot_agent.core.fsm import Course
from robot_agent.laws.common import FlipperRefs, TrackSpeeds
from robot_agent.laws.descend import PIState
from shared.messages import ManualSetpoint, Phase
from shared.profiles import RobotProfile

STOPPED = TrackSpeeds(0.0, 0.0)
# Landing after pitch-down ascend: the flippers fold back in line at this rate
# (rad/s), a third of Kenaf's 60°/s, so that the nose comes down onto the upper
# floor slowly (the body pivots on the top edge; about 3 s for 60°).
LANDING_RATE_RADPS = math.radians(20.0)


class ControlState(msgspec.Struct, frozen=True):
    """What the controller carries between ticks: the PI of eq. (18)."""

    pi: PIState = msgspec.field(default_factory=PIState)
    pi_phase_t_s: float | None = None  # start of the pitch-up descend phase the PI belongs to


def straight(speed: float) -> TrackSpeeds:
    """Both belts at the plan's speed (m/s)."""
    return TrackSpeeds(speed, speed)


def heading_corrected(course: Course, heading_error: float | None, max_speed: float) -> TrackSpeeds:
    """Normal climbing: belts at the plan's speed, steered so that ϕ → 0 (m/s).

    Ω = −k_φ ϕ (eq. 6) with ϕ from roll and θs (eq. 8, done by the estimator,
    None where the body is not on the slope: then no correction)."""
    plan = course.plan
    if heading_error is None:
        return straight(plan.speed)
    omega = laws.yaw_rate_command(heading_error, plan.k_phi, plan.max_yaw_rate)  # eq. (6)
    return laws.saturate_track_speeds(laws.track_speeds(plan.speed, omega, plan.tread), max_speed)


def landing_targets(course: Course, previous: FlipperRefs, dt: float) -> FlipperRefs:
    """Pitch-down ascend once the CoG is over the upper floor: both flippers back in
    line (eq. 5) at LANDING_RATE_RADPS from the last references (rad), so the nose
    comes down slowly and the rear flipper clears the top edge. Not in the paper,
    which ends the phase once the body is on the floor (docs/autonomy.md)."""
    normal = phase_refs.normal_climbing_refs(course.plan)
    return FlipperRefs(laws.rate_limit(previous.front, normal.front, LANDING_RATE_RADPS, dt),
                       laws.rate_limit(previous.rear, normal.rear, LANDING_RATE_RADPS, dt))


def climb_targets(phase: Phase, course: Course, pitch: float, landing: bool, previous: FlipperRefs,
                  state: ControlState, phase_t_s: float, dt: float) -> tuple[FlipperRefs, ControlState]:
    """Unlimited flipper targets (rad) of a climbing phase and the next controller state.

    ``landing``: in pitch-down ascend, the CoG is over the upper floor
    (:func:`robot_agent.core.fsm.cog_over_upper_floor`): fold back in line. Without
    shock mitigation (the paper's baseline) the pitch-down phases keep the
    normal-climbing angles of eq. (5).
    """
    plan = course.plan
    if not course.shock_mitigation and phase in (Phase.PITCH_DOWN_ASCEND, Phase.PITCH_DOWN_DESCEND):
        return phase_refs.normal_climbing_refs(plan), state
    if phase is Phase.PITCH_DOWN_ASCEND and landing:
        return landing_targets(course, previous, dt), state
    if phase is Phase.PITCH_UP_DESCEND:
        pi = state.pi if state.pi_phase_t_s == phase_t_s else PIState()  # a new phase starts a new PI
        refs, pi = phase_refs.pitch_up_descend_refs(plan, pi, pitch, dt)
        return refs, ControlState(pi, phase_t_s)
    out = phase_refs.flipper_refs(phase, plan, pitch)
    if out is None:
        raise ValueError(f"{phase.value} is not a climbing phase")
    if course.shock_mitigation and course.geometry is not None and phase in HANDOVER_PHASES:
        return handover_targets(course, previous, out[0], pitch, dt), state
    return out[0], state


# A continue or retreat enters a phase with the tracks standing until the flipper references
# have reached the phase's angles and the flippers are within SETTLE_TOLERANCE_RAD of them
# (or SETTLE_TIMEOUT_S passed: a flipper that cannot get there is the tracking check's case).
SETTLE_REF_RAD = math.radians(0.5)
SETTLE_TOLERANCE_RAD = math.radians(5.0)
SETTLE_TIMEOUT_S = 3.0


def law_targets(phase: Phase, course: Course, pitch: float) -> FlipperRefs | None:
    """The phase's flipper targets (rad) where they follow from the plan and the pitch alone
    (None for pitch-up descend, whose PI carries state, and for non-climbing phases)."""
    if phase is Phase.PITCH_UP_DESCEND or phase not in _LAW_PHASES:
        return None
    if not course.shock_mitigation and phase in (Phase.PITCH_DOWN_ASCEND, Phase.PITCH_DOWN_DESCEND):
        return phase_refs.normal_climbing_refs(course.plan)
    out = phase_refs.flipper_refs(phase, course.plan, pitch)
    return None if out is None else out[0]


_LAW_PHASES = frozenset({Phase.PITCH_UP_ASCEND, Phase.NORMAL_CLIMBING_UP, Phase.PITCH_DOWN_ASCEND,
                         Phase.DESCEND_READY, Phase.NORMAL_CLIMBING_DOWN, Phase.PITCH_DOWN_DESCEND})


def flippers_set(sent: FlipperRefs, target: FlipperRefs, measured: FlipperRefs) -> bool:
    """The references sent (rad) have reached the target and the flippers are near them."""
    return (abs(sent.front - target.front) <= SETTLE_REF_RAD and abs(sent.rear - target.rear) <= SETTLE_REF_RAD
            and abs(measured.front - sent.front) <= SETTLE_TOLERANCE_RAD
            and abs(measured.rear - sent.rear) <= SETTLE_TOLERANCE_RAD)


# Descending, the body's support passes from one part to another at the start of these two
# phases: from the front flipper on the upper floor to the main track on the flight (normal
# climbing-down), and from the front flipper on an edge and the rear flipper on the lower floor
# to the main track (pitch-down descend). There the flippers turn at the hand-over rate (eq. S1).
HANDOVER_PHASES = frozenset({Phase.NORMAL_CLIMBING_UP, Phase.NORMAL_CLIMBING_DOWN, Phase.PITCH_DOWN_DESCEND})


def handover_targets(course: Course, previous: FlipperRefs, target: FlipperRefs, pitch: float,
                     dt: float) -> FlipperRefs:
    """Descending, where the support changes hands: each flipper moves from its last reference
    toward the phase's law at the hand-over rate (eq. S1: the body part on its pivot rises or
    sinks no faster than the robot drives), so the body is lowered onto the main track, not
    dropped. Not in the paper (docs/laws.md)."""
    g, plan = course.geometry, course.plan
    assert g is not None
    max_rate = math.inf  # the servo's own limit is applied afterwards (limited())
    front_rate = laws_descend.support_handover_rate(plan.speed, g.l_f, previous.front + pitch, max_rate)
    rear_rate = laws_descend.support_handover_rate(plan.speed, g.l_r, previous.rear - pitch, max_rate)
    return FlipperRefs(laws.rate_limit(previous.front, target.front, front_rate, dt),
                       laws.rate_limit(previous.rear, target.rear, rear_rate, dt))


# Pitch-down descend (eq. S2): the speed never falls below this share of the plan's.
PITCH_DOWN_MIN_SPEED_FRACTION = 0.2


def climb_tracks(phase: Phase, course: Course, heading_error: float | None, max_speed: float,
                 pitch_rate: float = 0.0) -> TrackSpeeds:
    """Belt speeds (m/s) of a climbing phase: the plan's speed (+ up, − down, backward),
    steered by eq. (6) in the normal phases only (ϕ is observable on the slope). In
    pitch-down descend, with shock mitigation, slowed so that the pitch (rate pitch_rate,
    rad/s, from the estimator) falls no faster than |v| / l_m (eq. S2)."""
    if phase in (Phase.NORMAL_CLIMBING_UP, Phase.NORMAL_CLIMBING_DOWN):
        return heading_corrected(course, heading_error, max_speed)
    if phase is Phase.PITCH_DOWN_DESCEND and course.shock_mitigation and course.geometry is not None:
        v = course.plan.speed
        return straight(laws_descend.pitch_rate_limited_speed(
            v, pitch_rate, abs(v) / course.geometry.l_m, PITCH_DOWN_MIN_SPEED_FRACTION))  # eq. (S2)
    return straight(course.plan.speed)


def limited(previous: FlipperRefs, target: FlipperRefs, robot: RobotProfile, dt: float) -> FlipperRefs:
    """Targets (rad) clamped to the joint range and rate limited from ``previous`` over dt (s)."""
    return laws.limit_flipper_refs(previous, target, robot.flippers, dt)


def manual_command(setpoint: ManualSetpoint | None, previous: FlipperRefs, robot: RobotProfile,
                   dt: float) -> tuple[TrackSpeeds, FlipperRefs]:
    """Manual override: ``setpoint`` is the operator's, already judged fresh with the deadman
    held (None otherwise: tracks stop, flippers hold).

    Speed (m/s) and yaw rate (rad/s) clamped to the profile, mapped by skid
    steering; flipper rates (rad/s) clamped to max_rate and integrated from the
    last references over dt (s), clamped to the joint range."""
    if setpoint is None:
        return STOPPED, previous
    tr, fl = robot.tracks, robot.flippers
    speed = _clamp(_finite_or_zero(setpoint.speed_mps), tr.max_speed)
    yaw = _clamp(_finite_or_zero(setpoint.yaw_rate_radps), tr.max_yaw_rate)
    tracks = laws.saturate_track_speeds(laws.track_speeds(speed, yaw, robot.geometry.tread), tr.max_speed)
    front = previous.front + _clamp(_finite_or_zero(setpoint.flipper_front_rate_radps), fl.max_rate) * dt
    rear = previous.rear + _clamp(_finite_or_zero(setpoint.flipper_rear_rate_radps), fl.max_rate) * dt
    return tracks, FlipperRefs(laws.clamp_flipper(front, fl), laws.clamp_flipper(rear, fl))


def _clamp(x: float, limit: float) -> float:
    return max(-limit, min(limit, x))


def _finite_or_zero(x: float) -> float:
    return x if math.isfinite(x) else 0.0
