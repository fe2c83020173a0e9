"""The safety supervisor, tick by tick (dt = 1/200 s), against the rules of docs/safety.md."""

from __future__ import annotations

import dataclasses
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robot_agent.core.supervisor import (
    HoldCommand,
    SupervisorInputs,
    SupervisorLimits,
    SupervisorState,
    hold_output,
    motion_allowed,
    request_reset,
    reset_refusal,
    supervise,
    worst,
)
from shared import messages
from shared.messages import HoldReason, PauseReason, RefusalCode
from shared.profiles import load_robot

DT = 1 / 200  # control tick, s
ROBOT = load_robot("kenaf")
LIMITS = SupervisorLimits.from_profile(ROBOT)
DEG = math.pi / 180


def nominal(k: int, **over) -> SupervisorInputs:
    """Tick k of a healthy climb: fresh frame and heartbeat, level, flippers on target."""
    t = k * DT
    base = dict(t_s=t, newest_frame_t_s=t, last_heartbeat_t_s=t, armed_or_moving=True,
                pitch_rad=30 * DEG, roll_rad=0.0,
                flipper_front_ref_rad=10 * DEG, flipper_front_meas_rad=10 * DEG,
                flipper_rear_ref_rad=-5 * DEG, flipper_rear_meas_rad=-5 * DEG)
    base.update(over)
    return SupervisorInputs(**base)


def run(inputs, state=None, limits=LIMITS):
    """Feed a sequence of inputs; the state after every tick."""
    state = state or SupervisorState()
    out = []
    for i in inputs:
        state = supervise(state, i, limits)
        out.append(state)
    return out


def first_hold(states) -> int | None:
    return next((k for k, s in enumerate(states) if s.holding), None)


def first_pause(states) -> int | None:
    return next((k for k, s in enumerate(states) if s.pausing), None)


GRACE_TICKS = round(LIMITS.sensor_grace_s / DT)  # 0.25 s = 50 ticks
STALE = GRACE_TICKS + 10  # a frame this many ticks old is beyond the grace time: a latched hold


# ---------------------------------------------------------------- limits


def test_limits_come_from_the_kenaf_profile_in_si():
    # kenaf.toml: heartbeat 0.5 s, 3 IMU periods at 200 Hz, 60°/25°, 0.25 s, 25° for 1.5 s
    assert LIMITS.heartbeat_timeout_s == pytest.approx(0.5)
    assert LIMITS.stale_after_s == pytest.approx(0.015)
    assert LIMITS.pitch_limit_rad == pytest.approx(math.radians(60))
    assert LIMITS.roll_limit_rad == pytest.approx(math.radians(25))
    assert LIMITS.attitude_debounce_s == pytest.approx(0.25)
    assert LIMITS.tracking_error_limit_rad == pytest.approx(math.radians(25))
    assert LIMITS.tracking_error_time_s == pytest.approx(1.5)
    assert LIMITS.sensor_grace_s == pytest.approx(0.25) and LIMITS.imu_stuck_frames == 10
    assert LIMITS.pause_settle_s == 2 * LIMITS.stale_after_s


def test_bad_limits_name_the_field():
    with pytest.raises(ValueError, match="heartbeat_timeout_s"):
        dataclasses.replace(LIMITS, heartbeat_timeout_s=float("nan"))
    with pytest.raises(ValueError, match="overrun_ticks"):
        dataclasses.replace(LIMITS, overrun_ticks=0)


def test_precedence_is_the_briefs_order():
    order = [HoldReason.ABORT, HoldReason.SENSOR_NONFINITE, HoldReason.IMU_STUCK, HoldReason.SENSOR_STALE,
             HoldReason.ATTITUDE_LIMIT, HoldReason.HEARTBEAT_LOST, HoldReason.FLIPPER_TRACKING,
             HoldReason.LOOP_OVERRUN]
    for i, better in enumerate(order):
        for milder in order[i + 1:]:
            assert worst([milder, better]) is better
            assert worst([better, milder, HoldReason.NONE]) is better
    assert worst([]) is HoldReason.NONE


