"""The stair FSM, tick by tick, with scripted estimate snapshots (no simulator).

Each test tells a story in its comments; the phase sequence is asserted per
tick. Thresholds come from the profile (θs, e_p) or from the plan the FSM is
given (the plan is tested in test_laws.py); the completion distances are
checked against the geometry they promise, built with shared.robot_geometry.
"""

from __future__ import annotations

import functools
import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from robot_agent.core import fsm
from robot_agent.core.fsm import FsmState, Snapshot, Trigger
from robot_agent.laws.plan import plan
from shared import robot_geometry as rg
from shared import stair_geometry as sg
from shared.messages import Direction, Phase
from shared.profiles import load_robot, load_stairs

KENAF = load_robot("kenaf")
G, C = KENAF.geometry, KENAF.controller
DEG = math.radians
DT = 1 / 200
S30 = load_stairs("paper-30-200")
S45 = load_stairs("paper-45-200")


@functools.cache
def course(stairs, direction, mitigation=True):
    return fsm.course_for(KENAF, plan(KENAF, stairs, direction), mitigation)


def started(direction: Direction, t=0.0) -> FsmState:
    s = fsm.fire(FsmState(), Trigger.ARM, t, 0.0, direction)
    return fsm.fire(s, Trigger.START, t, 0.0)


def run(state: FsmState, c: fsm.Course, ticks):
    """Feed (pitch_rad, front_flipper_rad, odometry_m) per tick; the phase after each."""
    phases = []
    for k, (pitch, ff, dist) in enumerate(ticks):
        snap = fsm.snapshot(state, c, k * DT, pitch, 0.0, ff, 0.0, dist)
        state, _ = fsm.climb_step(state, c, snap, dist)
        phases.append(state.phase)
    return state, phases


def first(phases, phase):
    return phases.index(phase)


# ---------------------------------------------------------------- ascend


def test_pitch_up_ascend_hands_over_at_theta_s_minus_e_p():
    c = course(S30, Direction.ASCEND)
    state = started(Direction.ASCEND)
    assert state.phase is Phase.PITCH_UP_ASCEND  # start drives straight into pitch-up ascend
    # the robot noses up 0.1° per tick while driving
    pitches = [DEG(0.1 * k) for k in range(400)]
    state, phases = run(state, c, [(p, 0.0, 0.0005 * k) for k, p in enumerate(pitches)])
    k = first(phases, Phase.NORMAL_CLIMBING_UP)
    # eq. (9): the first tick with θp ≥ 30° − 2.9° = 27.1°, not one before
    assert pitches[k] >= S30.incline - C.e_p > pitches[k - 1]
    assert all(p is Phase.PITCH_UP_ASCEND for p in phases[:k])


def test_normal_climbing_up_switches_to_pitch_down_at_the_plan_distance_counted_from_its_start():
    c = course(S30, Direction.ASCEND)
    switch = c.plan.ascend.switch_distance
    # the switch comes before the CoG reaches the top edge (by the lead), never after
    assert 0.0 < switch < c.plan.ascend.cog_over_edge_travel + c.plan.ascend.normal_entry_offset
    state = started(Direction.ASCEND)
    # 2.0 m of odometry already run in pitch-up ascend, then θs reached: normal climbing begins
    state, phases = run(state, c, [(S30.incline, 0.0, 2.0)])
    assert phases == [Phase.NORMAL_CLIMBING_UP]
    # 1 mm per tick from there on
    state, phases = run(state, c, [(S30.incline, 0.0, 2.0 + 0.001 * k) for k in range(1, 1000)])
    k = first(phases, Phase.PITCH_DOWN_ASCEND) + 1  # travel 1 mm × k since normal climbing began
    assert 0.001 * k >= switch - 1e-9 > 0.001 * (k - 1)


def test_a_pause_keeps_the_travel_counted_in_the_phase():
    c = course(S30, Direction.ASCEND)
    state, _ = run(started(Direction.ASCEND), c, [(S30.incline, 0.0, 1.0)])
    assert state.phase is Phase.NORMAL_CLIMBING_UP
    # half-way to the switch, the operator pauses, then resumes: the same phase, same start
    half = 1.0 + c.plan.ascend.switch_distance / 2
    state, _ = run(state, c, [(S30.incline, 0.0, half)])
    paused = fsm.fire(state, Trigger.PAUSE, 5.0, half)
    assert paused.phase is Phase.PAUSED and paused.climb_phase is Phase.NORMAL_CLIMBING_UP
    # while paused no climbing transition runs, whatever the odometry says
    still, phases = run(paused, c, [(S30.incline, 0.0, half + 5.0)])
    assert phases == [Phase.PAUSED]
    resumed = fsm.fire(still, Trigger.RESUME, 9.0, half)
    assert resumed.phase is Phase.NORMAL_CLIMBING_UP and resumed.climb_travel0_m == 1.0
    _, phases = run(resumed, c, [(S30.incline, 0.0, 1.0 + c.plan.ascend.switch_distance + 0.001)])
    assert phases == [Phase.PITCH_DOWN_ASCEND]


