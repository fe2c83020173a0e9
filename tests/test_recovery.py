"""Continue or retreat after a hold on the flight, tick by tick (dt = 1/200 s), with the
scripted estimator of test_core (the estimate is what the test sets): the entry table of
docs/autonomy.md, the two steps, the pre-arm checks that fit a robot on a slope."""

from __future__ import annotations

import math

import msgspec
import pytest
from test_core import KENAF, S30, Rig

from robot_agent.core import fsm, recovery
from robot_agent.core.fsm import FsmState
from robot_agent.laws.plan import plan
from shared import messages as m
from shared.messages import ArmMode, Direction, Phase, RefusalCode

DEG = math.radians
PLANS = {d: plan(KENAF, S30, d) for d in Direction}
COURSES = {d: fsm.course_for(KENAF, PLANS[d]) for d in Direction}
LEAD = PLANS[Direction.ASCEND].ascend.switch_lead  # 100 mm at 30°


def set_estimate(rig: Rig, **values) -> None:
    rig.est.est = msgspec.structs.replace(rig.est.est, **values)


def settle(rig: Rig) -> list[m.ActuatorCommand]:
    """Tick until the recovery's flippers are set (control.SETTLE_*: at most SETTLE_TIMEOUT_S); the
    tracks stand all that time. With the descent hand-over law (eq. S1) the flippers of a climb held
    early in a phase are still on their way to its angles, so setting them takes ticks."""
    from robot_agent.core.control import SETTLE_TIMEOUT_S

    out = []
    for _ in range(round(SETTLE_TIMEOUT_S / 0.005) + 10):
        if not rig.core.state.fsm.settling:
            break
        out.append(rig.tick())
    assert not rig.core.state.fsm.settling and all(o.track_left_mps == 0.0 for o in out[:-1])  # the last drives
    return out


def held_on_the_flight(direction=Direction.ASCEND, travel=0.3) -> Rig:
    """Climbing, then in normal climbing with the body at θs − 0.4° (29.6°) and the flippers in
    line (eq. 5), `travel` m into it; aborted by the rig's operator, and reset."""
    rig = Rig()
    rig.climbing(direction)
    set_estimate(rig, pitch_rad=DEG(29.6))
    while rig.phase not in (Phase.NORMAL_CLIMBING_UP, Phase.NORMAL_CLIMBING_DOWN):
        if direction is Direction.DESCEND and rig.phase is Phase.DESCEND_READY:
            set_estimate(rig, pitch_rad=DEG(-10.0))  # the tilt of eq. (20) ...
            rig.ticks(2)
            set_estimate(rig, pitch_rad=DEG(29.6))  # ... and back over the edge
        rig.tick()
        assert rig.k < 400
    rig.ticks(600)  # the flippers reach eq. (5)'s angles
    sign = 1.0 if direction is Direction.ASCEND else -1.0
    set_estimate(rig, distance_m=rig.core.estimate.distance_m + sign * travel)
    rig.tick(rig.cmd(m.Abort))
    rig.ticks(10)
    rig.tick(rig.cmd(m.Reset))
    assert rig.core.acks[0].accepted, rig.core.acks[0].text
    return rig


# ---------------------------------------------------------------- the entry table (pure)


ON_SLOPE = DEG(29.6)


def held_in(phase: Phase, direction: Direction, travel: float = 0.0, run: float = 0.0,
            level: float | None = None) -> recovery.HeldClimb:
    sign = 1.0 if direction is Direction.ASCEND else -1.0
    state = FsmState(phase=Phase.SAFE_HOLD, direction=direction, climb_phase=phase, climb_travel0_m=0.0, run_m=run,
                     level_travel0_m=level)
    return recovery.HeldClimb(COURSES[direction], state, phase, sign * travel, ON_SLOPE)