def test_a_healthy_climb_never_holds():
    states = run(nominal(k) for k in range(2000))
    assert first_hold(states) is None
    assert motion_allowed(states[-1]) and states[-1].status is messages.SupervisorState.OK


# ---------------------------------------------------------------- heartbeat


def test_heartbeat_loss_holds_after_the_timeout_within_one_tick():
    last_beat_tick = 100
    states = run(nominal(k, last_heartbeat_t_s=min(k, last_beat_tick) * DT) for k in range(400))
    k = first_hold(states)
    assert k is not None
    age = (k - last_beat_tick) * DT
    assert 0.5 < age <= 0.5 + DT + 1e-12  # not before the timeout, at most one tick after
    assert states[k].reason is HoldReason.HEARTBEAT_LOST


def test_no_heartbeat_hold_while_idle():
    states = run(nominal(k, armed_or_moving=False, last_heartbeat_t_s=None) for k in range(400))
    assert first_hold(states) is None
    old = run(nominal(k, armed_or_moving=False, last_heartbeat_t_s=0.0) for k in range(400))
    assert first_hold(old) is None


def test_armed_without_any_heartbeat_holds_at_once():
    states = run([nominal(0, last_heartbeat_t_s=None)])
    assert states[0].holding and states[0].reason is HoldReason.HEARTBEAT_LOST


# ---------------------------------------------------------------- stale sensors


def test_frames_stop_pause_after_three_imu_periods_and_hold_after_the_grace_time():
    last_frame_tick = 50
    states = run(nominal(k, newest_frame_t_s=min(k, last_frame_tick) * DT) for k in range(200))
    # 200 Hz IMU: 3 periods = 15 ms = 3 ticks; older than that is the 4th tick: a pause
    assert not states[last_frame_tick + 3].pausing and motion_allowed(states[last_frame_tick + 3])
    assert first_pause(states) == last_frame_tick + 4
    paused = states[last_frame_tick + 4]
    assert paused.pause is PauseReason.SENSOR_GAP and not paused.holding and not motion_allowed(paused)
    assert "0.020 s old" in paused.pause_detail
    # older than the grace time (0.25 s = 50 ticks): the 51st tick latches sensor_stale
    assert first_hold(states) == last_frame_tick + GRACE_TICKS + 1
    held = states[last_frame_tick + GRACE_TICKS + 1]
    assert held.reason is HoldReason.SENSOR_STALE and not held.pausing and "grace 0.250 s" in held.detail


def test_a_gap_shorter_than_the_grace_time_pauses_then_goes_on_by_itself():
    # frames stop after tick 50 and come back at tick 70 (a 0.1 s gap)
    frames = [k if k <= 50 or k >= 70 else 50 for k in range(120)]
    states = run(nominal(k, newest_frame_t_s=frames[k] * DT, flipper_front_meas_rad=(10 + k) * DEG)
                 for k in range(120))
    assert first_hold(states) is None
    assert first_pause(states) == 54
    # flippers frozen where measured when the pause began (not where they drift to)
    assert hold_output(states[60]) == HoldCommand(0.0, 0.0, pytest.approx(64 * DEG), pytest.approx(-5 * DEG))
    # fresh again at 70: the pause ends once the data has stayed fresh for the settle time (30 ms)
    assert all(s.pausing for s in states[54:76]) and not states[76].pausing
    assert motion_allowed(states[76]) and states[76].frozen_flipper_front_rad is None


def test_a_stream_that_never_stays_fresh_latches_after_the_grace_time():
    # a frame every 25 ms: each gap pauses, and the data never stays fresh for the settle time
    frames = [k - k % 5 for k in range(200)]
    states = run(nominal(k, newest_frame_t_s=frames[k] * DT) for k in range(200))
    k = first_hold(states)
    assert k is not None and states[k].reason is HoldReason.SENSOR_STALE
    assert "longer than the grace time" in states[k].detail
    assert (k - first_pause(states)) * DT == pytest.approx(LIMITS.sensor_grace_s + DT)


