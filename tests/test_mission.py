"""Lockstep missions on the physics simulator, judged by its ground truth.

A few seeds per condition here; the full acceptance sweep (20 seeds x 6) is
``stairpilot bench missions``. Each mission is ~40 s simulated, ~2 s of wall time.
"""

from __future__ import annotations

import math

import pytest

from robot_agent.mission.lockstep import (
    FAULT_KEYS,
    RESULT_KEYS,
    AbortAt,
    AgentStall,
    HeartbeatStop,
    ImuDropout,
    MissionConfig,
    NonFiniteImu,
    SensorLag,
    StuckImu,
    initial_heading_error,
    run_mission,
)
from shared.messages import ArmMode, Direction
from shared.profiles import load_robot, load_stairs

KENAF = load_robot("kenaf")
PAPER = ["paper-30-200", "paper-30-300", "paper-45-200"]


def mission(name="paper-30-200", direction=Direction.ASCEND, **kw):
    return run_mission(MissionConfig(KENAF, load_stairs(name), direction, **kw))


def phase_times(result) -> dict[str, float]:
    return {p["phase"]: p["t_s"] for p in result.phases}


@pytest.mark.parametrize("name,direction,seed", [
    ("paper-30-200", Direction.ASCEND, 3), ("paper-30-300", Direction.ASCEND, 4),
    ("paper-45-200", Direction.ASCEND, 5), ("paper-30-200", Direction.DESCEND, 6),
    ("paper-30-300", Direction.DESCEND, 7), ("paper-45-200", Direction.DESCEND, 8),
])
def test_paper_missions_complete_without_any_failure_mode(name, direction, seed):
    r = mission(name, direction, seed=seed)
    assert r.outcome == "completed", r.reason
    assert r.failures == []
    # every phase of the direction, in the paper's order
    expected = (["pitch_up_ascend", "normal_climbing_up", "pitch_down_ascend"] if direction is Direction.ASCEND
                else ["descend_ready", "pitch_up_descend", "normal_climbing_down", "pitch_down_descend"])
    assert [p["phase"] for p in r.phases] == ["idle", "armed", *expected, "completed"]
    # ground truth: level on the destination floor, the whole robot past the last edge
    assert abs(r.final_pitch_deg) < math.degrees(KENAF.controller.e_p)
    assert r.clearance_mm > 0.0
    # the shock metric well below the 2 g limit, no free fall over h_max
    assert r.peak_accel_g < 1.5 and r.max_free_fall_mm <= KENAF.controller.h_max * 1000
    assert r.max_abs_heading_error_deg < math.degrees(KENAF.failures.heading_limit)


@pytest.mark.slow
def test_without_shock_mitigation_the_ascent_lands_with_excessive_shock():
    method = mission(seed=0)
    baseline = mission(seed=0, shock_mitigation=False)
    assert method.outcome == "completed"
    # the baseline keeps eq. (5) through pitch-down: it tips over the top edge and slams down
    assert baseline.outcome == "failed" and baseline.failures[0]["mode"] == "excessive_shock"
    assert baseline.peak_accel_g > 2.0 and method.peak_accel_g < 1.0


@pytest.mark.slow
def test_missions_are_deterministic_from_the_seed():
    a = mission(seed=11, timeout_s=20.0).as_dict()
    b = mission(seed=11, timeout_s=20.0).as_dict()
    a.pop("realtime_factor"), b.pop("realtime_factor")
    assert a == b
    assert initial_heading_error(11, "default") == initial_heading_error(11, "default") != initial_heading_error(12, "default")


def test_initial_heading_error_spread_follows_the_noise_preset():
    spreads = {n: max(abs(initial_heading_error(s, n)) for s in range(200)) for n in ("none", "default", "harsh")}
    assert spreads["none"] == 0.0
    assert math.radians(4.5) < spreads["default"] <= math.radians(5.0)
    assert math.radians(7.5) < spreads["harsh"] <= math.radians(8.0)


def test_result_has_exactly_the_documented_keys():
    r = mission(seed=0, timeout_s=3.0)
    assert tuple(r.as_dict()) == RESULT_KEYS
    assert r.outcome == "timeout" and "3 s" in r.reason


# ---------------------------------------------------------------- faults


def test_imu_dropout_mid_climb_holds_and_nothing_fails_while_held():
    # normal climbing-up begins at ~14 s on the paper's 30°/200 mm stairs: drop the IMU at 18 s
    r = mission(seed=2, faults=(ImuDropout(18.0, 30.0),), hold_linger_s=10.0)
    assert phase_times(r).get("normal_climbing_up", 99) < 18.0
    assert r.outcome == "aborted" and "sensor_stale" in r.reason
    # paused at the 4th missing frame at 200 Hz, latched once the gap outlasted the grace time
    assert 18.0 < r.pauses[0]["t_s"] <= 18.0 + 4 / KENAF.imu.rate + 1e-6
    assert 18.0 + KENAF.supervisor.sensor_grace < r.hold_t_s <= 18.0 + KENAF.supervisor.sensor_grace + 2 / KENAF.imu.rate
    # held for 10 s on the flight: no failure mode of any kind (it does not slide, tip or drift)
    assert r.duration_s >= r.hold_t_s + 10.0 - 1e-6
    assert r.failures == []


def test_heartbeat_lost_during_normal_climbing_holds():
    r = mission(seed=3, faults=(HeartbeatStop(20.0),), hold_linger_s=2.0)
    assert r.outcome == "aborted" and "heartbeat_lost" in r.reason
    times = phase_times(r)
    assert times["normal_climbing_up"] < 20.0 < times["safe_hold"]
    # the last beat went out before 20 s (every 0.1 s): held within 0.5 s of it plus one tick
    assert times["safe_hold"] <= 20.0 + KENAF.supervisor.heartbeat_timeout + 1 / KENAF.imu.rate + 1e-6
    assert r.failures == []


