"""What the console allows before asking the robot: pre-arm checks and local refusals."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from console.model import ConsoleView, Link, SentStairs, arm_allowed, local_refusal, prearm_checks
from console.validate import StairsForm, local_preview
from robot_agent.laws.plan import merged_preview, plan
from shared.messages import ArmMode, Direction, HoldReason, Phase, SupervisorState, Telemetry
from shared.profiles import load_robot, stairs_from_values

KENAF = load_robot("kenaf")
ME = "op-a"
FORM = StairsForm(math.radians(30.0), 0.2, 4, Direction.ASCEND)


def telemetry(**kw) -> Telemetry:
    fields = dict(robot_id="r1", seq=1, stamp_s=1.0, phase=Phase.IDLE, direction=None, armed=False, manual=False,
                  pitch_rad=0.0, roll_rad=0.0, heading_error_rad=None, flipper_front_rad=0.0, flipper_rear_rad=0.0,
                  flipper_front_ref_rad=0.0, flipper_rear_ref_rad=0.0, track_left_mps=0.0, track_right_mps=0.0,
                  distance_m=0.0, steps_passed=0, supervisor=SupervisorState.OK, hold_reason=HoldReason.NONE,
                  controller=ME, link_age_s=0.005)
    fields.update(kw)
    return Telemetry(**fields)


def ready(**kw) -> ConsoleView:
    """Everything in order for arming: fresh link, in control, idle, level, stairs accepted as in the form."""
    sent = SentStairs(FORM.incline_rad, FORM.pitch_m, FORM.steps, True, local_preview(KENAF, FORM), "stairs set")
    view = ConsoleView(robot_id="r1", alive=True, telemetry=telemetry(), age_s=0.02, operator_id=ME, observer=False,
                       form=FORM, sent=sent, level_tolerance_rad=KENAF.supervisor.level_tolerance)
    return replace(view, **kw)


def failed(view: ConsoleView) -> dict[str, str]:
    return {c.name: c.detail for c in prearm_checks(view) if not c.ok}


def test_all_checks_pass_when_everything_is_in_order():
    assert failed(ready()) == {} and arm_allowed(ready())
    assert local_refusal("arm", ready()) == ""


def test_telemetry_older_than_half_a_second_is_stale_and_disables_arming():
    v = ready(age_s=0.6)
    assert v.link is Link.STALE and not arm_allowed(v)
    assert "STALE" in failed(v)["link"]
    assert "STALE" in local_refusal("arm", v)
    assert arm_allowed(ready(age_s=0.4))


def test_an_observer_never_arms_but_may_abort_and_pause():
    v = ready(observer=True)
    assert "observer" in failed(v)["control"]
    for command in ("arm", "set_stairs", "start", "reset", "take_control", "manual_override", "drive"):
        assert "observer" in local_refusal(command, v), command
    assert local_refusal("abort", v) == ""
    climbing = ready(observer=True, telemetry=telemetry(phase=Phase.NORMAL_CLIMBING_UP))
    assert local_refusal("pause", climbing) == ""


def test_abort_is_never_refused_while_a_robot_is_selected_whatever_the_link():
    for view in (ready(age_s=5.0), ready(telemetry=None, age_s=None), ready(observer=True, age_s=9.0)):
        assert local_refusal("abort", view) == ""
    assert "no robot" in local_refusal("abort", ready(robot_id=None))


def test_control_held_by_another_operator_is_named():
    v = ready(telemetry=telemetry(controller="op-b"))
    assert "'op-b' holds control" in failed(v)["control"]
    assert "op-b" in local_refusal("arm", v)
    assert "[c]" in failed(ready(telemetry=telemetry(controller="")))["control"]


def test_safe_hold_blocks_arming_and_says_reset():
    v = ready(telemetry=telemetry(phase=Phase.SAFE_HOLD, supervisor=SupervisorState.HOLD,
                                  hold_reason=HoldReason.ABORT))
    f = failed(v)
    assert "reset" in f["phase"] and "abort" in f["supervisor"]
    assert local_refusal("reset", v) == ""
    assert "not in SAFE HOLD" in local_refusal("reset", ready())


def test_a_tilted_robot_is_not_level_beyond_the_profiles_tolerance():
    tol = KENAF.supervisor.level_tolerance
    assert "not level" in failed(ready(telemetry=telemetry(pitch_rad=tol + 0.01)))["level"]
    assert "level" not in failed(ready(telemetry=telemetry(roll_rad=-(tol - 0.01))))


def test_changing_the_form_after_sending_asks_to_send_again():
    v = ready(form=replace(FORM, pitch_m=0.18))
    assert "send again" in failed(v)["stairs"]
    assert "plan" in failed(v)


def test_refused_stairs_and_an_infeasible_direction_block_arming():
    v = ready(sent=replace(ready().sent, accepted=False))
    assert "refused" in failed(v)["stairs"]
    # 45° / 350 mm: climbing up, the robot rocks back at every edge further than the 30 mm the plan allows
    bad_form = StairsForm(math.radians(45.0), 0.35, 4, Direction.ASCEND)
    preview = local_preview(KENAF, bad_form)
    v = ready(form=bad_form, sent=SentStairs(bad_form.incline_rad, 0.35, 4, True, preview, ""))
    assert "rocks back" in failed(v)["plan"]


def test_the_robots_preview_is_read_for_the_direction_in_the_form():
    # Kenaf at 30° with a 10 mm pitch: up is fine; down, eq. (28)'s critical pitch (1.9°) is under e_p
    stairs = stairs_from_values(30.0, 10.0, 4)
    preview = merged_preview(plan(KENAF, stairs, Direction.ASCEND), plan(KENAF, stairs, Direction.DESCEND))
    up = StairsForm(math.radians(30.0), 0.010, 4, Direction.ASCEND)
    sent = SentStairs(up.incline_rad, up.pitch_m, up.steps, True, preview, "stairs set; feasible to ascend")
    assert arm_allowed(ready(form=up, sent=sent))
    down = ready(form=replace(up, direction=Direction.DESCEND), sent=sent)
    assert not arm_allowed(down)
    assert failed(down)["plan"] == ("descend refused: the switch to pitch-down descend would never fire: "
                                    "eq. (28) gives critical pitch 1.9°, not above e_p = 2.9° (eq. 29)")


def test_invalid_form_blocks_sending_the_stairs_with_the_fields_message():
    v = ready(form=None, form_errors={"pitch": "pitch 500 mm is too long"})
    assert "pitch 500 mm is too long" in local_refusal("set_stairs", v)
    assert "pitch 500 mm is too long" in failed(v)["stairs"]


@pytest.mark.parametrize("command, phase, words", [
    ("start", Phase.IDLE, "not ARMED"),
    ("resume", Phase.NORMAL_CLIMBING_UP, "not PAUSED"),
    ("pause", Phase.IDLE, "not climbing"),
    ("drive", Phase.IDLE, "manual override is off"),
    ("set_stairs", Phase.NORMAL_CLIMBING_UP, "only at rest"),
])
def test_a_key_in_the_wrong_state_gets_one_clear_message(command, phase, words):
    assert words in local_refusal(command, ready(telemetry=telemetry(phase=phase)))


def test_start_right_after_an_accepted_arm_is_not_refused_for_lagging_telemetry():
    assert local_refusal("start", ready(just_armed=True)) == ""
    assert local_refusal("start", ready(telemetry=telemetry(phase=Phase.ARMED))) == ""


def test_moving_commands_need_a_fresh_link_but_control_requests_do_not():
    stale = ready(age_s=2.0)
    assert "fresh link" in local_refusal("manual_override", stale)
    assert local_refusal("take_control", stale) == ""


def test_continue_and_retreat_are_sent_only_when_the_robot_offers_them_idle():
    offered = [ArmMode.CONTINUE, ArmMode.RETREAT]
    on_flight = ready(telemetry=telemetry(pitch_rad=math.radians(29.6), recovery=offered))
    assert local_refusal("arm_continue", on_flight) == "" and local_refusal("arm_retreat", on_flight) == ""
    assert "not level" in local_refusal("arm", on_flight)  # a climb from a landing
    held = ready(telemetry=telemetry(phase=Phase.SAFE_HOLD, supervisor=SupervisorState.HOLD, recovery=offered))
    assert "reset first [R], then [g] continue" in local_refusal("arm_continue", held)
    assert "offers no retreat" in local_refusal("arm_retreat", ready())
    observer = replace(on_flight, observer=True)
    assert "observer console" in local_refusal("arm_continue", observer)