def _in_pitch_down_ascend(c):
    state, _ = run(started(Direction.ASCEND), c, [(S30.incline, 0.0, 1.0)])
    state, phases = run(state, c, [(S30.incline, 0.0, 1.0 + c.plan.ascend.switch_distance)])
    assert phases == [Phase.PITCH_DOWN_ASCEND]
    return state, 1.0 + c.plan.ascend.switch_distance


def test_pitch_down_ascend_completes_only_level_and_far_enough():
    c = course(S30, Direction.ASCEND)
    state, d0 = _in_pitch_down_ascend(c)
    # the body comes level at once but has hardly moved: not yet past the top edge
    state, phases = run(state, c, [(0.0, 0.0, d0 + 0.001 * k) for k in range(1, 100)])
    assert Phase.COMPLETED not in phases
    # it drives on level: completed once the horizontal run reaches the course's figure
    ticks = [(0.0, 0.0, d0 + 0.1 + 0.001 * k) for k in range(1, 1000)]
    state, phases = run(state, c, ticks)
    k = first(phases, Phase.COMPLETED)
    assert ticks[k][2] - d0 >= c.complete_m - 1e-6
    assert ticks[k - 1][2] - d0 < c.complete_m - 1e-9
    assert state.direction is None  # completed is at rest: disarmed


def test_pitch_down_ascend_does_not_complete_while_still_tilted():
    c = course(S30, Direction.ASCEND)
    state, d0 = _in_pitch_down_ascend(c)
    # far past the edge by odometry, but pitched 5° (> e_p): e.g. a flipper still propping the nose
    _, phases = run(state, c, [(DEG(5.0), 0.0, d0 + 0.002 * k) for k in range(1, 1500)])
    assert Phase.COMPLETED not in phases


def test_the_run_counts_travel_projected_on_the_horizontal():
    c = course(S30, Direction.ASCEND)
    state, d0 = _in_pitch_down_ascend(c)
    # 0.5 m of belt at 60° nose-up is 0.25 m of run
    state, _ = run(state, c, [(DEG(60.0), 0.0, d0 + 0.001 * k) for k in range(1, 501)])
    assert state.run_m == pytest.approx(0.25, abs=1e-3)


@pytest.mark.parametrize("name", ["paper-30-200", "paper-30-300", "paper-45-200"])
def test_ascend_completion_run_puts_the_whole_level_robot_the_margin_past_the_top_edge(name):
    stairs = load_stairs(name)
    c = course(stairs, Direction.ASCEND)
    p = c.plan
    d_f, d_r = p.delta_f, p.delta_r
    # the pose at the switch: body on the stair line, CoG's vertical `lead` (along the line) short of E
    top_x = sg.top_edge(stairs)[0]

    def cog_x(s):
        pose = rg.pose_with_body_point_at((0.0, -G.r_m), sg.stair_line_point(stairs, s), stairs.incline)
        return rg.body_to_world(pose, rg.centre_of_gravity(KENAF, d_f, d_r))[0]

    lo, hi = 0.0, 10.0
    for _ in range(60):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if cog_x(mid) < top_x else (lo, mid)
    s_switch = lo - p.ascend.switch_lead
    pose = rg.pose_with_body_point_at((0.0, -G.r_m), sg.stair_line_point(stairs, s_switch), stairs.incline)
    # then the origin runs c.complete_m horizontally and the body lies level, flippers in line
    level = rg.Pose(pose.x + c.complete_m, sg.upper_floor_height(stairs) + G.r_m, 0.0)
    rear = min(x for x, _ in rg.outline_world(KENAF, d_f, d_r, level, 96))
    assert rear - top_x == pytest.approx(fsm.COMPLETION_MARGIN_M, abs=2e-3)


@pytest.mark.parametrize("name", ["paper-30-200", "paper-30-300", "paper-45-200"])
def test_descend_completion_travel_puts_the_whole_robot_the_margin_past_the_first_riser(name):
    stairs = load_stairs(name)
    c = course(stairs, Direction.DESCEND)
    final = fsm.final_flippers(c.plan)
    # level on the lower floor with the front main axle at the riser, the furthest it can be ...
    at_riser = rg.Pose(-G.l_m / 2, G.r_m, 0.0)
    # ... then backed off by the course's travel: the foremost point is the margin before x = 0
    backed = rg.Pose(at_riser.x - c.complete_m, G.r_m, 0.0)
    front = max(x for x, _ in rg.outline_world(KENAF, final.front, final.rear, backed, 96))
    assert -front == pytest.approx(fsm.COMPLETION_MARGIN_M, abs=2e-3)
    # and the body really cannot lie level on the flight: edge 1 is above its ground line
    assert sg.edge(stairs, 1)[1] > G.l_m * math.sin(c.plan.e_p)