@pytest.mark.parametrize("phase,travel,run,level,continue_to,retreat_to", [
    # ascending: retreat is a descent from where the robot is
    (Phase.PITCH_UP_ASCEND, 0.1, 0.0, None, Phase.PITCH_UP_ASCEND, Phase.PITCH_DOWN_DESCEND),  # eqs. (3)-(4) both ways
    (Phase.NORMAL_CLIMBING_UP, 0.3, 0.0, None, Phase.NORMAL_CLIMBING_UP, Phase.NORMAL_CLIMBING_DOWN),  # eq. (5)
    (Phase.PITCH_DOWN_ASCEND, 0.05, 0.04, None, Phase.PITCH_DOWN_ASCEND, Phase.NORMAL_CLIMBING_DOWN),  # CoG short
    (Phase.PITCH_DOWN_ASCEND, 0.3, 0.28, None, Phase.PITCH_DOWN_ASCEND, Phase.PITCH_UP_DESCEND),  # past, pivoting
    (Phase.PITCH_DOWN_ASCEND, 0.3, 0.28, 0.28, Phase.PITCH_DOWN_ASCEND, Phase.PITCH_UP_DESCEND),  # level just now
    (Phase.PITCH_DOWN_ASCEND, 0.55, 0.52, 0.4, Phase.PITCH_DOWN_ASCEND, Phase.DESCEND_READY),  # on the upper floor
])
def test_entries_after_a_hold_in_an_ascent(phase, travel, run, level, continue_to, retreat_to):
    held = held_in(phase, Direction.ASCEND, travel, run, level)
    course, entry = recovery.plan_entry(held, ArmMode.CONTINUE, KENAF, PLANS, held.distance_m)
    assert course is held.course and entry.phase is continue_to
    assert entry.travel_m == pytest.approx(travel) and entry.run_m == run  # its progress kept
    course, entry = recovery.plan_entry(held, ArmMode.RETREAT, KENAF, PLANS, held.distance_m)
    assert course.plan.direction is Direction.DESCEND and entry.phase is retreat_to and entry.sign == -1.0


@pytest.mark.parametrize("phase,travel,pitch,retreat_to,travel_in", [  # (pitch: what the robot would read)
    (Phase.DESCEND_READY, 0.2, DEG(-10), Phase.PITCH_DOWN_ASCEND, LEAD + fsm.LANDING_PAST_EDGE_M),  # back to the arm spot
    (Phase.PITCH_UP_DESCEND, 0.1, DEG(15), Phase.PITCH_DOWN_ASCEND, LEAD + fsm.LANDING_PAST_EDGE_M),  # CoG over the floor
    (Phase.NORMAL_CLIMBING_DOWN, 0.05, ON_SLOPE, Phase.PITCH_DOWN_ASCEND, LEAD - 0.05),  # CoG 50 mm below the edge
    (Phase.NORMAL_CLIMBING_DOWN, 0.4, ON_SLOPE, Phase.NORMAL_CLIMBING_UP,
     PLANS[Direction.ASCEND].ascend.switch_distance - (0.4 - LEAD)),  # the switch of eq. (14) where it belongs
    (Phase.NORMAL_CLIMBING_DOWN, 0.7, DEG(15), Phase.PITCH_UP_ASCEND, 0.0),  # below where normal-up begins
    (Phase.PITCH_DOWN_DESCEND, 0.1, DEG(10), Phase.PITCH_UP_ASCEND, 0.0),  # eqs. (3)-(4) both ways
])
def test_retreat_entries_after_a_hold_in_a_descent(phase, travel, pitch, retreat_to, travel_in):
    held = held_in(phase, Direction.DESCEND, travel, run=travel)
    course, entry = recovery.plan_entry(held, ArmMode.RETREAT, KENAF, PLANS, held.distance_m)
    assert course.plan.direction is Direction.ASCEND and entry.phase is retreat_to
    assert entry.travel_m == pytest.approx(travel_in)
    if phase is Phase.DESCEND_READY:  # completes once it has driven the run it backed, level
        assert course.complete_m - entry.run_m == pytest.approx(travel)


def test_retreat_needs_the_other_directions_plan():
    refused = dict(PLANS)
    refused[Direction.DESCEND] = plan(KENAF, S30, Direction.DESCEND).__class__(
        **{**PLANS[Direction.DESCEND].__dict__, "feasible": False, "reasons": ("no way down",)})
    held = held_in(Phase.NORMAL_CLIMBING_UP, Direction.ASCEND, 0.3)
    assert recovery.offered(held, refused) == [ArmMode.CONTINUE]
    assert "no way down" in recovery.plan_entry(held, ArmMode.RETREAT, KENAF, refused, 0.3)