def test_frames_sampled_long_ago_count_as_old_by_their_lag():
    lagged = run(nominal(k, frame_lag_s=0.1 if k >= 10 else 0.0) for k in range(40))
    assert first_pause(lagged) == 10 and "sampled 0.100 s before it arrived" in lagged[10].pause_detail
    held = run(nominal(k, frame_lag_s=0.4 if k >= 10 else 0.0) for k in range(40))
    assert first_hold(held) == 10 and held[10].reason is HoldReason.SENSOR_STALE


def test_zero_grace_holds_at_the_stale_limit_as_before():
    limits = dataclasses.replace(LIMITS, sensor_grace_s=0.0)
    states = run((nominal(k, newest_frame_t_s=min(k, 50) * DT) for k in range(80)), limits=limits)
    assert first_pause(states) is None and first_hold(states) == 54


def test_stale_limit_follows_the_imu_rate_not_the_tick():
    robot = dataclasses.replace(ROBOT, imu=dataclasses.replace(ROBOT.imu, rate=100.0))
    limits = SupervisorLimits.from_profile(robot)  # 3 periods of 10 ms = 30 ms = 6 ticks
    frames = [k - k % 2 for k in range(200)]  # a 100 Hz IMU under a 200 Hz loop
    last = 100
    states = run([nominal(k, newest_frame_t_s=min(frames[k], last) * DT) for k in range(200)],
                 limits=limits)
    assert first_pause(states) == last + 7


def test_no_frame_ever_holds_only_when_armed():
    idle = run(nominal(k, newest_frame_t_s=None, armed_or_moving=False) for k in range(100))
    assert first_hold(idle) is None
    armed = run([nominal(0, newest_frame_t_s=None)])
    assert armed[0].reason is HoldReason.SENSOR_STALE


# ---------------------------------------------------------------- non-finite data


@pytest.mark.parametrize("over", [
    dict(pitch_rad=float("nan")),
    dict(roll_rad=float("inf")),
    dict(frame_finite=False),
    dict(flipper_rear_meas_rad=float("-inf")),
    dict(flipper_front_ref_rad=float("nan")),
])
def test_non_finite_data_holds_at_once(over):
    states = run([nominal(0), nominal(1), nominal(2, **over)])
    assert first_hold(states) == 2
    assert states[2].reason is HoldReason.SENSOR_NONFINITE


def test_non_finite_data_holds_even_while_idle():
    states = run([nominal(0, armed_or_moving=False, pitch_rad=float("nan"))])
    assert states[0].reason is HoldReason.SENSOR_NONFINITE


def test_invalid_estimate_holds_only_when_armed():
    assert first_hold(run(nominal(k, estimate_valid=False, armed_or_moving=False)
                          for k in range(50))) is None
    assert run([nominal(0, estimate_valid=False)])[0].reason is HoldReason.SENSOR_NONFINITE


def test_nan_flipper_reading_freezes_at_the_last_finite_one():
    states = run([nominal(0, flipper_front_meas_rad=12 * DEG),
                  nominal(1, flipper_front_meas_rad=float("nan"))])
    cmd = hold_output(states[-1])
    assert cmd.flipper_front_rad == pytest.approx(12 * DEG)
    assert cmd.flipper_rear_rad == pytest.approx(-5 * DEG)


# ---------------------------------------------------------------- attitude


DEBOUNCE_TICKS = 50  # 0.25 s at 200 Hz


@pytest.mark.parametrize("axis,value", [("pitch_rad", 61 * DEG), ("pitch_rad", -61 * DEG),
                                        ("roll_rad", 26 * DEG), ("roll_rad", -26 * DEG)])
def test_attitude_spike_shorter_than_debounce_does_not_hold(axis, value):
    start = 20
    spike = range(start, start + DEBOUNCE_TICKS)  # 50 samples span 0.245 s < 0.25 s
    states = run(nominal(k, **({axis: value} if k in spike else {})) for k in range(300))
    assert first_hold(states) is None


