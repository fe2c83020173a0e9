"""Pure console text: units at the edge, phase sequences, link words, plan previews."""

from __future__ import annotations

import math

from console import format as fmt
from robot_agent.core.commands import merged_preview
from robot_agent.laws.plan import plan
from shared.messages import Direction, Phase
from shared.profiles import load_robot, stairs_from_values

KENAF = load_robot("kenaf")


def test_angles_show_in_degrees_with_sign_and_no_negative_zero():
    assert fmt.deg(math.radians(30.0)) == "+30.0°"
    assert fmt.deg(math.radians(-51.24)) == "-51.2°"
    assert fmt.deg(-1e-9) == "+0.0°"
    assert fmt.deg(math.radians(12.0), signed=False) == "12.0°"
    assert fmt.deg(None) == fmt.deg(float("nan")) == "—"


def test_lengths_and_speeds_show_in_millimetres():
    assert fmt.mm(0.2) == "200 mm"
    assert fmt.mm(0.0434) == "43 mm"
    assert fmt.mm_per_s(0.05) == "+50 mm/s"
    assert fmt.mm_per_s(-0.05) == "-50 mm/s"
    assert fmt.metres(0.5249) == "0.52 m"
    assert fmt.seconds(0.034) == "0.03 s"


def test_ascent_sequence_is_the_papers_three_phases_between_armed_and_completed():
    seq = fmt.PHASE_SEQUENCE[Direction.ASCEND]
    assert seq[:2] == (Phase.IDLE, Phase.ARMED) and seq[-1] is Phase.COMPLETED
    assert seq[2:-1] == (Phase.PITCH_UP_ASCEND, Phase.NORMAL_CLIMBING_UP, Phase.PITCH_DOWN_ASCEND)


def test_descent_sequence_is_the_papers_four_phases():
    seq = fmt.PHASE_SEQUENCE[Direction.DESCEND]
    assert seq[2:-1] == (Phase.DESCEND_READY, Phase.PITCH_UP_DESCEND, Phase.NORMAL_CLIMBING_DOWN,
                         Phase.PITCH_DOWN_DESCEND)


def test_every_phase_is_either_in_a_sequence_or_shown_off_it():
    in_some = set(fmt.PHASE_SEQUENCE[Direction.ASCEND]) | set(fmt.PHASE_SEQUENCE[Direction.DESCEND])
    assert in_some | fmt.OFF_SEQUENCE == set(Phase)
    assert not in_some & fmt.OFF_SEQUENCE
    assert set(fmt.PHASE_LABELS) == set(Phase)


def test_sequence_position_of_a_phase_of_the_other_direction_is_none():
    assert fmt.sequence_position(Phase.PITCH_UP_ASCEND, Direction.ASCEND) == 2
    assert fmt.sequence_position(Phase.PITCH_UP_ASCEND, Direction.DESCEND) is None
    assert fmt.sequence_position(Phase.SAFE_HOLD, Direction.ASCEND) is None


def test_safe_hold_is_the_loudest_phase_class():
    assert fmt.phase_class(Phase.SAFE_HOLD) == "phase-hold"
    assert fmt.phase_class(Phase.NORMAL_CLIMBING_DOWN) == "phase-climbing"
    assert fmt.phase_class(None) == "phase-unknown"
    assert fmt.phase_label(Phase.SAFE_HOLD) == "SAFE HOLD"


def test_link_is_stale_only_beyond_half_a_second():
    assert fmt.link_text("r1", 0.49, True).startswith("LINK OK")
    assert fmt.link_text("r1", 0.51, True).startswith("STALE")
    assert "agent gone" in fmt.link_text("r1", 3.0, False)
    assert fmt.link_text("r1", None, True).startswith("WAITING")
    assert fmt.link_text(None, None, False).startswith("NO ROBOT")


def test_preview_of_the_papers_stairs_shows_eq9_threshold_as_incline_minus_detection_error():
    stairs = stairs_from_values(30.0, 200.0, 4)
    rows = dict(fmt.preview_rows(plan(KENAF, stairs, Direction.ASCEND).preview().values, Direction.ASCEND))
    # eq. (9): normal climbing begins when the pitch reaches θs − e_p = 30° − 2.9°
    assert rows["pitch-up → normal at (eq. 9)"] == "+27.1°"
    assert rows["free-fall margin h (eq. 10)"] == "50 mm"  # the profile's h at 30°
    assert not any("eq. 28" in label for label in rows)  # descent rows stay out of an ascent


def test_reasons_of_the_agents_merged_preview_are_split_by_direction():
    good = plan(KENAF, stairs_from_values(30.0, 200.0, 4), Direction.ASCEND)
    bad = plan(KENAF, stairs_from_values(30.0, 500.0, 4), Direction.DESCEND)
    preview = merged_preview(good, bad)  # the agent's own merge: refused descend reasons are prefixed
    assert fmt.feasible_for(preview, Direction.ASCEND)
    assert not fmt.feasible_for(preview, Direction.DESCEND)
    reasons = fmt.reasons_for(preview, Direction.DESCEND)
    assert reasons and all(not r.startswith("descend: ") for r in reasons)
    assert any("longer than the main track" in r for r in reasons)
    assert fmt.reasons_for(preview, Direction.ASCEND) == []


def test_stairs_summary_reads_as_the_confirm_question_wants():
    assert fmt.stairs_summary(math.radians(30.0), 0.2, 4) == "4 steps, 30°, 200 mm"
    assert fmt.stairs_summary(math.radians(32.5), 0.18, 1) == "1 step, 32.5°, 180 mm"
