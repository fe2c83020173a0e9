"""Pure console text: units at the edge, phase sequences, link words, plan previews."""

from __future__ import annotations

import math

import dataclasses

import msgspec

from console import format as fmt
from console.validate import StairsForm, local_preview
from robot_agent.laws.plan import merged_preview, plan
from shared.messages import (ArmMode, AscendPreview, DescendPreview, Direction, HoldReason, PauseReason, Phase,
                             SupervisorState, Telemetry)
from shared.profiles import load_robot, stairs_from_values

KENAF = load_robot("kenaf")
PARTS = {Direction.ASCEND: AscendPreview, Direction.DESCEND: DescendPreview}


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


def test_every_preview_row_names_a_field_of_its_directions_struct():
    # a renamed field of AscendPreview / DescendPreview must fail here, not blank a row
    for direction, rows in fmt.PREVIEW_ROWS.items():
        fields = {f.name: f for f in msgspec.structs.fields(PARTS[direction])}
        for name, _label in rows:
            assert name in fields, f"{direction.value} row {name!r} is not a field of {PARTS[direction].__name__}"
            assert fields[name].type in (float, float | None), name  # a number, shown by its unit suffix
    assert set(fmt.PREVIEW_ROWS) == set(Direction)


def test_preview_of_the_papers_stairs_shows_eq9_threshold_as_incline_minus_detection_error():
    stairs = stairs_from_values(30.0, 200.0, 4)
    rows = dict(fmt.preview_rows(plan(KENAF, stairs, Direction.ASCEND).preview(), Direction.ASCEND))
    # eq. (9): normal climbing begins when the pitch reaches θs − e_p = 30° − 2.9°
    assert rows["pitch-up → normal at (eq. 9)"] == "+27.1°"
    assert rows["free-fall margin h (eq. 10)"] == "50 mm"  # the profile's h at 30°
    assert rows["normal front flipper (eq. 5)"] == "+10.4°"  # Δf = asin((84 − 56) / 155)
    assert not any("eq. 28" in label for label in rows)  # descent rows stay out of an ascent
    assert len(rows) == 7


def test_the_descent_rows_of_the_agents_preview():
    stairs = stairs_from_values(30.0, 200.0, 4)
    preview = merged_preview(plan(KENAF, stairs, Direction.ASCEND), plan(KENAF, stairs, Direction.DESCEND))
    rows = dict(fmt.preview_rows(preview, Direction.DESCEND))
    assert rows["descend-ready rear flipper (eq. 17)"] == "-36.0°"  # θde, §6.2
    assert rows["ready → pitch-up at (eq. 20)"] == "-2.9°"  # −e_p
    assert rows["pitch-up → normal at (eq. 26)"] == "+27.1°"  # θs − e_p
    assert not any("eq. 10" in label for label in rows)  # ascent rows stay out of a descent
    assert list(rows)[:2] == ["normal front flipper (eq. 5)", "normal rear flipper (eq. 5)"]


def test_reasons_of_the_agents_merged_preview_are_each_directions_own():
    # a Kenaf with slow flippers: the front cannot swing down within the lead, so ascend is refused
    slow = dataclasses.replace(KENAF, flippers=dataclasses.replace(KENAF.flippers, max_rate=math.radians(20)))
    stairs = stairs_from_values(30.0, 200.0, 4)
    preview = merged_preview(plan(slow, stairs, Direction.ASCEND), plan(slow, stairs, Direction.DESCEND))
    assert fmt.feasible_for(preview, Direction.DESCEND) and fmt.reasons_for(preview, Direction.DESCEND) == []
    assert not fmt.feasible_for(preview, Direction.ASCEND)
    (reason,) = fmt.reasons_for(preview, Direction.ASCEND)
    assert reason.startswith("the front flipper needs 3.08 s to swing to -51.2°")  # no "ascend: " to strip
    # the refused direction shows the rows that need no law (eq. 5) and no thresholds
    assert [label for label, _ in fmt.preview_rows(preview, Direction.ASCEND)] == [
        "normal front flipper (eq. 5)", "normal rear flipper (eq. 5)"]