@pytest.mark.parametrize("axis,value", [("pitch_rad", 61 * DEG), ("roll_rad", -26 * DEG)])
def test_persistent_attitude_excess_holds_exactly_when_debounce_elapsed(axis, value):
    start = 20
    states = run(nominal(k, **({axis: value} if k >= start else {})) for k in range(300))
    assert first_hold(states) == start + DEBOUNCE_TICKS  # t − t_first = 0.25 s, to the tick
    assert states[start + DEBOUNCE_TICKS].reason is HoldReason.ATTITUDE_LIMIT


def test_repeated_short_spikes_restart_the_debounce():
    # 49 ticks over the limit, 1 tick under, again and again: never 0.25 s in a row
    states = run(nominal(k, pitch_rad=(61 if k % 50 else 59) * DEG) for k in range(1000))
    assert first_hold(states) is None


def test_at_the_limit_is_not_beyond():
    states = run(nominal(k, pitch_rad=60 * DEG - 1e-9, roll_rad=25 * DEG - 1e-9)
                 for k in range(300))
    assert first_hold(states) is None


def test_zero_debounce_holds_on_the_first_excess():
    limits = dataclasses.replace(LIMITS, attitude_debounce_s=0.0)
    states = run([nominal(0), nominal(1, roll_rad=30 * DEG)], limits=limits)
    assert first_hold(states) == 1


# ---------------------------------------------------------------- flipper tracking


TRACKING_TICKS = 300  # 1.5 s at 200 Hz


def test_a_servo_lagging_a_rate_limited_reference_does_not_hold():
    # reference ramps at the flipper rate limit; the servo follows it as a first-order lag
    rate, gain = ROBOT.flippers.max_rate, ROBOT.sim.flipper_servo_gain
    ref, meas, inputs = 0.0, 0.0, []
    for k in range(600):
        ref = min(ref + rate * DT, 150 * DEG)
        meas += gain * (ref - meas) * DT
        inputs.append(nominal(k, flipper_front_ref_rad=ref, flipper_front_meas_rad=meas,
                              flipper_rear_ref_rad=-ref, flipper_rear_meas_rad=-meas))
    assert first_hold(run(inputs)) is None


def test_transient_tracking_error_does_not_hold():
    # the front flipper stalls 30° short for 1.0 s, then catches up
    stall = range(100, 300)
    states = run(nominal(k, flipper_front_meas_rad=(10 - 30 if k in stall else 10) * DEG)
                 for k in range(800))
    assert first_hold(states) is None


@pytest.mark.parametrize("pair", ["front", "rear"])
def test_sustained_tracking_error_holds_after_the_tracking_time(pair):
    start = 100
    key = f"flipper_{pair}_meas_rad"
    states = run(nominal(k, **({key: 40 * DEG} if k >= start else {})) for k in range(800))
    assert first_hold(states) == start + TRACKING_TICKS
    assert states[start + TRACKING_TICKS].reason is HoldReason.FLIPPER_TRACKING


def test_no_reference_means_no_tracking_check():
    states = run(nominal(k, flipper_front_ref_rad=None, flipper_front_meas_rad=90 * DEG)
                 for k in range(800))
    assert first_hold(states) is None


# ---------------------------------------------------------------- loop overrun


