"""The safety supervisor: a pure function of (state, inputs, limits), run every tick.

It latches a hold on any hold condition (``shared.messages.HoldReason``; the
enum order is the precedence, worst first) and keeps it until an operator's
reset is accepted. Rules (docs/safety.md):

* abort always wins; the worst active condition is the reason, and while
  holding a worse condition replaces the reason, a milder one does not;
* a hold latches: conditions clearing do not clear it;
* graded responses: a short, harmless interruption — sensor data older than
  the stale limit but not older than ``sensor_grace_s``, or a loop that
  overran its period a few times or stalled shorter than the grace time —
  *pauses* instead (:attr:`SupervisorState.pause`: motion stops, flippers
  freeze) and the pause ends by itself once the cause has been gone for the
  settle time; a pause that lasts longer than the grace time latches a hold;
* a reset is refused (and changes nothing) while any cause is present now;
  an accepted reset never permits motion by itself: :func:`motion_allowed`
  stays False until the FSM has been seen disarmed (``armed_or_moving`` False).

Call order within a tick: :func:`supervise` first, then, if the operator asked
for it, :func:`request_reset` with the same inputs. All times are the agent's
clock in seconds; angles in radians.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import msgspec
from msgspec.structs import replace

from shared import messages
from shared.messages import HoldReason, PauseReason
from shared.profiles import RobotProfile

# Ticks are k·dt in floating point; 1 ns absorbs the rounding so that a
# threshold lands on the tick the arithmetic intends, and is far below any tick.
TIME_EPS_S = 1e-9

# Consecutive overrun ticks that hold. One or two late ticks are a GC pause or a
# scheduler hiccup on a shared machine and harmless; five in a row (25 ms at
# 200 Hz, the same order as the 15 ms stale-sensor limit) means the loop cannot
# keep its rate. In that time Kenaf moves ≤ 1.25 mm at 50 mm/s, its flippers ≤ 1.5°.
LOOP_OVERRUN_TICKS = 5

_RANK = {reason: i for i, reason in enumerate(HoldReason)}
_PAUSE_RANK = {reason: i for i, reason in enumerate(PauseReason)}
# A pause that lasts longer than the grace time latches the hold of its kind.
PAUSE_HOLDS = {PauseReason.SENSOR_GAP: HoldReason.SENSOR_STALE, PauseReason.LOOP_OVERRUN: HoldReason.LOOP_OVERRUN,
               PauseReason.SLIPPING: HoldReason.SLIPPING}


def worst(reasons: tuple[HoldReason, ...] | list[HoldReason]) -> HoldReason:
    """The worst of some hold reasons by the enum's precedence; NONE if there are none."""
    real = [r for r in reasons if r is not HoldReason.NONE]
    return min(real, key=_RANK.__getitem__) if real else HoldReason.NONE


def _sorted(reasons: set[HoldReason]) -> tuple[HoldReason, ...]:
    return tuple(sorted(reasons - {HoldReason.NONE}, key=_RANK.__getitem__))