# ---------------------------------------------------------------- descend


def test_descend_ready_waits_for_the_tilt_and_then_the_level():
    c = course(S30, Direction.DESCEND)
    state = started(Direction.DESCEND)
    assert state.phase is Phase.DESCEND_READY
    # level at the start: eq. (20) already "holds" but the tilt has not been seen yet
    state, phases = run(state, c, [(0.0, 0.0, -0.001 * k) for k in range(50)])
    assert set(phases) == {Phase.DESCEND_READY}
    # the rear flipper pushes down: nose-down 0.1° per tick to −11°
    tilt = [(DEG(-0.1 * k), 0.0, -0.05 - 0.001 * k) for k in range(1, 111)]
    state, phases = run(state, c, tilt)
    assert set(phases) == {Phase.DESCEND_READY} and state.was_tilted
    # the rear drops over the top edge: back up 0.1° per tick
    up = [(DEG(-11.0 + 0.1 * k), 0.0, -0.2 - 0.001 * k) for k in range(1, 111)]
    state, phases = run(state, c, up)
    k = first(phases, Phase.PITCH_UP_DESCEND)
    assert up[k][0] >= -C.e_p > up[k - 1][0]  # eq. (20): θp ≥ −e_p, after the tilt


def test_descend_ready_whose_rear_drops_over_the_edge_untilted_goes_on_to_pitch_up_descend():
    # entered with the rear flipper already past the top edge (a retreat): no tilt, the nose rises
    c = course(S30, Direction.DESCEND)
    state = started(Direction.DESCEND)
    up = [(DEG(0.1 * k), 0.0, -0.001 * k) for k in range(1, 60)]
    state, phases = run(state, c, up)
    k = first(phases, Phase.PITCH_UP_DESCEND)
    assert up[k][0] > C.e_p >= up[k - 1][0]  # nose up beyond e_p without the tilt of eq. (20)


def test_pitch_up_descend_needs_both_the_front_flipper_and_the_pitch():
    c = course(S30, Direction.DESCEND)
    threshold = c.plan.descend.normal_entry_front
    assert threshold is not None  # eq. (25) applies at 30°/200 mm
    state = FsmState(phase=Phase.PITCH_UP_DESCEND, direction=Direction.DESCEND, climb_phase=Phase.PITCH_UP_DESCEND)
    on_slope = S30.incline
    # pitch on the slope but the front flipper still below θf*: the CoG is not past the edge
    _, phases = run(state, c, [(on_slope, threshold - DEG(5), -0.3)])
    assert phases == [Phase.PITCH_UP_DESCEND]
    # front flipper past θf* but pitch short of θs − e_p
    _, phases = run(state, c, [(on_slope - C.e_p - DEG(1), threshold + DEG(5), -0.3)])
    assert phases == [Phase.PITCH_UP_DESCEND]
    # both: eqs. (25)-(26)
    _, phases = run(state, c, [(on_slope, threshold + DEG(5), -0.3)])
    assert phases == [Phase.NORMAL_CLIMBING_DOWN]


def test_at_45_degrees_eq25_is_dropped_and_the_pitch_alone_decides():
    c = course(S45, Direction.DESCEND)
    assert c.plan.descend.normal_entry_front is None
    state = FsmState(phase=Phase.PITCH_UP_DESCEND, direction=Direction.DESCEND, climb_phase=Phase.PITCH_UP_DESCEND)
    _, phases = run(state, c, [(S45.incline, DEG(-80), -0.3)])
    assert phases == [Phase.NORMAL_CLIMBING_DOWN]


def test_normal_climbing_down_hands_over_below_the_critical_pitch():
    c = course(S30, Direction.DESCEND)
    state = FsmState(phase=Phase.NORMAL_CLIMBING_DOWN, direction=Direction.DESCEND,
                     climb_phase=Phase.NORMAL_CLIMBING_DOWN)
    # on the flight the pitch stays at θs; at the bottom it falls 0.05° per tick
    pitches = [S30.incline] * 100 + [S30.incline - DEG(0.05 * k) for k in range(1, 600)]
    _, phases = run(state, c, [(p, 0.0, -0.001 * k) for k, p in enumerate(pitches)])
    k = first(phases, Phase.PITCH_DOWN_DESCEND)
    assert pitches[k] < c.plan.descend.critical_pitch - C.e_p <= pitches[k - 1]  # eq. (29)
    # the switch is below θs: after it the main track cannot land steeper than the stairs
    assert pitches[k] < S30.incline