def test_overruns_pause_only_when_consecutive_and_hold_when_they_go_on():
    n = LIMITS.overrun_ticks
    assert n == 5  # the documented choice
    pattern = ([True] * (n - 1) + [False]) * 20  # bursts of n − 1: never n in a row
    states = run(nominal(k, loop_overrun=o) for k, o in enumerate(pattern))
    assert first_hold(states) is None and first_pause(states) is None
    assert states[-1].overrun_total == 20 * (n - 1)
    # n in a row pause; back on time, the pause ends after the settle time
    states = run(nominal(k, loop_overrun=10 <= k < 20) for k in range(40))
    assert first_pause(states) == 10 + n - 1 and states[10 + n - 1].pause is PauseReason.LOOP_OVERRUN
    assert first_hold(states) is None and not states[26].pausing and states[25].pausing
    # a loop that keeps overrunning for longer than the grace time latches loop_overrun
    states = run(nominal(k, loop_overrun=k >= 10) for k in range(100))
    k = first_hold(states)
    assert k == 10 + n - 1 + GRACE_TICKS + 1 and states[k].reason is HoldReason.LOOP_OVERRUN


def test_a_stalled_loop_pauses_if_short_and_holds_if_long():
    short = run([nominal(0), nominal(20, loop_late_s=0.1, loop_overrun=True), nominal(21), nominal(22),
                 nominal(23), nominal(24)])
    assert short[1].pause is PauseReason.LOOP_OVERRUN and "stalled 0.100 s" in short[1].pause_detail
    assert first_hold(short) is None and short[-1].pausing
    short = run([nominal(0), nominal(20, loop_late_s=0.1, loop_overrun=True)] + [nominal(k) for k in range(21, 28)])
    assert first_hold(short) is None and short[-2].pausing and not short[-1].pausing
    long = run([nominal(0), nominal(200, loop_late_s=0.6, loop_overrun=True)])
    assert long[1].reason is HoldReason.LOOP_OVERRUN and "stalled 0.600 s" in long[1].detail


def test_a_stuck_imu_holds_with_its_own_reason():
    n = LIMITS.imu_stuck_frames
    states = run(nominal(k, imu_same_frames=max(0, k - 9)) for k in range(40))
    k = first_hold(states)
    assert k == 9 + n and states[k].reason is HoldReason.IMU_STUCK
    assert f"{n} IMU frames in a row" in states[k].detail


def test_a_hold_during_a_pause_keeps_the_pauses_flipper_targets():
    states = run([nominal(0), nominal(5, newest_frame_t_s=0.0, flipper_front_meas_rad=40 * DEG),
                  nominal(6, newest_frame_t_s=0.0, abort_requested=True, abort_by="'alice'",
                          flipper_front_meas_rad=30 * DEG)])
    assert states[1].pausing and states[2].holding and not states[2].pausing
    assert states[2].detail == "abort by 'alice'"
    assert hold_output(states[2]).flipper_front_rad == pytest.approx(40 * DEG)


# ---------------------------------------------------------------- abort, precedence, latch


def test_abort_holds_regardless_of_everything_else():
    for armed in (True, False):
        states = run([nominal(0, armed_or_moving=armed), nominal(1, armed_or_moving=armed,
                                                                 abort_requested=True)])
        assert not states[0].holding
        assert states[1].holding and states[1].reason is HoldReason.ABORT


def test_abort_and_stale_in_one_tick_reason_is_abort():
    s = run([nominal(0), nominal(STALE, newest_frame_t_s=0.0, abort_requested=True)])[-1]
    assert s.reason is HoldReason.ABORT
    assert s.active == (HoldReason.ABORT, HoldReason.SENSOR_STALE)


def test_stale_then_abort_becomes_abort():
    states = run([nominal(0), nominal(STALE, newest_frame_t_s=0.0),
                  nominal(STALE + 1, newest_frame_t_s=0.0, abort_requested=True)])
    assert states[1].reason is HoldReason.SENSOR_STALE
    assert states[2].reason is HoldReason.ABORT
    assert states[2].seen == (HoldReason.ABORT, HoldReason.SENSOR_STALE)


def test_abort_then_stale_stays_abort():
    states = run([nominal(0, abort_requested=True), nominal(STALE, newest_frame_t_s=0.0)])
    assert states[1].reason is HoldReason.ABORT
    assert states[1].active == (HoldReason.SENSOR_STALE,)
    assert states[1].seen == (HoldReason.ABORT, HoldReason.SENSOR_STALE)


