"""Progress on the flight (robot_agent/estimation/progress.py): edge events, slip-corrected travel,
the slipping condition and the online stair check, against geometry and the simulator's truth."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robot_agent.core.supervisor import SupervisorInputs, SupervisorLimits, SupervisorState, supervise
from robot_agent.estimation import progress
from robot_agent.mission.lockstep import (
    OPERATOR_ID,
    SCRIPT_SESSION,
    MissionConfig,
    ScriptStep,
    default_script,
    run_mission,
)
from shared import messages as m
from shared.messages import Direction, HoldReason, PauseReason
from shared.profiles import load_robot, load_stairs, stairs_from_values

KENAF = load_robot("kenaf")
DT = 1 / 200


def contact_events(p: float, share: float, belt_m: float, offsets: list[float]) -> list[float]:
    """Belt travel (m) at which a part of the outline at each offset (m along the body) meets a nosing:
    the nosings are p apart along the stair line and the body moves ``share`` of its belt travel."""
    out = []
    for off in offsets:
        k = math.ceil(off / p)
        while True:
            belt = (k * p - off) / share
            if belt > belt_m:
                break
            if belt >= 0.0:
                out.append(belt)
            k += 1
    return sorted(out)


# Kenaf's outline in line (eq. 5): front tip, front axle, rear axle, rear tip (m from the origin)
OFFSETS = [0.26 + 0.18, 0.26, -0.26, -0.26 - 0.18]


@pytest.mark.parametrize("p,share", [(0.2, 1.0), (0.2, 0.89), (0.3, 0.97), (0.25, 0.86)])
def test_the_edge_period_gives_the_share_of_belt_travel_that_was_progress(p, share):
    events = contact_events(p, share, 0.6, OFFSETS)
    period = progress.edge_period(events, p)
    assert period == pytest.approx(p / share, abs=0.002)
    assert progress.progress_share(period, p) == pytest.approx(share, abs=0.01)
    assert progress.slip_corrected_travel(0.5, progress.progress_share(period, p)) == pytest.approx(0.5 * share, abs=0.005)


def test_the_edge_period_survives_missed_and_spurious_events():
    rng = np.random.default_rng(7)
    p, share = 0.2, 0.9
    events = [e for e in contact_events(p, share, 0.6, OFFSETS) if rng.random() > 0.2]
    events = sorted(events + list(rng.uniform(0.0, 0.6, 3)))
    assert progress.edge_period(events, p) == pytest.approx(p / share, abs=0.003)


def test_a_wrong_period_holds_the_switch_back_by_at_most_the_cap():
    cap = 0.05
    for belt in (0.01, 0.05, 0.3, 1.0):
        for share in (0.85, 0.9, 1.0):
            corrected = progress.slip_corrected_travel(belt, progress.capped_share(share, belt, cap))
            assert belt - cap - 1e-12 <= corrected <= belt + 1e-12
            assert corrected >= belt * share - 1e-12  # the cap only ever takes less off


def test_no_period_no_correction():
    assert progress.edge_period([0.01, 0.02], 0.2) is None  # too few events
    assert progress.progress_share(None, 0.2) == 1.0
    # more slip than believable is clamped: the correction never takes off more than MAX_SLIP_SHARE
    assert progress.progress_share(0.5, 0.2) == pytest.approx(1.0 - progress.MAX_SLIP_SHARE)


def test_the_steady_pitch_measures_the_incline_and_a_mismatch_is_beyond_the_tolerance():
    deg = math.radians
    assert progress.steady_incline([deg(35.0), deg(35.2), deg(35.1)], deg(0.5)) == pytest.approx(deg(35.1))
    assert progress.steady_incline([deg(30.0), deg(31.0)], deg(0.5)) is None  # still turning
    assert progress.stair_mismatch(deg(35.0), deg(30.0), deg(2.9))
    assert not progress.stair_mismatch(deg(32.0), deg(30.0), deg(2.9))
    assert progress.mismatch_text(deg(35.2), deg(30.0)) == "stairs measure 35.2°, entered 30.0°"


def test_belts_running_without_a_signature_pause_then_hold_slipping():
    limits = SupervisorLimits.from_profile(KENAF)
    limit = progress.slip_travel_limit(0.2)
    state, states = SupervisorState(), []
    for k in range(200):
        t = k * DT
        slip = limit + 0.001 if k >= 10 else 0.0
        state = supervise(state, SupervisorInputs(t_s=t, newest_frame_t_s=t, last_heartbeat_t_s=t, armed_or_moving=True,
                                                  slip_travel_m=slip, slip_limit_m=limit), limits)
        states.append(state)
    assert not states[9].pausing and states[10].pause is PauseReason.SLIPPING and "no step-edge signature" in \
        states[10].pause_detail
    held = next(k for k, s in enumerate(states) if s.holding)
    assert states[held].reason is HoldReason.SLIPPING
    assert (held - 10) * DT == pytest.approx(limits.sensor_grace_s, abs=2 * DT)  # the grace time, then latched


# ---------------------------------------------------------------- lockstep, against the simulator's truth


def test_the_45_degree_ascent_keeps_its_clearance_with_slip_corrected_travel():
    r = run_mission(MissionConfig(KENAF, load_stairs("paper-45-200"), Direction.ASCEND, seed=1))
    assert r.outcome == "completed" and not r.failures, r.reason
    assert r.clearance_mm >= 70.0  # truth: with odometry alone the belt slip left 43-48 mm
    assert r.detections == []


@pytest.mark.parametrize("actual", [35.0, 25.0])
def test_a_flight_other_than_entered_pauses_with_both_figures(actual):
    entered, built = stairs_from_values(30, 200, 4), stairs_from_values(actual, 200, 4)
    r = run_mission(MissionConfig(KENAF, entered, Direction.ASCEND, seed=2, sim_stairs=built, timeout_s=60))
    assert not r.failures
    assert r.phases[-1]["phase"] == "paused" and [d["kind"] for d in r.detections] == ["stairs_mismatch"]
    text = r.detections[0]["text"]
    assert "entered 30.0°" in text
    measured = float(text.split("stairs measure ")[1].split("°")[0])
    assert measured == pytest.approx(actual, abs=1.0)  # the built flight, not the entered one
    assert "stairs_mismatch" in r.reason


def test_the_operator_corrects_the_stairs_in_the_mismatch_pause_and_the_climb_completes():
    entered, built = stairs_from_values(30, 200, 4), stairs_from_values(25, 200, 4)
    first = run_mission(MissionConfig(KENAF, entered, Direction.ASCEND, seed=0, sim_stairs=built, timeout_s=60))
    t_pause = first.detections[0]["t_s"]

    def ids(i):
        return dict(request_id=f"fix-{i}", operator_id=OPERATOR_ID, session_id=SCRIPT_SESSION, seq=100 + i)

    script = default_script(entered, Direction.ASCEND) + (
        ScriptStep(t_pause + 1.0, m.SetStairs(**ids(0), incline_rad=math.radians(25.0), pitch_m=0.2, steps=4)),
        ScriptStep(t_pause + 1.5, m.Resume(**ids(1))))
    r = run_mission(MissionConfig(KENAF, entered, Direction.ASCEND, seed=0, sim_stairs=built, script=script,
                                  end_at_mismatch=False, timeout_s=90))
    fixes = [a for a in r.acks if a.request_id.startswith("fix")]
    assert [a.accepted for a in fixes] == [True, True], [a.text for a in fixes]
    assert r.outcome == "completed" and not r.failures and r.clearance_mm > 0.0, r.reason


def test_worn_nosings_hold_slipping_and_the_robot_had_stopped():
    stairs = load_stairs("paper-45-200")
    worn = stairs_from_values(45, 200, 4, nosing_friction=0.3)
    r = run_mission(MissionConfig(KENAF, stairs, Direction.ASCEND, seed=0, sim_stairs=worn, hold_linger_s=1.0,
                                  failure_linger_s=6.0, slip_detection=True))
    truth = [f for f in r.failures if f["mode"] == "slipping"]
    assert truth, "the simulator's judge should see this robot slip"
    slips = [d for d in r.detections if d["kind"] == "slipping"]
    assert slips and slips[0]["phase"] == "normal_climbing_up"
    assert "slipping" in r.reason
    # the agent saw it from its own sensors after the belts had run on a stopped robot
    assert slips[0]["t_s"] > truth[0]["t_s"] - 3.0


def test_after_a_slipping_hold_the_operator_retreats_to_the_lower_landing():
    stairs = load_stairs("paper-45-200")
    worn = stairs_from_values(45, 200, 4, nosing_friction=0.3)
    r = run_mission(MissionConfig(KENAF, stairs, Direction.ASCEND, seed=0, sim_stairs=worn,
                                  after_hold=m.ArmMode.RETREAT, failure_linger_s=80.0, timeout_s=120.0,
                                  slip_detection=True))
    assert [h["reason"] for h in r.holds] == ["slipping"]
    assert r.after_hold["reached"] and r.after_hold["final_place"] == "lower_landing"  # truth
    assert [f["mode"] for f in r.failures] == ["slipping"]  # only the judge's call before the agent's hold