def test_each_refused_direction_shows_its_own_reasons():
    # 500 mm: climbing up, L = 780 mm spans at most 390 mm; climbing down, longer than the main track (470 mm)
    stairs = stairs_from_values(30.0, 500.0, 4)
    preview = merged_preview(plan(KENAF, stairs, Direction.ASCEND), plan(KENAF, stairs, Direction.DESCEND))
    assert not fmt.feasible_for(preview, Direction.ASCEND) and not fmt.feasible_for(preview, Direction.DESCEND)
    assert any("L >= 2p" in r for r in fmt.reasons_for(preview, Direction.ASCEND))
    assert any("longer than the main track" in r for r in fmt.reasons_for(preview, Direction.DESCEND))


def test_values_that_are_not_stairs_have_no_plan_and_say_why():
    preview = local_preview(KENAF, StairsForm(math.radians(30.0), 0.2, 0, Direction.ASCEND))  # no steps
    assert preview.ascend is None and preview.descend is None
    assert not fmt.feasible_for(preview, Direction.ASCEND) and fmt.preview_rows(preview, Direction.ASCEND) == []
    (reason,) = fmt.reasons_for(preview, Direction.ASCEND)
    assert "steps" in reason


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


def _tel(**kw) -> Telemetry:
    base = dict(robot_id="r", seq=1, stamp_s=1.0, phase=Phase.IDLE, direction=None, armed=False, manual=False,
                pitch_rad=0.0, roll_rad=0.0, heading_error_rad=None, flipper_front_rad=0.0, flipper_rear_rad=0.0,
                flipper_front_ref_rad=0.0, flipper_rear_ref_rad=0.0, track_left_mps=0.0, track_right_mps=0.0,
                distance_m=0.0, steps_passed=0, supervisor=SupervisorState.OK, hold_reason=HoldReason.NONE,
                controller="", link_age_s=0.0)
    base.update(kw)
    return Telemetry(**base)


def test_pause_and_hold_read_differently():
    assert fmt.pause_text(PauseReason.SENSOR_GAP) == "sensor gap: goes on by itself"
    assert fmt.pause_text(PauseReason.OPERATOR) == "paused by an operator: [r] resume"
    assert fmt.pause_text(PauseReason.NONE) == ""
    # the two that do not go on by themselves say what the operator does
    assert fmt.pause_text(PauseReason.SLIPPING) == "slipping: holds, then reset and retreat"
    assert "set the stairs" in fmt.pause_text(PauseReason.STAIRS_MISMATCH)
    assert all(r not in fmt.PAUSES_BY_ITSELF for r in (PauseReason.SLIPPING, PauseReason.STAIRS_MISMATCH))
    assert fmt.phase_suffix(_tel(phase=Phase.PAUSED, pause_reason=PauseReason.LOOP_OVERRUN)) == \
        "LOOP OVERRUN: GOES ON BY ITSELF"
    assert fmt.phase_suffix(_tel(phase=Phase.SAFE_HOLD, hold_reason=HoldReason.IMU_STUCK)) == "IMU STUCK"
    assert fmt.phase_suffix(_tel(phase=Phase.PAUSED, pause_reason=PauseReason.OPERATOR)) == "BY AN OPERATOR: [r] resume"
    assert fmt.phase_suffix(_tel()) == "" and fmt.phase_suffix(None) == ""


def test_the_next_step_names_the_recovery_keys_when_idle():
    idle = _tel(recovery=[ArmMode.CONTINUE, ArmMode.RETREAT], hint="on the flight (pitch +29.6°): arm continue or retreat")
    assert fmt.next_step(idle) == "on the flight (pitch +29.6°): arm continue or retreat ([g] continue · [b] retreat)"
    held = _tel(phase=Phase.SAFE_HOLD, recovery=[ArmMode.CONTINUE], hint="safe hold: abort; reset")
    assert fmt.next_step(held) == "safe hold: abort; reset"  # the keys only once reset
    assert fmt.recovery_text([ArmMode.RETREAT]) == "[b] retreat" and fmt.next_step(_tel()) == ""