def test_milder_condition_does_not_replace_the_reason():
    states = run([nominal(0), nominal(STALE, newest_frame_t_s=0.0),
                  nominal(STALE + 1, newest_frame_t_s=0.0, loop_overrun=True, last_heartbeat_t_s=None)])
    assert states[-1].reason is HoldReason.SENSOR_STALE
    assert HoldReason.HEARTBEAT_LOST in states[-1].active


def test_hold_latches_after_the_cause_clears():
    states = run([nominal(0, pitch_rad=float("nan"))] + [nominal(k) for k in range(1, 1000)])
    assert all(s.holding for s in states)
    assert states[-1].reason is HoldReason.SENSOR_NONFINITE and states[-1].active == ()
    assert states[-1].hold_t_s == 0.0


# ---------------------------------------------------------------- hold output and reset


def latched_stale():
    """Held for stale sensors at tick 60 (0.3 s without a frame: beyond the grace time),
    flippers measured 40° / −20° at that moment."""
    return run([nominal(0), nominal(STALE, newest_frame_t_s=0.0, flipper_front_meas_rad=40 * DEG,
                                    flipper_rear_meas_rad=-20 * DEG)])[-1]


def test_hold_output_stops_tracks_and_freezes_flippers_where_measured_at_the_latch():
    s = latched_stale()
    # the flippers sag afterwards; the targets stay where they were at the latch
    for k in range(STALE + 1, STALE + 100):
        s = supervise(s, nominal(k, flipper_front_meas_rad=35 * DEG), LIMITS)
    assert hold_output(s) == HoldCommand(0.0, 0.0, pytest.approx(40 * DEG), pytest.approx(-20 * DEG))


def test_reset_is_refused_while_the_cause_persists_and_changes_nothing():
    s = latched_stale()
    still_stale = nominal(STALE + 1, newest_frame_t_s=0.0)
    after, ok, text = request_reset(s, still_stale, LIMITS)
    assert not ok and after is s
    assert "sensor_stale" in text and "old" in text


@pytest.mark.parametrize("over,word", [
    (dict(abort_requested=True), "abort"),
    (dict(pitch_rad=70 * DEG), "pitch"),  # beyond the limit now, even before any debounce
    (dict(roll_rad=float("nan")), "nan"),
    (dict(flipper_rear_meas_rad=40 * DEG), "rear flipper"),
])
def test_reset_is_refused_for_any_cause_present_now(over, word):
    s = latched_stale()
    after, ok, text = request_reset(s, nominal(STALE + 10, **over), LIMITS)
    assert not ok and after is s and word in text.lower()


@pytest.mark.parametrize("over,code", [
    (dict(newest_frame_t_s=0.0), RefusalCode.SENSORS_STALE),
    (dict(newest_frame_t_s=(STALE + 5) * DT), RefusalCode.SENSORS_STALE),  # a gap short enough to pause
    (dict(pitch_rad=float("nan")), RefusalCode.SENSORS_STALE),
    (dict(roll_rad=-30 * DEG), RefusalCode.NOT_LEVEL),
    (dict(abort_requested=True), RefusalCode.HOLD_ACTIVE),
    (dict(), RefusalCode.NONE),
])
def test_reset_refusal_codes_for_the_ack(over, code):
    assert reset_refusal(latched_stale(), nominal(STALE + 10, **over), LIMITS)[0] is code
    assert reset_refusal(SupervisorState(), nominal(20), LIMITS)[0] is RefusalCode.NOT_HOLDING


def test_reset_refused_while_overruns_continue():
    s = latched_stale()
    for k in range(STALE + 1, STALE + 10):
        s = supervise(s, nominal(k, loop_overrun=True), LIMITS)
    _, ok, text = request_reset(s, nominal(STALE + 9, loop_overrun=True), LIMITS)
    assert not ok and "overrun" in text


def test_reset_when_not_holding_is_refused():
    s = SupervisorState()
    after, ok, text = request_reset(s, nominal(0), LIMITS)
    assert not ok and after is s and "not holding" in text


