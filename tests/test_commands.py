"""Operator commands → Ack, as pure functions: every refusal names what was wrong and
changes nothing (the very same state object comes back)."""

from __future__ import annotations

import dataclasses

import msgspec
import math

import pytest

from robot_agent.core import fsm
from robot_agent.core.authority import Authority
from robot_agent.core.commands import AgentState, Tick, handle
from robot_agent.core.fsm import FsmState, Trigger
from robot_agent.core.supervisor import SupervisorInputs, SupervisorLimits, SupervisorState
from shared import messages as m
from shared import wire
from shared.messages import Direction, EventKind, Phase, RefusalCode
from shared.profiles import load_robot, load_stairs

KENAF = load_robot("kenaf")
LIMITS = SupervisorLimits.from_profile(KENAF)
S30 = load_stairs("paper-30-200")
DEG = math.radians
OP = "op"
_n = iter(range(10**6))


def cmd(cls, operator_id=OP, **kw):
    n = next(_n)
    return cls(request_id=f"r{n}", operator_id=operator_id, session_id="s1", seq=n, **kw)


def tick(t=1.0, pitch=0.0, roll=0.0, problem="", abort=False, heartbeat=1.0, armed_or_moving=False):
    sup_in = SupervisorInputs(t_s=t, newest_frame_t_s=t, last_heartbeat_t_s=heartbeat, pitch_rad=pitch,
                              roll_rad=roll, armed_or_moving=armed_or_moving, abort_requested=abort)
    return Tick(t, KENAF, LIMITS, sup_in, pitch, roll, 0.0, problem, abort)


def in_control() -> AgentState:
    return AgentState(authority=Authority(holder=OP, heartbeat_t_s=1.0))


def with_stairs(stairs=S30) -> AgentState:
    st, ack, _ = handle(in_control(), cmd(m.SetStairs, incline_rad=stairs.incline, pitch_m=stairs.pitch,
                                          steps=stairs.steps), tick())
    assert ack.accepted, ack.text
    return st


def refused(state, command, t=None):
    out, ack, notes = handle(state, command, t or tick())
    assert out is state, "a refused command must change nothing"
    assert not ack.accepted and ack.request_id == command.request_id
    assert notes and notes[0].kind is EventKind.REFUSAL and notes[0].code == ack.code.value
    return ack


# ---------------------------------------------------------------- set stairs


def test_set_stairs_accepts_the_paper_stairs_with_a_plan_preview():
    st = with_stairs()
    _, ack, _ = handle(in_control(), cmd(m.SetStairs, incline_rad=S30.incline, pitch_m=S30.pitch, steps=4), tick())
    assert st.stairs.incline == pytest.approx(S30.incline) and st.stairs.steps == 4
    assert ack.plan is not None and ack.plan.feasible and ack.plan.reasons == []
    # the preview holds both directions' plans, typed, SI: the stairs as sent, §6.2's speeds
    pv = ack.plan
    assert (pv.incline_rad, pv.pitch_m, pv.steps) == (pytest.approx(DEG(30)), pytest.approx(0.2), 4)
    assert pv.ascend.feasible and pv.ascend.speed_mps == pytest.approx(0.05)  # 50 mm/s forward
    assert pv.descend.feasible and pv.descend.speed_mps == pytest.approx(-0.05)  # 50 mm/s backward
    assert pv.ascend.switch_distance_m > 0 and pv.descend.critical_pitch_rad > 0
    assert "feasible to ascend and descend" in ack.text
    assert wire.decode(wire.encode(ack), m.Ack) == ack  # fits on the wire


def test_set_stairs_refuses_a_pitch_that_breaks_l_ge_2p():
    # 500 mm: too long to climb up (L = 780 mm allows at most 390) and down (l_m = 470 mm)
    ack = refused(in_control(), cmd(m.SetStairs, incline_rad=DEG(30), pitch_m=0.50, steps=4))
    assert ack.code is RefusalCode.INVALID_STAIRS
    assert "breaks L >= 2p" in ack.text and "390 mm" in ack.text
    assert "longer than the main track (l_m = 470 mm)" in ack.text
    assert ack.plan is not None and not ack.plan.feasible
    # each direction's own reason, in its own part: L >= 2p limits climbing up, l_m climbing down
    assert any("breaks L >= 2p" in r for r in ack.plan.ascend.reasons)
    assert any("longer than the main track" in r for r in ack.plan.descend.reasons)
    assert not any("breaks L >= 2p" in r for r in ack.plan.descend.reasons)


