"""Ground-truth failure judges (paper §3.3): each one provoked on purpose in the physics,
and a benign run that must not trip it; plus the judges' thresholds on scripted input."""

from __future__ import annotations

import math

import pytest

from robot_agent.drivers.sim import Simulator
from robot_agent.drivers.sim import openloop as ol
from robot_agent.drivers.sim.failures import FailureJudge, JudgeInput
from shared.messages import ActuatorCommand
from shared.profiles import load_robot, load_stairs, stairs_from_values

ROBOT = load_robot("kenaf")
IN_LINE = ol.in_line_angles(ROBOT)
LIMITS = ROBOT.failures


def modes(result) -> list[str]:
    return [f.mode for f in result.failures]


def straight(speed: float, flippers=IN_LINE) -> ol.DriveFn:
    return ol.scripted([ol.Segment(0.0, speed, *flippers)])


# ------------------------------------------------------------ benign: nothing trips


def test_flat_floor_driving_and_stopping_trips_no_judge():
    sim = Simulator(ROBOT, load_stairs("paper-30-200"), seed=3, noise="harsh")
    sim.reset(gap_m=4.0, flipper_rad=IN_LINE)
    script = ol.scripted(
        [
            ol.Segment(0.0, 0.3, *IN_LINE),  # full acceleration, then a hard stop
            ol.Segment(4.0, 0.0, *IN_LINE),
            ol.Segment(8.0, -0.1, *IN_LINE),
            ol.Segment(10.0, 0.0, *IN_LINE),
        ]
    )
    result = ol.drive(sim, script, 14.0, record_every=10)
    assert result.failures == []
    assert max(t.accel_peak_g for t in result.truths) < 0.2
    assert result.truths[-1].free_fall_m == 0.0


# ------------------------------------------------------------ slipping


def test_stalling_against_a_riser_is_slipping():
    # In-line flippers cannot mount a 150 mm riser (tip pulley centre 84 mm up): belts spin.
    sim = Simulator(ROBOT, load_stairs("paper-30-300"), seed=1)
    sim.reset(flipper_rad=IN_LINE, gap_m=0.05)
    result = ol.drive(sim, straight(0.05), 8.0, record_every=20)
    assert modes(result) == ["slipping"]
    assert result.failures[0].t_s >= LIMITS.slip_window  # judged over a whole window
    assert result.truths[-1].slip_ratio > 0.8


def test_standing_still_against_a_riser_is_not_slipping():
    sim = Simulator(ROBOT, load_stairs("paper-30-300"), seed=1)
    sim.reset(flipper_rad=IN_LINE, gap_m=0.05)
    script = ol.scripted([ol.Segment(0.0, 0.05, *IN_LINE), ol.Segment(1.5, 0.0, *IN_LINE)])
    result = ol.drive(sim, script, 8.0)  # pressed on the riser, then stopped: not driven
    assert "slipping" not in modes(result)


# ------------------------------------------------------------ falling backward


def climb_45(push_front_down: bool) -> ol.DriveResult:
    stairs = load_stairs("paper-45-200")
    base = ol.pitch_up_then_in_line(ROBOT, stairs)

    def command(t, truth):
        if push_front_down and truth.steps_passed >= 2:  # on the flight: front flipper into the steps
            return 0.05, ROBOT.flippers.angle_min, ROBOT.flippers.angle_max
        return base(t, truth)

    sim = Simulator(ROBOT, stairs, seed=3)
    sim.reset()
    return ol.drive(sim, command, 40.0, record_every=20)


def test_pushing_the_front_flipper_down_on_45_degrees_falls_backward():
    result = climb_45(push_front_down=True)
    falls = [f for f in result.failures if f.mode == "falling_backward"]
    assert falls and "pitch" in falls[0].detail
    assert any("slid back" in f.detail for f in falls)  # and it then slides back down
    assert max(t.pitch_rad for t in result.truths) > LIMITS.backward_pitch_limit