@dataclass(frozen=True)
class SupervisorLimits:
    """Thresholds in SI: seconds, radians, ticks."""

    heartbeat_timeout_s: float  # holder's heartbeat older than this holds (armed or moving)
    stale_after_s: float  # newest sensor frame older than this holds
    pitch_limit_rad: float  # |pitch| beyond this, debounced, holds
    roll_limit_rad: float  # |roll| beyond this, debounced, holds
    attitude_debounce_s: float  # how long the attitude excess must persist
    tracking_error_limit_rad: float  # |flipper reference − measured| beyond this ...
    tracking_error_time_s: float  # ... for this long holds
    overrun_ticks: int = LOOP_OVERRUN_TICKS  # consecutive loop overruns that pause
    sensor_grace_s: float = 0.25  # data older than stale_after_s pauses; older than this holds (0: no pauses)
    imu_stuck_frames: int = 10  # this many bit-identical IMU frames in a row while driving hold

    @property
    def pause_settle_s(self) -> float:
        """How long the cause of a pause must stay away before the pause ends by itself (s):
        twice the stale limit (30 ms, six fresh frames at 200 Hz). A stream whose frames keep
        coming more than the stale limit apart is never fresh that long, so it stays paused
        and latches after the grace time instead of stuttering."""
        return 2.0 * self.stale_after_s

    def __post_init__(self) -> None:
        for name in ("heartbeat_timeout_s", "stale_after_s", "pitch_limit_rad", "roll_limit_rad",
                     "attitude_debounce_s", "tracking_error_limit_rad", "tracking_error_time_s",
                     "sensor_grace_s"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"SupervisorLimits.{name} = {v!r}; expected a finite number >= 0")
        if isinstance(self.overrun_ticks, bool) or not isinstance(self.overrun_ticks, int) \
                or self.overrun_ticks < 1:
            raise ValueError(f"SupervisorLimits.overrun_ticks = {self.overrun_ticks!r}; "
                             "expected a whole number >= 1")
        if isinstance(self.imu_stuck_frames, bool) or not isinstance(self.imu_stuck_frames, int) \
                or self.imu_stuck_frames < 2:
            raise ValueError(f"SupervisorLimits.imu_stuck_frames = {self.imu_stuck_frames!r}; "
                             "expected a whole number >= 2")

    @classmethod
    def from_profile(cls, robot: RobotProfile) -> SupervisorLimits:
        s, f = robot.supervisor, robot.flippers
        return cls(
            heartbeat_timeout_s=s.heartbeat_timeout,
            stale_after_s=s.stale_imu_periods / robot.imu.rate,
            pitch_limit_rad=s.pitch_limit,
            roll_limit_rad=s.roll_limit,
            attitude_debounce_s=s.attitude_debounce,
            tracking_error_limit_rad=f.tracking_error_limit,
            tracking_error_time_s=f.tracking_error_time,
            sensor_grace_s=s.sensor_grace,
            imu_stuck_frames=s.imu_stuck_frames,
        )


class SupervisorInputs(msgspec.Struct, frozen=True):
    """What the supervisor looks at in one tick (agent clock, s; angles, rad).

    ``last_heartbeat_t_s`` is the arrival time of the *control holder's* newest
    heartbeat (``Authority.heartbeat_t_s``), None if nobody holds control.
    A flipper reference of None means no target is commanded (not checked).
    ``estimate_valid`` is the estimator's own flag; an invalid estimate while
    armed or moving is missing data (held as sensor_nonfinite).
    ``frame_lag_s`` is how much longer than usual the newest frame took from its
    sampling (its stamp) to its arrival: the data's age is the arrival age plus
    this lag. ``imu_same_frames`` counts the newest frames in a row whose IMU
    readings are bit-identical while the tracks move (0 while they stand).
    ``loop_late_s`` is how late this tick started (a stall of the loop).
    ``watchdog`` is "" or why the agent's watchdog saw the control loop stuck while
    its process ran (robot_agent.node.watchdog): held at once as loop_overrun.
    ``untrusted_sensor`` is "" or why the edge refused sensor frames as not the
    driver's stream just now (robot_agent.node.sensor_guard): held at once as
    untrusted_sensor_stream, and a reset is refused while it is set.
    ``slip_travel_m`` is the belt travel on the flight since the last progress
    signature (robot_agent.estimation.progress; 0 outside the normal climbing
    phases); beyond ``slip_limit_m`` it pauses (``slipping``), and a slipping pause
    that lasts longer than the grace time latches the hold ``slipping``.
    """

    t_s: float
    newest_frame_t_s: float | None = None
    frame_finite: bool = True
    estimate_valid: bool = True
    pitch_rad: float = 0.0
    roll_rad: float = 0.0
    flipper_front_ref_rad: float | None = None
    flipper_front_meas_rad: float = 0.0
    flipper_rear_ref_rad: float | None = None
    flipper_rear_meas_rad: float = 0.0
    last_heartbeat_t_s: float | None = None
    armed_or_moving: bool = False
    abort_requested: bool = False
    loop_overrun: bool = False
    abort_by: str = ""  # who aborted this tick (operator ids, for the hold's words)
    frame_lag_s: float = 0.0
    imu_same_frames: int = 0
    loop_late_s: float = 0.0
    untrusted_sensor: str = ""
    watchdog: str = ""  # "" or why the agent's watchdog saw the loop stuck (robot_agent.node.watchdog)
    slip_travel_m: float = 0.0
    slip_limit_m: float = math.inf


class HoldCommand(msgspec.Struct, frozen=True):
    """The safe-hold actuator output: belts stopped, flippers held where they were.

    A flipper angle of None means no finite angle was ever measured: command no
    new target for that pair (repeat the last one sent, or none).
    """

    track_left_mps: float
    track_right_mps: float
    flipper_front_rad: float | None
    flipper_rear_rad: float | None


