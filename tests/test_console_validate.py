"""The stairs form's checks: each field alone against the robot profile, then the plan across fields."""

from __future__ import annotations

import dataclasses
import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from console.validate import check_direction, check_form, check_incline, check_pitch, check_steps, local_preview
from robot_agent.laws.plan import plan
from shared.messages import Direction
from shared.profiles import ProfileError, load_robot, stairs_from_values

KENAF = load_robot("kenaf")


def test_a_pitch_longer_than_half_the_robot_is_refused_with_the_limit():
    r = check_pitch("500", KENAF)
    assert r.value is None
    g = KENAF.geometry
    half_length_mm = (g.l_f + g.l_m + g.l_r) / 2.0 * 1000.0  # L ≥ 2p: Kenaf's L = 780 mm
    assert f"{half_length_mm:.0f} mm" in r.error and "L ≥ 2p" in r.error and "500" in r.error


def test_the_pitch_and_steps_fields_refuse_what_the_agents_stairs_check_refuses():
    # the stair profile's spec: pitch 10-3000 mm, steps 1-200; the form says so in those figures
    long_robot = dataclasses.replace(KENAF, geometry=dataclasses.replace(KENAF.geometry, l_m=6.0))
    for text, robot in (("10", KENAF), ("3000", long_robot)):
        assert check_pitch(text, robot).ok
        stairs_from_values(30, float(text), 4)  # the agent takes it too
    for text in ("9.9", "3000.1"):
        assert "outside 10 to 3000 mm" in check_pitch(text, long_robot).error
        with pytest.raises(ProfileError):
            stairs_from_values(30, float(text), 4)
    assert check_steps("1").ok and check_steps("200").ok
    assert "outside 1-200" in check_steps("201").error
    with pytest.raises(ProfileError):
        stairs_from_values(30, 200, 201)


def test_the_form_and_the_plan_draw_l_ge_2p_at_the_same_pitch():
    # Kenaf: L = 780 mm, so 390 mm is the longest pitch for the form and the plan alike
    at, beyond = stairs_from_values(30, 390, 4), stairs_from_values(30, 390.5, 4)
    assert check_pitch("390", KENAF).ok and not any("L >= 2p" in r for r in plan(KENAF, at, Direction.ASCEND).reasons)
    assert "L ≥ 2p" in check_pitch("390.5", KENAF).error
    assert any("L >= 2p" in r for r in plan(KENAF, beyond, Direction.ASCEND).reasons)


def test_a_good_pitch_is_converted_to_metres():
    assert check_pitch("200", KENAF).value == 0.2
    assert check_pitch(" 390 ", KENAF).ok  # exactly L/2 is allowed


def test_incline_outside_the_methods_range_names_the_range():
    r = check_incline("60", KENAF)
    assert r.value is None and "15° to 50°" in r.error
    assert math.isclose(check_incline("30", KENAF).value, math.radians(30.0))


def test_non_numbers_are_named_with_what_to_type():
    assert "not a number" in check_incline("thirty", KENAF).error
    assert "not a finite number" in check_pitch("nan", KENAF).error
    assert "empty" in check_pitch("", KENAF).error
    assert "not a whole number" in check_steps("2.5").error
    assert "outside 1-200" in check_steps("0").error
    assert check_steps("4").value == 4


def test_direction_is_ascend_or_descend():
    assert check_direction("Descend").value is Direction.DESCEND
    assert "ascend or descend" in check_direction("up").error


def test_the_form_names_every_bad_field_at_once():
    form, errors = check_form("90", "500", "x", "ascend", KENAF)
    assert form is None and set(errors) == {"incline", "pitch", "steps"}
    form, errors = check_form("30", "200", "4", "descend", KENAF)
    assert errors == {} and form.steps == 4 and form.direction is Direction.DESCEND
    assert form.same_stairs(math.radians(30.0), 0.2, 4) and not form.same_stairs(math.radians(30.0), 0.2, 5)


def test_fields_each_fine_can_still_make_stairs_the_plan_refuses():
    # 350 mm passes the pitch field (≤ 390 mm) but at 45° the robot rocks back at every edge
    form, errors = check_form("45", "350", "4", "ascend", KENAF)
    assert errors == {}
    preview = local_preview(KENAF, form)
    assert not preview.feasible and any("rocks back" in r for r in preview.reasons)
    assert local_preview(KENAF, check_form("30", "200", "4", "ascend", KENAF)[0]).feasible


@given(st.text(max_size=20))
def test_no_text_makes_a_check_raise(text):
    for r in (check_incline(text, KENAF), check_pitch(text, KENAF), check_steps(text), check_direction(text)):
        assert (r.value is None) == bool(r.error)