# ---------------------------------------------------------------- through the core


def test_after_a_hold_on_the_flight_arm_start_is_refused_with_the_way_out():
    rig = held_on_the_flight()
    assert rig.phase is Phase.IDLE
    tel = rig.core.telemetry()
    assert tel.recovery == [ArmMode.CONTINUE, ArmMode.RETREAT]
    assert tel.hint == "on the flight (pitch +29.6°): arm continue or retreat"
    rig.tick(rig.cmd(m.Arm, direction=Direction.ASCEND))
    ack = rig.core.acks[0]
    assert not ack.accepted and ack.code is RefusalCode.NOT_LEVEL
    assert "on the flight (pitch +29.6°): arm continue or retreat" in ack.text


def test_continue_takes_up_the_held_phase_with_its_progress_in_two_steps():
    rig = held_on_the_flight(travel=0.3)
    travel0 = rig.core.state.held.fsm.climb_travel0_m
    out = rig.ticks(50)  # a reset never starts motion
    assert all(o.track_left_mps == 0.0 == o.track_right_mps for o in out) and rig.phase is Phase.IDLE
    rig.tick(rig.cmd(m.Arm, direction=None, mode=ArmMode.CONTINUE))
    assert rig.core.acks[0].accepted and rig.phase is Phase.ARMED, rig.core.acks[0].text
    assert rig.core.state.fsm.direction is Direction.ASCEND
    assert "normal_climbing_up again, 300 mm into it" in rig.core.acks[0].text
    out = rig.ticks(20)  # armed: nothing moves until start
    assert all(o.track_left_mps == 0.0 for o in out)
    rig.tick(rig.cmd(m.Start))
    assert rig.phase is Phase.NORMAL_CLIMBING_UP and rig.core.state.held is None
    assert rig.core.state.fsm.climb_travel0_m == pytest.approx(travel0)  # the switch of eq. (14) where it was
    settle(rig)  # flippers to the phase's angles first (the perfect servo follows the references)
    out = rig.ticks(3)  # then driving
    assert out[-1].track_left_mps > 0.0 and not rig.core.state.fsm.settling


def test_a_recovery_sets_the_flippers_before_the_tracks_move():
    rig = held_on_the_flight(travel=0.3)
    folded = KENAF.controller.folded_start
    set_estimate(rig, flipper_front_rad=folded)  # (a servo that lagged far behind)
    rig.follow = False
    rig.tick(rig.cmd(m.Arm, direction=None, mode=ArmMode.CONTINUE))
    rig.tick(rig.cmd(m.Start))
    out = rig.ticks(100)
    assert all(o.track_left_mps == 0.0 for o in out) and rig.core.state.fsm.settling  # waiting for the flipper
    rig.follow = True
    k = next(i for i in range(800) if rig.tick().track_left_mps > 0.0)
    assert k > 0 and abs(rig.core.estimate.flipper_front_rad - PLANS[Direction.ASCEND].delta_f) < DEG(5.0)


def test_retreat_from_normal_climbing_up_descends_from_where_it_is():
    rig = held_on_the_flight()
    rig.tick(rig.cmd(m.Arm, direction=Direction.DESCEND, mode=ArmMode.RETREAT))
    assert rig.core.acks[0].accepted, rig.core.acks[0].text
    rig.tick(rig.cmd(m.Start))
    assert rig.phase is Phase.NORMAL_CLIMBING_DOWN and rig.core.state.fsm.direction is Direction.DESCEND
    settle(rig)
    out = rig.ticks(5)
    assert out[-1].track_left_mps < 0.0  # backward, down the flight


def test_a_retreat_from_a_descent_drives_up_again():
    rig = held_on_the_flight(Direction.DESCEND, travel=0.4)
    rig.tick(rig.cmd(m.Arm, direction=None, mode=ArmMode.RETREAT))
    assert rig.core.acks[0].accepted, rig.core.acks[0].text
    rig.tick(rig.cmd(m.Start))
    assert rig.phase is Phase.NORMAL_CLIMBING_UP and rig.core.state.fsm.direction is Direction.ASCEND
    settle(rig)
    assert rig.ticks(5)[-1].track_left_mps > 0.0