def test_reset_accepted_once_the_cause_cleared_but_never_moves():
    s = latched_stale()
    s = supervise(s, nominal(STALE + 1), LIMITS)  # frames are back
    s, ok, text = request_reset(s, nominal(STALE + 1), LIMITS)
    assert ok and "accepted" in text
    assert not s.holding and s.reason is HoldReason.NONE and s.status is messages.SupervisorState.OK
    # the FSM (wrongly) still reports a moving phase: the output stays the hold
    for k in range(STALE + 2, STALE + 30):
        s = supervise(s, nominal(k), LIMITS)
        assert not motion_allowed(s)
        assert hold_output(s) == HoldCommand(0.0, 0.0, pytest.approx(40 * DEG), pytest.approx(-20 * DEG))
    # once seen disarmed, a fresh arm may move again
    s = supervise(s, nominal(STALE + 30, armed_or_moving=False), LIMITS)
    assert motion_allowed(s) and not s.holding


def test_a_new_hold_after_a_reset_freezes_the_new_angles():
    s = latched_stale()
    s = supervise(s, nominal(STALE + 1), LIMITS)
    s, ok, _ = request_reset(s, nominal(STALE + 1), LIMITS)
    s = supervise(s, nominal(STALE + 2, armed_or_moving=False), LIMITS)
    s = supervise(s, nominal(STALE + 3, abort_requested=True, flipper_front_meas_rad=5 * DEG,
                             flipper_front_ref_rad=5 * DEG), LIMITS)
    assert ok and s.reason is HoldReason.ABORT and s.hold_t_s == pytest.approx((STALE + 3) * DT)
    assert hold_output(s).flipper_front_rad == pytest.approx(5 * DEG)


# ---------------------------------------------------------------- properties


tick_inputs = st.builds(
    dict,
    frame_gap=st.sampled_from([0, 0, 1, 3, 4, 6, 30, 60]),
    beat_gap=st.sampled_from([0, 0, 0, 120]),
    pitch_deg=st.sampled_from([0.0, 30.0, 65.0, float("nan")]),
    front_err_deg=st.sampled_from([0.0, 0.0, 30.0]),
    overrun=st.booleans(),
    armed=st.booleans(),
    reset=st.sampled_from([False, False, False, True]),
    abort_now=st.sampled_from([False] * 30 + [True]),
)


@settings(max_examples=60, deadline=None)
@given(st.lists(tick_inputs, min_size=1, max_size=120))
def test_invariants_over_random_ticks(ticks):
    s = SupervisorState()
    for k, d in enumerate(ticks):
        t = k * DT
        i = SupervisorInputs(
            t_s=t, newest_frame_t_s=t - d["frame_gap"] * DT, last_heartbeat_t_s=t - d["beat_gap"] * DT,
            armed_or_moving=d["armed"], pitch_rad=d["pitch_deg"] * DEG,
            flipper_front_ref_rad=d["front_err_deg"] * DEG, flipper_front_meas_rad=0.0,
            abort_requested=d["abort_now"], loop_overrun=d["overrun"])
        before = s
        s = supervise(s, i, LIMITS)
        if before.holding:  # latched, and the reason only ever gets worse
            assert s.holding
            assert list(HoldReason).index(s.reason) <= list(HoldReason).index(before.reason)
        if d["abort_now"]:
            assert s.holding and s.reason is HoldReason.ABORT
        assert not (s.holding and s.pausing)  # a hold supersedes a pause
        if s.pausing:
            assert not motion_allowed(s) and s.pause is not PauseReason.OPERATOR
        if s.holding:
            assert s.reason is worst(s.seen) and not motion_allowed(s)
            assert hold_output(s).track_left_mps == 0.0 == hold_output(s).track_right_mps
        if d["reset"]:
            after, ok, _ = request_reset(s, i, LIMITS)
            assert (after is s) != ok
            if ok:
                assert not motion_allowed(after)
            s = after