def test_climbing_45_degrees_with_the_paper_angles_does_not_fall_backward():
    result = climb_45(push_front_down=False)
    assert "falling_backward" not in modes(result)
    assert "slipping" not in modes(result)
    assert result.truths[-1].region == "upper_floor"


# ------------------------------------------------------------ direction error


def test_turning_away_from_the_fall_line_is_a_direction_error():
    sim = Simulator(ROBOT, load_stairs("paper-30-200"), seed=2, noise="none")
    sim.reset(gap_m=4.0, flipper_rad=IN_LINE)
    v_left, v_right = 0.05, 0.10  # 0.15 rad/s to the left
    cmd = ActuatorCommand(
        seq=0, stamp_s=0.0, track_left_mps=v_left, track_right_mps=v_right,
        flipper_front_rad=IN_LINE[0], flipper_rear_rad=IN_LINE[1],
    )
    events = []
    for _ in range(round(4.0 / sim.dt)):
        sim.step(cmd)
        events = sim.failures()
        if events:
            break
    assert [f.mode for f in events] == ["direction_error"]
    # The heading limit is crossed after limit / rate seconds, plus what the belt ramps cost:
    # at 0.5 m/s² both belts rise together for 0.1 s (no difference), then the right one alone
    # for 0.1 s more (half the difference on average): 0.15 s at the full rate.
    rate = (v_right - v_left) / ROBOT.geometry.tread
    assert events[0].t_s == pytest.approx(LIMITS.heading_limit / rate + 0.15, abs=0.02)


def test_drifting_into_the_side_wall_is_a_direction_error():
    stairs = load_stairs("paper-30-200")
    sim = Simulator(ROBOT, stairs, seed=2, noise="none")
    sim.reset(gap_m=5.0, flipper_rad=IN_LINE, heading_error_rad=math.radians(10.0))  # < heading limit
    result = ol.drive(sim, straight(0.3), 8.0, record_every=10)
    assert modes(result) == ["direction_error"] and "side-wall" in result.failures[0].detail
    wall = (stairs.width - ROBOT.geometry.width) / 2
    final = result.truths[-1]
    assert final.wall_contact and final.lateral_m == pytest.approx(wall)


def test_small_heading_error_on_a_short_drive_is_no_direction_error():
    sim = Simulator(ROBOT, load_stairs("paper-30-200"), seed=2, noise="default")
    sim.reset(gap_m=2.0, flipper_rad=IN_LINE, heading_error_rad=math.radians(5.0))
    result = ol.drive(sim, straight(0.1), 10.0, record_every=50)
    assert result.failures == []
    assert 0.0 < result.truths[-1].lateral_m < 0.15


# ------------------------------------------------------------ excessive shock


def test_backing_off_a_one_metre_ledge_is_free_fall_and_shock():
    ledge = stairs_from_values(80.0, 1000.0, 1)  # one 985 mm step
    sim = Simulator(ROBOT, ledge, seed=1)
    sim.reset(placement="descend", gap_m=0.05, flipper_rad=IN_LINE)
    result = ol.drive(sim, straight(-0.5), 4.0, record_every=10)
    details = [f.detail for f in result.failures if f.mode == "excessive_shock"]
    assert any(d.startswith("free fall") for d in details)
    assert any("acceleration" in d for d in details)
    assert result.truths[-1].free_fall_m > ROBOT.controller.h_max
    assert result.truths[-1].region == "lower_floor"


def test_slow_descent_of_paper_stairs_has_no_free_fall():
    sim = Simulator(ROBOT, load_stairs("paper-30-200"), seed=1)
    sim.reset(placement="descend", flipper_rad=IN_LINE)
    result = ol.drive(sim, straight(ROBOT.controller.descend_speed), 40.0, record_every=20)
    assert result.truths[-1].region == "lower_floor"  # it did get down
    assert result.truths[-1].free_fall_m < ROBOT.controller.h_max / 2
    assert not any(f.detail.startswith("free fall") for f in result.failures)