def test_set_stairs_accepts_a_pitch_only_one_direction_can_take_and_says_why():
    new, ack, _notes = handle(in_control(), cmd(m.SetStairs, incline_rad=DEG(30), pitch_m=0.40, steps=4), tick())
    assert ack.accepted and "feasible to descend" in ack.text and "ascend: pitch 400 mm breaks L >= 2p" in ack.text


def test_set_stairs_refuses_an_inclination_outside_the_robot_range():
    ack = refused(in_control(), cmd(m.SetStairs, incline_rad=DEG(60), pitch_m=0.2, steps=4))
    assert ack.code is RefusalCode.INVALID_STAIRS and "outside this robot's range 15.0° to 50.0°" in ack.text


@pytest.mark.parametrize("steps,words", [(0, "'steps' = 0"), (-3, "'steps' = -3")])
def test_set_stairs_refuses_fewer_than_one_step(steps, words):
    ack = refused(in_control(), cmd(m.SetStairs, incline_rad=DEG(30), pitch_m=0.2, steps=steps))
    assert ack.code is RefusalCode.INVALID_STAIRS and words in ack.text and "whole number from 1" in ack.text


def test_set_stairs_refuses_non_finite_values():
    ack = refused(in_control(), cmd(m.SetStairs, incline_rad=math.nan, pitch_m=0.2, steps=4))
    assert ack.code is RefusalCode.INVALID_STAIRS and "finite" in ack.text


def test_set_stairs_only_at_rest():
    st = msgspec.structs.replace(with_stairs(), fsm=FsmState(phase=Phase.NORMAL_CLIMBING_UP))
    ack = refused(st, cmd(m.SetStairs, incline_rad=DEG(30), pitch_m=0.2, steps=4))
    assert ack.code is RefusalCode.NOT_IDLE and "normal_climbing_up" in ack.text


# ---------------------------------------------------------------- arm


def test_arm_after_stairs_arms_with_a_course():
    st, ack, notes = handle(with_stairs(), cmd(m.Arm, direction=Direction.DESCEND), tick())
    assert ack.accepted and st.fsm.phase is Phase.ARMED and st.fsm.direction is Direction.DESCEND
    assert st.course is not None and st.course.plan.direction is Direction.DESCEND
    assert any(n.kind is EventKind.PHASE for n in notes)


def test_arm_without_stairs_is_refused():
    ack = refused(in_control(), cmd(m.Arm, direction=Direction.ASCEND))
    assert ack.code is RefusalCode.NO_STAIRS and "set_stairs" in ack.text


def test_arm_not_level_names_the_figures():
    # the limit: the floor's level tolerance (5°) plus the tilt a believable accelerometer bias
    # shows (3σ of 10 mg on both horizontal axes: 2.4°)
    limit = KENAF.arming_tilt_limit()
    assert math.degrees(limit) == pytest.approx(5.0 + math.degrees(math.asin(3 * 0.010 * math.sqrt(2))), abs=0.01)
    ack = refused(with_stairs(), cmd(m.Arm, direction=Direction.ASCEND), tick(pitch=DEG(8.0)))
    assert ack.code is RefusalCode.NOT_LEVEL and "|pitch| 8.0° beyond 7.4°" in ack.text
    ack = refused(with_stairs(), cmd(m.Arm, direction=Direction.ASCEND), tick(roll=DEG(-7.5)))
    assert ack.code is RefusalCode.NOT_LEVEL and "|roll| 7.5°" in ack.text


def test_arm_with_stale_sensors_is_refused():
    ack = refused(with_stairs(), cmd(m.Arm, direction=Direction.ASCEND), tick(problem="sensors stale: 0.2 s"))
    assert ack.code is RefusalCode.SENSORS_STALE and "sensors stale" in ack.text


def test_arm_lists_every_reason_and_codes_the_first():
    st = msgspec.structs.replace(in_control(), fsm=FsmState(phase=Phase.PAUSED))
    ack = refused(st, cmd(m.Arm, direction=Direction.ASCEND), tick(pitch=DEG(9.0), problem="no sensor frame"))
    assert ack.code is RefusalCode.NOT_IDLE
    for words in ("paused, not idle", "no stairs", "no sensor frame", "not level"):
        assert words in ack.text