def test_pitch_down_descend_completes_a_set_travel_after_the_body_first_reads_level():
    c = course(S30, Direction.DESCEND)
    state = FsmState(phase=Phase.PITCH_DOWN_DESCEND, direction=Direction.DESCEND,
                     climb_phase=Phase.PITCH_DOWN_DESCEND, climb_travel0_m=-1.0, last_distance_m=-1.0)
    # 0.3 m backward still pitched (the rear on the floor, the front on edge 1), then level
    pitched = [(DEG(8.0), 0.0, -1.0 - 0.001 * k) for k in range(1, 301)]
    state, phases = run(state, c, pitched)
    assert Phase.COMPLETED not in phases
    level = [(0.0, 0.0, -1.3 - 0.001 * k) for k in range(1, 1000)]
    state, phases = run(state, c, level)
    k = first(phases, Phase.COMPLETED)
    # travel since the first level tick (that tick's own travel counts as 0)
    assert 0.001 * k >= c.complete_m - 1e-6 > 0.001 * (k - 1)


# ---------------------------------------------------------------- triggers


def test_trigger_table_sources():
    # arm only at rest; start only armed; pause only while climbing (or paused: an automatic
    # pause becomes the operator's); resume only paused
    assert fsm.may_fire(FsmState(), Trigger.ARM)
    assert fsm.may_fire(FsmState(phase=Phase.COMPLETED), Trigger.ARM)
    for phase in Phase:
        s = FsmState(phase=phase)
        assert fsm.may_fire(s, Trigger.START) == (phase is Phase.ARMED)
        assert fsm.may_fire(s, Trigger.PAUSE) == (phase in fsm.CLIMBING_PHASES | {Phase.PAUSED})
        assert fsm.may_fire(s, Trigger.AUTO_PAUSE) == (phase in fsm.CLIMBING_PHASES)
        assert fsm.may_fire(s, Trigger.RESUME) == (phase is Phase.PAUSED)
        assert fsm.may_fire(s, Trigger.HOLD) == (phase is not Phase.SAFE_HOLD)  # hold pre-empts all
        assert fsm.may_fire(s, Trigger.RESET) == (phase is Phase.SAFE_HOLD)
    with pytest.raises(ValueError, match="start may not fire in idle"):
        fsm.fire(FsmState(), Trigger.START, 0.0)


@pytest.mark.parametrize("direction,first_phase", [(Direction.ASCEND, Phase.PITCH_UP_ASCEND),
                                                    (Direction.DESCEND, Phase.DESCEND_READY)])
def test_hold_then_reset_disarms(direction, first_phase):
    s = started(direction)
    assert s.phase is first_phase and s.armed
    held = fsm.fire(s, Trigger.HOLD, 3.0)
    assert held.phase is Phase.SAFE_HOLD and held.armed_or_moving
    reset = fsm.fire(held, Trigger.RESET, 4.0)
    # nothing resumes where it stopped: idle, disarmed, not moving
    assert reset.phase is Phase.IDLE and not reset.armed and not reset.armed_or_moving


def test_manual_override_disarms_when_it_ends():
    s = fsm.fire(started(Direction.ASCEND), Trigger.MANUAL_ON, 2.0)
    assert s.phase is Phase.MANUAL and not s.armed and s.armed_or_moving
    assert fsm.fire(s, Trigger.MANUAL_OFF, 3.0).phase is Phase.IDLE


@given(st.floats(-1.5, 1.5), st.floats(-2.0, 3.0), st.floats(-5.0, 5.0), st.sampled_from(list(fsm.CLIMBING_PHASES)))
def test_guards_are_pure(pitch, front, travel, phase):
    # a guard asked twice about the same snapshot answers the same and changes nothing
    for c in (course(S30, Direction.ASCEND), course(S30, Direction.DESCEND)):
        snap = Snapshot(0.0, pitch, 0.0, front, 0.0, travel, True, travel, travel)
        for tr in fsm.CLIMB_TRANSITIONS:
            if (tr.source in (Phase.PITCH_DOWN_ASCEND, Phase.NORMAL_CLIMBING_UP, Phase.PITCH_UP_ASCEND)) \
                    != (c.plan.direction is Direction.ASCEND):
                continue
            assert tr.guard(c, snap) == tr.guard(c, snap)
        assert snap == Snapshot(0.0, pitch, 0.0, front, 0.0, travel, True, travel, travel)