# ------------------------------------------------------------ thresholds on scripted input

DT = 1.0 / ROBOT.imu.rate


def quiet(t: float, **overrides) -> JudgeInput:
    values = dict(
        t=t, commanded_speed=0.05, belt_step=0.05 * DT, progress_step=0.05 * DT, pitch=0.5,
        heading=0.0, lateral=0.0, free_fall=0.0, accel_g=0.1,
    )
    values.update(overrides)
    return JudgeInput(**values)


def judge_run(n: int, **overrides) -> FailureJudge:
    judge = FailureJudge(ROBOT, DT, half_free_width=0.25)
    for i in range(n):
        judge.update(quiet(i * DT, **overrides))
    return judge


def test_progress_just_above_the_slip_share_is_not_slipping():
    window = round(LIMITS.slip_window / DT)
    share = LIMITS.slip_min_progress
    assert judge_run(2 * window, progress_step=0.05 * DT * share * 1.05).events == []
    events = judge_run(2 * window, progress_step=0.05 * DT * share * 0.95).events
    assert [e.mode for e in events] == ["slipping"]  # one event for a long stall, not one a tick
    assert events[0].t_s == pytest.approx((window - 1) * DT)


def test_every_judge_fires_once_at_its_threshold_and_re_arms():
    cases = {
        "falling_backward": dict(pitch=LIMITS.backward_pitch_limit + 0.01),
        "direction_error": dict(heading=-(LIMITS.heading_limit + 0.01)),
        "excessive_shock": dict(accel_g=LIMITS.shock_limit / 9.80665 + 0.01),
    }
    for mode, bad in cases.items():
        judge = FailureJudge(ROBOT, DT, half_free_width=0.25)
        for i in range(30):
            judge.update(quiet(i * DT, **(bad if 10 <= i < 15 or i >= 25 else {})))
        assert [e.mode for e in judge.events] == [mode, mode], mode
        assert [round(e.t_s / DT) for e in judge.events] == [10, 25]
    just_below = dict(pitch=LIMITS.backward_pitch_limit - 1e-6, heading=LIMITS.heading_limit - 1e-6,
                      accel_g=LIMITS.shock_limit / 9.80665 - 1e-6, free_fall=ROBOT.controller.h_max - 1e-6)
    assert judge_run(30, **just_below).events == []
    assert [e.mode for e in judge_run(3, free_fall=ROBOT.controller.h_max + 1e-3).events] == ["excessive_shock"]


def test_sliding_back_while_driven_uphill_counts_from_the_furthest_point():
    judge = FailureJudge(ROBOT, DT, half_free_width=0.25)
    step = 0.05 * DT
    n_up = 200  # 0.5 m up, then sliding back at the same speed while still driven up
    for i in range(n_up):
        judge.update(quiet(i * DT))
    back_steps = LIMITS.slide_back_distance / step
    for i in range(n_up, n_up + int(back_steps) + 2):
        judge.update(quiet(i * DT, progress_step=-step))
    events = judge.events
    assert [e.mode for e in events if "slid back" in e.detail] == ["falling_backward"]
    assert events[-1].t_s == pytest.approx((n_up + back_steps) * DT, abs=2 * DT)


def test_sliding_back_while_not_driven_uphill_is_not_a_fall():
    judge = FailureJudge(ROBOT, DT, half_free_width=0.25)
    for i in range(400):  # driven downhill (descending backward): moving back is the plan
        judge.update(quiet(i * DT, commanded_speed=-0.05, belt_step=-0.05 * DT, progress_step=-0.05 * DT))
    assert judge.events == []


def test_lateral_offset_at_the_wall_margin_is_a_direction_error():
    margin_wall = 0.25 - LIMITS.lateral_margin
    assert judge_run(5, lateral=margin_wall - 1e-4).events == []
    assert [e.mode for e in judge_run(5, lateral=-margin_wall).events] == ["direction_error"]