def test_arm_while_the_supervisor_holds_is_refused():
    st = msgspec.structs.replace(with_stairs(), supervisor=SupervisorState(holding=True, reason=m.HoldReason.ABORT))
    ack = refused(st, cmd(m.Arm, direction=Direction.ASCEND))
    assert ack.code is RefusalCode.HOLD_ACTIVE and "abort" in ack.text


def test_stairs_feasible_one_way_only_arm_that_way_only():
    # a Kenaf whose front flipper cannot go below -70°: at 45° pitch-down ascend needs -87° (eq. 10)
    robot = dataclasses.replace(KENAF, flippers=dataclasses.replace(KENAF.flippers, angle_min=DEG(-70)))
    t = msgspec.structs.replace(tick(), robot=robot)
    s45 = load_stairs("paper-45-200")
    st, ack, _ = handle(in_control(), cmd(m.SetStairs, incline_rad=s45.incline, pitch_m=s45.pitch, steps=4), t)
    assert ack.accepted and "feasible to descend" in ack.text and "ascend: pitch-down ascend front" in ack.text
    assert not ack.plan.ascend.feasible and ack.plan.descend.feasible and ack.plan.feasible
    assert ack.plan.ascend.reasons[0].startswith("pitch-down ascend front flipper (eq. 10) needs -8")
    ack = refused(st, cmd(m.Arm, direction=Direction.ASCEND), t)
    assert ack.code is RefusalCode.INVALID_STAIRS and "outside the flipper range" in ack.text
    _, ack, _ = handle(st, cmd(m.Arm, direction=Direction.DESCEND), t)
    assert ack.accepted


# ---------------------------------------------------------------- start, pause, resume, reset


def armed() -> AgentState:
    st, ack, _ = handle(with_stairs(), cmd(m.Arm, direction=Direction.ASCEND), tick())
    assert ack.accepted
    return st


def test_start_only_when_armed():
    ack = refused(with_stairs(), cmd(m.Start))
    assert ack.code is RefusalCode.NOT_ARMED and "not armed" in ack.text
    st, ack, _ = handle(armed(), cmd(m.Start), tick())
    assert ack.accepted and st.fsm.phase is Phase.PITCH_UP_ASCEND


def test_disarm_only_when_armed_back_to_idle_with_no_course():
    ack = refused(with_stairs(), cmd(m.Disarm))
    assert ack.code is RefusalCode.NOT_ARMED and "not armed" in ack.text
    st, ack, notes = handle(armed(), cmd(m.Disarm), tick())
    assert ack.accepted and st.fsm.phase is Phase.IDLE and not st.fsm.armed and st.course is None
    assert st.stairs is not None  # the stairs stay set: arm again to climb
    assert [n.text for n in notes if n.kind is EventKind.PHASE] == ["armed → idle: disarmed by op"]
    ack = refused(armed(), cmd(m.Disarm, operator_id="other"))
    assert ack.code is RefusalCode.NOT_IN_CONTROL


def test_pause_only_while_climbing_and_resume_only_when_paused():
    ack = refused(armed(), cmd(m.Pause))
    assert ack.code is RefusalCode.NOT_RUNNING
    st, _, _ = handle(armed(), cmd(m.Start), tick())
    ack = refused(st, cmd(m.Resume))
    assert ack.code is RefusalCode.NOT_PAUSED
    paused, ack, _ = handle(st, cmd(m.Pause, operator_id="someone-else"), tick())
    assert ack.accepted and paused.fsm.phase is Phase.PAUSED
    back, ack, _ = handle(paused, cmd(m.Resume), tick())
    assert ack.accepted and back.fsm.phase is Phase.PITCH_UP_ASCEND


def test_abort_is_always_accepted_and_wins_over_the_rest_of_its_tick():
    st = armed()
    t = tick(abort=True)
    _, ack, _ = handle(st, cmd(m.Abort, operator_id="anyone"), t)
    assert ack.accepted
    for c in (cmd(m.Start), cmd(m.Resume), cmd(m.ManualOverride, enable=True), cmd(m.Reset)):
        ack = refused(st, c, t)
        assert ack.code is RefusalCode.HOLD_ACTIVE and "abort" in ack.text