class SupervisorState(msgspec.Struct, frozen=True):
    """Supervisor state between ticks. ``SupervisorState()`` is the start: OK."""

    holding: bool = False
    reason: HoldReason = HoldReason.NONE
    active: tuple[HoldReason, ...] = ()  # conditions holding at the last tick, worst first
    seen: tuple[HoldReason, ...] = ()  # every condition active since the hold latched
    hold_t_s: float | None = None  # when the hold latched
    detail: str = ""  # why, in words, for the reason (set when the reason is set)
    frozen_flipper_front_rad: float | None = None  # measured when the hold latched
    frozen_flipper_rear_rad: float | None = None
    last_finite_front_rad: float | None = None  # newest finite measurement seen
    last_finite_rear_rad: float | None = None
    attitude_excess_since_s: float | None = None  # first tick of the current excess
    front_tracking_since_s: float | None = None
    rear_tracking_since_s: float | None = None
    overrun_streak: int = 0  # consecutive overrun ticks
    overrun_total: int = 0
    must_pass_idle: bool = False  # set by an accepted reset; cleared once seen disarmed
    pause: PauseReason = PauseReason.NONE  # a short interruption pauses motion (never OPERATOR here)
    pause_t_s: float | None = None  # when the pause began
    pause_detail: str = ""  # why, in words
    pause_clear_since_s: float | None = None  # first tick of the current run without its cause

    @property
    def status(self) -> messages.SupervisorState:
        return messages.SupervisorState.HOLD if self.holding else messages.SupervisorState.OK

    @property
    def pausing(self) -> bool:
        return self.pause is not PauseReason.NONE


def motion_allowed(state: SupervisorState) -> bool:
    """Whether the core may output anything but :func:`hold_output` this tick."""
    return not state.holding and not state.must_pass_idle and state.pause is PauseReason.NONE


def hold_command(flipper_front_rad: float | None, flipper_rear_rad: float | None) -> HoldCommand:
    """Belts at 0 m/s, flippers targeted at the given angles (a non-finite one becomes None)."""

    def keep(a: float | None) -> float | None:
        return a if a is not None and math.isfinite(a) else None

    return HoldCommand(0.0, 0.0, keep(flipper_front_rad), keep(flipper_rear_rad))


def hold_output(state: SupervisorState) -> HoldCommand:
    """The hold command for this state: flippers frozen at the angles of the latch
    (of the pause's start while pausing)."""
    return hold_command(state.frozen_flipper_front_rad, state.frozen_flipper_rear_rad)


# ---------------------------------------------------------------- conditions


def _finite(*values: float | None) -> bool:
    for v in values:  # a loop, not all(genexpr): this runs six times a tick
        if v is not None and not math.isfinite(v):
            return False
    return True


def _data_age(inputs: SupervisorInputs) -> float | None:
    """Age (s) of the newest sensor data: since its arrival, plus its lag by the stamps."""
    if inputs.newest_frame_t_s is None:
        return None
    return inputs.t_s - inputs.newest_frame_t_s + inputs.frame_lag_s


def _age_words(inputs: SupervisorInputs, age: float, limit: float, what: str) -> str:
    lag = f", sampled {inputs.frame_lag_s:.3f} s before it arrived" if inputs.frame_lag_s > TIME_EPS_S else ""
    return f"newest sensor data is {age:.3f} s old{lag} ({what} {limit:.3f} s)"