def test_an_operator_abort_holds_at_once():
    r = mission("paper-30-200", Direction.DESCEND, seed=1, faults=(AbortAt(15.0),), hold_linger_s=1.0)
    assert r.outcome == "aborted" and "abort" in r.reason
    assert phase_times(r)["safe_hold"] == pytest.approx(15.0, abs=1 / KENAF.imu.rate)
    assert r.failures == []


def test_a_non_finite_imu_frame_holds():
    r = mission(seed=4, faults=(NonFiniteImu(10.0),), hold_linger_s=0.5)
    assert r.outcome == "aborted" and "sensor_nonfinite" in r.reason
    assert phase_times(r)["safe_hold"] == pytest.approx(10.0, abs=1.5 / KENAF.imu.rate)


# ---------------------------------------------------------------- refusals through the operator's path


def test_stairs_the_plan_refuses_end_the_mission_refused():
    from shared.profiles import stairs_from_values

    r = run_mission(MissionConfig(KENAF, stairs_from_values(30, 500, 4), Direction.ASCEND))
    assert r.outcome == "refused" and "breaks L >= 2p" in r.reason and r.duration_s == 0.0


# ---------------------------------------------------------------- graded responses, recovery (issue 12)


def test_a_short_sensor_gap_mid_climb_pauses_and_the_climb_completes():
    r = mission(seed=2, faults=(ImuDropout(18.0, 0.1),))
    assert r.outcome == "completed" and r.failures == []
    assert r.holds == [] and len(r.pauses) == 1
    p = r.pauses[0]
    assert p["reason"] == "sensor_gap" and 18.0 < p["t_s"] < 18.05 and 0.1 < p["duration_s"] < 0.15
    assert [x["phase"] for x in r.phases][3:6] == ["normal_climbing_up", "paused", "normal_climbing_up"]
    assert tuple(r.as_dict()) == RESULT_KEYS + FAULT_KEYS


def test_a_long_sensor_gap_latches_and_nothing_fails_for_ten_seconds():
    r = mission(seed=2, faults=(ImuDropout(18.0, 1.0),), hold_linger_s=10.0)
    assert r.outcome == "aborted" and "sensor_stale" in r.reason and r.failures == []
    assert r.holds[0]["reason"] == "sensor_stale" and r.holds[0]["phase"] == "normal_climbing_up"
    assert r.hold_t_s == pytest.approx(18.0 + KENAF.supervisor.sensor_grace, abs=2 / KENAF.imu.rate)
    assert r.duration_s >= r.hold_t_s + 10.0 - 1e-6


@pytest.mark.parametrize("name,direction,seed,t_abort", [
    ("paper-30-200", Direction.ASCEND, 3, 30.0),  # pitch-down ascend, centre of gravity past the top edge
    ("paper-45-200", Direction.DESCEND, 4, 20.0),  # normal climbing-down
])
def test_after_an_abort_on_the_flight_continue_completes_and_retreat_returns_to_the_start(
        name, direction, seed, t_abort):
    start = "lower_landing" if direction is Direction.ASCEND else "upper_landing"
    done = mission(name, direction, seed=seed, faults=(AbortAt(t_abort),), after_hold=ArmMode.CONTINUE)
    assert done.outcome == "completed" and done.failures == [] and done.after_hold["reached"], done.reason
    assert done.after_hold["final_place"] != start
    back = mission(name, direction, seed=seed, faults=(AbortAt(t_abort),), after_hold=ArmMode.RETREAT)
    assert back.outcome == "completed" and back.failures == [], back.reason
    assert back.after_hold["final_place"] == start and back.after_hold["level"]
    steps = [s["command"] for s in back.after_hold["steps"]]
    assert steps == ["reset", "arm", "start"] and all(s["accepted"] for s in back.after_hold["steps"])


def test_a_stuck_imu_holds_with_its_own_reason():
    r = mission(seed=1, faults=(StuckImu(16.0),), hold_linger_s=2.0)
    assert r.outcome == "aborted" and "imu_stuck" in r.reason and r.failures == []
    assert r.hold_t_s == pytest.approx(16.0 + (KENAF.supervisor.imu_stuck_frames - 1) / KENAF.imu.rate, abs=0.011)


def test_frames_that_arrive_regularly_but_late_hold_by_their_stamps():
    r = mission(seed=1, faults=(SensorLag(16.0, 0.1),), hold_linger_s=1.0)
    assert r.outcome == "aborted" and "sensor_stale" in r.reason
    assert "sampled 0.100 s before it arrived" in r.reason or "longer than the grace time" in r.reason


def test_an_agent_stall_pauses_if_short_and_holds_if_long():
    short = mission(seed=1, faults=(AgentStall(16.0, 0.1),))
    assert short.outcome == "completed" and short.pauses[0]["reason"] == "loop_overrun" and short.holds == []
    long = mission(seed=1, faults=(AgentStall(16.0, 0.4),), hold_linger_s=1.0)
    assert long.outcome == "aborted" and "loop_overrun" in long.reason and "stalled 0.400 s" in long.reason


def test_after_a_lost_heartbeat_the_operator_takes_control_again_and_continues():
    r = mission(seed=5, faults=(HeartbeatStop(20.0, 3.0),), after_hold=ArmMode.CONTINUE)
    assert r.outcome == "completed" and r.failures == [], r.reason
    assert r.holds[0]["reason"] == "heartbeat_lost"
    assert [s["command"] for s in r.after_hold["steps"]] == ["take_control", "reset", "arm", "start"]