@pytest.mark.parametrize("change,words", [
    (dict(pitch_rad=DEG(15.0)), "the pitch changed from +29.6° to +15.0° since the reset"),
    (dict(distance_m=1.0), "the tracks moved"),
])
def test_a_robot_moved_since_the_reset_has_no_known_place(change, words):
    rig = held_on_the_flight()
    set_estimate(rig, **change)
    rig.tick(rig.cmd(m.Arm, direction=None, mode=ArmMode.CONTINUE))
    ack = rig.core.acks[0]
    assert not ack.accepted and ack.code is RefusalCode.NO_RECOVERY and words in ack.text
    assert "drive it by hand" in ack.text


def test_pre_arm_checks_that_fit_a_slope():
    rig = held_on_the_flight()
    # the attitude limits, not the level tolerance: 29.6° is fine; a roll beyond 25° is not
    set_estimate(rig, roll_rad=DEG(26.0))
    rig.tick(rig.cmd(m.Arm, direction=None, mode=ArmMode.RETREAT))
    assert rig.core.acks[0].code is RefusalCode.NOT_LEVEL and "|roll| 26.0° beyond 25.0°" in rig.core.acks[0].text
    set_estimate(rig, roll_rad=0.0)
    rig.tick(rig.cmd(m.Arm, direction=Direction.ASCEND, mode=ArmMode.RETREAT))  # retreat drives down
    assert rig.core.acks[0].code is RefusalCode.NO_RECOVERY and "drives to descend, not ascend" in rig.core.acks[0].text
    rig.ticks(4, frame_ok=False)  # sensors stale
    rig.tick(rig.cmd(m.Arm, direction=None, mode=ArmMode.RETREAT), frame_ok=False)
    assert rig.core.acks[0].code is RefusalCode.HOLD_ACTIVE  # (the supervisor pauses: a gap)


def test_nothing_to_recover_without_a_held_climb():
    rig = Rig()
    rig.tick(rig.cmd(m.TakeControl))
    rig.tick(rig.cmd(m.SetStairs, incline_rad=S30.incline, pitch_m=S30.pitch, steps=S30.steps))
    rig.tick(rig.cmd(m.Arm, direction=None, mode=ArmMode.CONTINUE))
    ack = rig.core.acks[0]
    assert not ack.accepted and ack.code is RefusalCode.NO_RECOVERY and "no climb was held" in ack.text
    rig.tick(rig.cmd(m.Arm, direction=None))  # start needs a direction
    assert rig.core.acks[0].code is RefusalCode.MALFORMED


def test_manual_driving_or_other_stairs_forget_the_held_climb():
    rig = held_on_the_flight()
    rig.tick(rig.cmd(m.ManualOverride, enable=True))
    assert rig.core.acks[0].accepted and "forgotten" in rig.core.acks[0].text
    rig.tick(rig.cmd(m.ManualOverride, enable=False))
    assert rig.core.state.held is None and rig.core.telemetry().recovery == []
    rig = held_on_the_flight()
    rig.tick(rig.cmd(m.SetStairs, incline_rad=DEG(30.0), pitch_m=0.3, steps=4))
    assert rig.core.acks[0].accepted and rig.core.state.held is None


def test_an_auto_disarmed_recovery_can_be_armed_again():
    rig = held_on_the_flight()
    rig.tick(rig.cmd(m.Arm, direction=None, mode=ArmMode.CONTINUE))
    rig.ticks(round(KENAF.supervisor.auto_disarm * 200) + 1)
    assert rig.phase is Phase.IDLE and rig.core.telemetry().recovery == [ArmMode.CONTINUE, ArmMode.RETREAT]
    rig.tick(rig.cmd(m.Arm, direction=None, mode=ArmMode.CONTINUE))
    assert rig.core.acks[0].accepted


def test_abort_wins_over_a_recovery_start():
    rig = held_on_the_flight()
    rig.tick(rig.cmd(m.Arm, direction=None, mode=ArmMode.RETREAT))
    start, abort = rig.cmd(m.Start), rig.cmd(m.Abort)
    rig.tick(start, abort)
    assert rig.phase is Phase.SAFE_HOLD and not rig.core.acks[0].accepted
    assert rig.core.telemetry().recovery == [ArmMode.CONTINUE, ArmMode.RETREAT]  # still there after the reset