def _instant_conditions(inputs: SupervisorInputs, limits: SupervisorLimits
                        ) -> tuple[dict[HoldReason, str], dict[PauseReason, str]]:
    """Conditions present now (no debounce), with the words that explain them: those that
    hold at once, and the short interruptions that pause (sensor gap, loop stall)."""
    out: dict[HoldReason, str] = {}
    pause: dict[PauseReason, str] = {}
    i, t = inputs, inputs.t_s
    if i.abort_requested:
        out[HoldReason.ABORT] = f"abort by {i.abort_by}" if i.abort_by else "operator abort"
    if i.untrusted_sensor:
        out[HoldReason.UNTRUSTED_SENSOR_STREAM] = i.untrusted_sensor
    if not i.frame_finite:
        out[HoldReason.SENSOR_NONFINITE] = "the newest sensor frame holds a NaN or infinite value"
    elif not _finite(i.pitch_rad, i.roll_rad, i.flipper_front_meas_rad, i.flipper_rear_meas_rad,
                     i.flipper_front_ref_rad, i.flipper_rear_ref_rad):
        out[HoldReason.SENSOR_NONFINITE] = "the estimate or a flipper angle is NaN or infinite"
    elif not i.estimate_valid and i.armed_or_moving:
        out[HoldReason.SENSOR_NONFINITE] = "the estimator reports its estimate invalid"
    if i.imu_same_frames >= limits.imu_stuck_frames:
        out[HoldReason.IMU_STUCK] = (f"{i.imu_same_frames} IMU frames in a row with bit-identical gyro and "
                                     f"accelerometer readings while the tracks move (limit {limits.imu_stuck_frames})")
    age = _data_age(i)
    if age is None:
        if i.armed_or_moving:
            out[HoldReason.SENSOR_STALE] = "no sensor frame has arrived"
    elif age > limits.sensor_grace_s + TIME_EPS_S and age > limits.stale_after_s + TIME_EPS_S:
        out[HoldReason.SENSOR_STALE] = _age_words(i, age, limits.sensor_grace_s, "grace")
    elif age > limits.stale_after_s + TIME_EPS_S:
        pause[PauseReason.SENSOR_GAP] = _age_words(i, age, limits.stale_after_s, "limit")
    if i.armed_or_moving:
        if i.last_heartbeat_t_s is None:
            out[HoldReason.HEARTBEAT_LOST] = "no operator heartbeat"
        elif t - i.last_heartbeat_t_s > limits.heartbeat_timeout_s + TIME_EPS_S:
            out[HoldReason.HEARTBEAT_LOST] = (
                f"operator heartbeat is {t - i.last_heartbeat_t_s:.3f} s old "
                f"(limit {limits.heartbeat_timeout_s:.3f} s)")
    late = i.loop_late_s
    if i.watchdog:  # the loop was stuck while its process ran: latched, however long the stall
        out[HoldReason.LOOP_OVERRUN] = i.watchdog
    elif late > limits.stale_after_s + TIME_EPS_S:
        if late > limits.sensor_grace_s + TIME_EPS_S:
            out[HoldReason.LOOP_OVERRUN] = (f"the control loop stalled {late:.3f} s "
                                            f"(grace {limits.sensor_grace_s:.3f} s)")
        else:
            pause[PauseReason.LOOP_OVERRUN] = f"the control loop stalled {late:.3f} s"
    if i.slip_travel_m > i.slip_limit_m:
        pause[PauseReason.SLIPPING] = (f"the belts ran {i.slip_travel_m * 1000.0:.0f} mm with no step-edge signature "
                                       f"(limit {i.slip_limit_m * 1000.0:.0f} mm)")
    return out, pause


def _attitude_excess(inputs: SupervisorInputs, limits: SupervisorLimits) -> str:
    """Words for an attitude beyond the limits now, "" if within (or unknown)."""
    if not (inputs.estimate_valid and _finite(inputs.pitch_rad, inputs.roll_rad)):
        return ""
    parts = []
    if abs(inputs.pitch_rad) > limits.pitch_limit_rad:
        parts.append(f"|pitch| {math.degrees(abs(inputs.pitch_rad)):.1f}° beyond "
                     f"{math.degrees(limits.pitch_limit_rad):.1f}°")
    if abs(inputs.roll_rad) > limits.roll_limit_rad:
        parts.append(f"|roll| {math.degrees(abs(inputs.roll_rad)):.1f}° beyond "
                     f"{math.degrees(limits.roll_limit_rad):.1f}°")
    return ", ".join(parts)


def _tracking_error(ref: float | None, meas: float) -> float:
    """|reference − measured| (rad); 0 where no reference is commanded or a value is unknown."""
    if ref is None or not _finite(ref, meas):
        return 0.0
    return abs(ref - meas)


def _since(prev: float | None, now_exceeding: bool, t_s: float) -> float | None:
    """Start time of an excess that is still going on; None once it stops."""
    if not now_exceeding:
        return None
    return t_s if prev is None else prev


def _lasted(since: float | None, t_s: float, duration_s: float) -> bool:
    return since is not None and t_s - since >= duration_s - TIME_EPS_S


# ---------------------------------------------------------------- the supervisor