def test_reset_only_in_safe_hold_and_then_idle():
    ack = refused(armed(), cmd(m.Reset))
    assert ack.code is RefusalCode.NOT_HOLDING
    st = armed()
    sup = SupervisorState(holding=True, reason=m.HoldReason.ABORT, hold_t_s=0.5)
    held = msgspec.structs.replace(st, supervisor=sup, fsm=fsm.fire(st.fsm, Trigger.HOLD, 0.5))
    out, ack, notes = handle(held, cmd(m.Reset), tick())
    assert ack.accepted and out.fsm.phase is Phase.IDLE and not out.fsm.armed and out.course is None
    assert not out.supervisor.holding and out.supervisor.must_pass_idle  # and still no motion
    assert [n.kind for n in notes] == [EventKind.RESET, EventKind.PHASE]


def test_reset_refused_while_the_attitude_is_beyond_the_limit():
    st = armed()
    sup = SupervisorState(holding=True, reason=m.HoldReason.ATTITUDE_LIMIT, hold_t_s=0.5)
    held = msgspec.structs.replace(st, supervisor=sup, fsm=fsm.fire(st.fsm, Trigger.HOLD, 0.5))
    ack = refused(held, cmd(m.Reset), tick(pitch=DEG(70)))
    assert ack.code is RefusalCode.NOT_LEVEL and "attitude_limit" in ack.text


# ---------------------------------------------------------------- authority, manual, unknown


def test_moving_commands_only_from_the_holder():
    st = with_stairs()
    for c in (cmd(m.Arm, operator_id="other", direction=Direction.ASCEND), cmd(m.Start, operator_id="other"),
              cmd(m.SetStairs, operator_id="other", incline_rad=0.5, pitch_m=0.2, steps=4),
              cmd(m.ManualOverride, operator_id="other", enable=True)):
        ack = refused(st, c)
        assert ack.code is RefusalCode.NOT_IN_CONTROL and "'op'" in ack.text
    ack = refused(AgentState(), cmd(m.Arm, direction=Direction.ASCEND))
    assert ack.code is RefusalCode.NOT_IN_CONTROL and "take control first" in ack.text


def test_take_and_release_control():
    st, ack, notes = handle(AgentState(), cmd(m.TakeControl), tick())
    assert ack.accepted and st.authority.holder == OP and notes[0].kind is EventKind.CONTROL
    ack = refused(st, cmd(m.TakeControl, operator_id="other"))
    assert ack.code is RefusalCode.CONTROL_HELD
    out, ack, _ = handle(st, cmd(m.ReleaseControl), tick())
    assert ack.accepted and out.authority.holder is None


def test_manual_override_is_refused_while_holding_and_disarms():
    st = armed()
    held = msgspec.structs.replace(st, supervisor=SupervisorState(holding=True, reason=m.HoldReason.ABORT),
                               fsm=fsm.fire(st.fsm, Trigger.HOLD, 0.5))
    ack = refused(held, cmd(m.ManualOverride, enable=True))
    assert ack.code is RefusalCode.HOLD_ACTIVE
    out, ack, _ = handle(st, cmd(m.ManualOverride, enable=True), tick())
    assert ack.accepted and out.fsm.phase is Phase.MANUAL and out.course is None
    off, ack, _ = handle(out, cmd(m.ManualOverride, enable=False), tick())
    assert ack.accepted and off.fsm.phase is Phase.IDLE


def test_an_unknown_command_is_refused_by_name():
    class Dance:
        request_id = "r-x"
        operator_id = OP

    state = in_control()
    out, ack, _ = handle(state, Dance(), tick())
    assert out is state and ack.code is RefusalCode.UNKNOWN_COMMAND and "Dance" in ack.text
    assert "set_stairs" in ack.text  # lists the known ones


def test_the_largest_plan_preview_fits_on_the_wire():
    # a Kenaf whose flippers reach only -30°: both directions refused with flipper-range reasons,
    # each reason in the Ack's text, its merged reasons and its direction's part
    robot = dataclasses.replace(KENAF, flippers=dataclasses.replace(KENAF.flippers, angle_min=DEG(-30)))
    t = msgspec.structs.replace(tick(), robot=robot)
    ack = refused(in_control(), cmd(m.SetStairs, incline_rad=DEG(51), pitch_m=3.0, steps=200), t)
    assert ack.plan is not None and len(wire.encode(ack)) < m.MAX_PAYLOAD_BYTES