def supervise(state: SupervisorState, inputs: SupervisorInputs,
              limits: SupervisorLimits) -> SupervisorState:
    """One tick: update the debounce timers; start, keep or end a pause; latch or escalate the hold."""
    t = inputs.t_s
    conditions, pausable = _instant_conditions(inputs, limits)

    attitude_words = _attitude_excess(inputs, limits)
    attitude_since = _since(state.attitude_excess_since_s, bool(attitude_words), t)
    if _lasted(attitude_since, t, limits.attitude_debounce_s):
        conditions[HoldReason.ATTITUDE_LIMIT] = (
            f"{attitude_words} for {t - attitude_since:.3f} s")

    err_front = _tracking_error(inputs.flipper_front_ref_rad, inputs.flipper_front_meas_rad)
    err_rear = _tracking_error(inputs.flipper_rear_ref_rad, inputs.flipper_rear_meas_rad)
    front_since = _since(state.front_tracking_since_s, err_front > limits.tracking_error_limit_rad, t)
    rear_since = _since(state.rear_tracking_since_s, err_rear > limits.tracking_error_limit_rad, t)
    if front_since is not None or rear_since is not None:  # (most ticks neither lags)
        lagging = [f"{name} flipper {math.degrees(err):.1f}° off its reference for {t - since:.3f} s"
                   for name, err, since in (("front", err_front, front_since), ("rear", err_rear, rear_since))
                   if _lasted(since, t, limits.tracking_error_time_s)]
        if lagging:
            conditions[HoldReason.FLIPPER_TRACKING] = "; ".join(lagging)

    streak = state.overrun_streak + 1 if inputs.loop_overrun else 0
    if streak >= limits.overrun_ticks and PauseReason.LOOP_OVERRUN not in pausable:
        pausable[PauseReason.LOOP_OVERRUN] = f"{streak} consecutive control loop overruns"
    if state.pause is not PauseReason.NONE and not state.holding:
        lasted = t - state.pause_t_s if state.pause_t_s is not None else 0.0
        if lasted > limits.sensor_grace_s + TIME_EPS_S:  # not short after all: latch
            held = PAUSE_HOLDS[state.pause]
            conditions.setdefault(held, f"paused {lasted:.3f} s, longer than the grace time "
                                        f"{limits.sensor_grace_s:.3f} s ({state.pause_detail})")

    front = inputs.flipper_front_meas_rad
    rear = inputs.flipper_rear_meas_rad
    last_front = front if _finite(front) else state.last_finite_front_rad
    last_rear = rear if _finite(rear) else state.last_finite_rear_rad

    active = _sorted(set(conditions)) if conditions else ()
    new = replace(
        state,
        active=active,
        attitude_excess_since_s=attitude_since,
        front_tracking_since_s=front_since,
        rear_tracking_since_s=rear_since,
        overrun_streak=streak,
        overrun_total=state.overrun_total + (1 if inputs.loop_overrun else 0),
        last_finite_front_rad=last_front,
        last_finite_rear_rad=last_rear,
    )
    if new.must_pass_idle and not inputs.armed_or_moving:
        # The FSM is disarmed after the reset: a fresh arm may move again.
        new = replace(new, must_pass_idle=False, frozen_flipper_front_rad=None,
                      frozen_flipper_rear_rad=None)
    if not active:
        return _paused(new, pausable, t, limits, last_front, last_rear) if pausable or new.pausing else new
    top = active[0]
    if not state.holding:
        if state.pausing:  # the robot is frozen already: keep the pause's targets
            last_front, last_rear = state.frozen_flipper_front_rad, state.frozen_flipper_rear_rad
        return replace(new, holding=True, must_pass_idle=False, reason=top, detail=conditions[top],
                       seen=active, hold_t_s=t,
                       frozen_flipper_front_rad=last_front, frozen_flipper_rear_rad=last_rear,
                       pause=PauseReason.NONE, pause_t_s=None, pause_detail="", pause_clear_since_s=None)
    seen = _sorted(set(state.seen) | set(active))
    if _RANK[top] < _RANK[state.reason]:
        return replace(new, reason=top, detail=conditions[top], seen=seen)
    return replace(new, seen=seen)


def _paused(new: SupervisorState, pausable: dict[PauseReason, str], t: float, limits: SupervisorLimits,
            front: float | None, rear: float | None) -> SupervisorState:
    """Start, keep or end a pause (no hold condition is present this tick)."""
    if new.holding:
        return new  # a hold supersedes any pause
    if pausable:
        top = min(pausable, key=_PAUSE_RANK.__getitem__)
        if not new.pausing:
            frozen = {} if new.frozen_flipper_front_rad is not None or new.frozen_flipper_rear_rad is not None \
                else dict(frozen_flipper_front_rad=front, frozen_flipper_rear_rad=rear)
            return replace(new, pause=top, pause_t_s=t, pause_detail=pausable[top], pause_clear_since_s=None,
                           **frozen)
        if _PAUSE_RANK[top] < _PAUSE_RANK[new.pause]:
            return replace(new, pause=top, pause_detail=pausable[top], pause_clear_since_s=None)
        return replace(new, pause_clear_since_s=None) if new.pause_clear_since_s is not None else new
    clear = new.pause_clear_since_s if new.pause_clear_since_s is not None else t
    if t - clear >= limits.pause_settle_s - TIME_EPS_S:  # gone for the settle time: go on by itself
        frozen = {} if new.must_pass_idle else dict(frozen_flipper_front_rad=None, frozen_flipper_rear_rad=None)
        return replace(new, pause=PauseReason.NONE, pause_t_s=None, pause_detail="", pause_clear_since_s=None,
                       **frozen)
    return replace(new, pause_clear_since_s=clear)


def reset_refusal(state: SupervisorState, inputs: SupervisorInputs,
                  limits: SupervisorLimits) -> tuple[messages.RefusalCode, str]:
    """Why a reset would be refused now: (code, text); (NONE, "") if it would be accepted.

    Every cause is judged as it is *now*, without debounce: an attitude beyond its
    limit this tick refuses, however briefly it has been so.
    """
    code = messages.RefusalCode
    if not state.holding:
        return code.NOT_HOLDING, "reset refused: the supervisor is not holding"
    causes, pausable = _instant_conditions(inputs, limits)
    if PauseReason.SENSOR_GAP in pausable:
        causes.setdefault(HoldReason.SENSOR_STALE, pausable[PauseReason.SENSOR_GAP])
    if PauseReason.LOOP_OVERRUN in pausable:
        causes.setdefault(HoldReason.LOOP_OVERRUN, pausable[PauseReason.LOOP_OVERRUN])
    attitude_words = _attitude_excess(inputs, limits)
    if attitude_words:
        causes[HoldReason.ATTITUDE_LIMIT] = attitude_words
    for name, ref, meas in (("front", inputs.flipper_front_ref_rad, inputs.flipper_front_meas_rad),
                            ("rear", inputs.flipper_rear_ref_rad, inputs.flipper_rear_meas_rad)):
        err = _tracking_error(ref, meas)
        if err > limits.tracking_error_limit_rad and HoldReason.FLIPPER_TRACKING not in causes:
            causes[HoldReason.FLIPPER_TRACKING] = f"{name} flipper {math.degrees(err):.1f}° off its reference"
    if state.overrun_streak >= limits.overrun_ticks:
        causes[HoldReason.LOOP_OVERRUN] = f"{state.overrun_streak} consecutive loop overruns"
    if not causes:
        return code.NONE, ""
    ordered = _sorted(set(causes))
    text = "reset refused while a cause persists: " + "; ".join(
        f"{r.value} ({causes[r]})" for r in ordered)
    top = ordered[0]
    if top in (HoldReason.UNTRUSTED_SENSOR_STREAM, HoldReason.SENSOR_STALE, HoldReason.SENSOR_NONFINITE):
        return code.SENSORS_STALE, text
    if top is HoldReason.ATTITUDE_LIMIT:
        return code.NOT_LEVEL, text
    return code.HOLD_ACTIVE, text


def request_reset(state: SupervisorState, inputs: SupervisorInputs,
                  limits: SupervisorLimits) -> tuple[SupervisorState, bool, str]:
    """An operator's reset: (state, accepted, text). A refused reset returns ``state`` itself.

    Accepted → OK, but :func:`motion_allowed` stays False (hold output, frozen
    flippers) until :func:`supervise` sees ``armed_or_moving`` False: the FSM must
    go to idle (disarmed) and the operator arm and start anew.
    """
    refused_code, text = reset_refusal(state, inputs, limits)
    if refused_code is not messages.RefusalCode.NONE:
        return state, False, text
    cleared = replace(
        state, holding=False, reason=HoldReason.NONE, active=(), seen=(), hold_t_s=None,
        detail="", attitude_excess_since_s=None, front_tracking_since_s=None,
        rear_tracking_since_s=None, must_pass_idle=True, pause=PauseReason.NONE, pause_t_s=None,
        pause_detail="", pause_clear_since_s=None,
    )
    return cleared, True, f"reset accepted (was holding for {state.reason.value}); arm again to move"
