"""Feasibility, the plan's figures, the phase → references table and `stairpilot plan`."""

import dataclasses
import json
import math

import msgspec
import pytest

from robot_agent.laws import common as laws
from robot_agent.laws import phase_refs
from robot_agent.laws.descend import PIState
from robot_agent.laws.plan import MAX_BACKWARD_ROCK_M, backward_rock, merged_preview, plan, support_margin
from shared import robot_geometry as rg
from shared import stair_geometry as sg
from shared.cli import main
from shared.messages import Direction, Phase, PlanPreview
from shared.profiles import load_robot, load_stairs, stairs_from_values

KENAF = load_robot("kenaf")
G, C = KENAF.geometry, KENAF.controller
T = rg.taper_angles(KENAF)
DEG = math.radians
PAPER = ["paper-30-200", "paper-30-300", "paper-45-200"]


def with_controller(**changes):
    return dataclasses.replace(KENAF, controller=dataclasses.replace(C, **changes))


def with_flippers(**changes):
    return dataclasses.replace(KENAF, flippers=dataclasses.replace(KENAF.flippers, **changes))


# ---------------------------------------------------------------- the paper's conditions


@pytest.mark.parametrize("name", PAPER)
@pytest.mark.parametrize("direction", list(Direction))
def test_the_papers_three_conditions_are_feasible_for_kenaf(name, direction):
    p = plan(KENAF, load_stairs(name), direction)
    assert p.feasible, p.reasons
    assert p.reasons == ()
    assert (p.ascend is not None) == (direction is Direction.ASCEND)
    assert (p.descend is not None) == (direction is Direction.DESCEND)
    assert p.normal_front == T.front and p.normal_rear == T.rear


@pytest.mark.parametrize("name", PAPER)
def test_ascend_plan_is_ordered_as_the_climb(name):
    stairs = load_stairs(name)
    a = plan(KENAF, stairs, Direction.ASCEND).ascend
    assert a.h == pytest.approx(0.05 if stairs.incline < DEG(40) else 0.08)  # §6.2
    assert a.pitch_up_exit_pitch == pytest.approx(stairs.incline - C.e_p)
    assert 0 < a.switch_distance < a.cog_over_edge_travel + a.normal_entry_offset
    assert a.switch_lead == pytest.approx(a.h / math.sin(stairs.incline))
    assert a.pitch_down_front < 0 < a.fall_pitch < stairs.incline  # flipper down; body tips forward
    assert a.front_swing_time < a.switch_lead / C.ascend_speed  # it gets there in time


def test_geometry_md_figure_for_the_pitch_down_front_angle_is_matched_within_a_degree():
    # geometry.md: −51.8° for Kenaf at 30°/200 mm, h = 50 mm — that is the CoG with the flippers
    # folded (−51.76°); we take it with the flippers where they are then (−51.2°, ~1 mm of tip height)
    a = plan(KENAF, load_stairs("paper-30-200"), Direction.ASCEND).ascend
    assert math.degrees(a.pitch_down_front) == pytest.approx(-51.8, abs=1.0)


@pytest.mark.parametrize("name", PAPER)
def test_descend_plan_thresholds_are_ordered(name):
    stairs = load_stairs(name)
    d = plan(KENAF, stairs, Direction.DESCEND).descend
    assert d.ready_pitch < -C.e_p == d.ready_level_pitch
    assert 0 < d.pitch_down_pitch < d.critical_pitch < d.normal_entry_pitch < stairs.incline
    if stairs.incline > DEG(40):
        assert d.normal_entry_front is None  # eq. (25) dropped at 45°
    else:
        assert d.normal_entry_front < 0


def test_dropping_eq25_is_noted_not_refused():
    p = plan(KENAF, load_stairs("paper-45-200"), Direction.DESCEND)
    assert p.feasible and any("eq. (25) dropped" in n for n in p.notes)


# ---------------------------------------------------------------- refusals


def test_pitch_too_long_for_the_robot():
    p = plan(KENAF, stairs_from_values(30, 500, 4), Direction.ASCEND)
    assert not p.feasible and p.ascend is None
    assert any(r.startswith("pitch 500 mm breaks L >= 2p: L = 780 mm allows at most 390 mm") for r in p.reasons)
    # climbing down, the bound is the main track: it alone spans a pitch when the flippers lift
    p = plan(KENAF, stairs_from_values(30, 500, 4), Direction.DESCEND)
    assert not p.feasible
    assert p.reasons == ("pitch 500 mm is longer than the main track (l_m = 470 mm): climbing down, the robot "
                         "rests on its main track alone when the flippers lift in the pitch-down phase (eqs. 3-4) "
                         "and it must span a pitch; the pitch must be at most 470 mm",)
    assert plan(KENAF, stairs_from_values(30, 470, 4), Direction.DESCEND).feasible


@pytest.mark.parametrize("incline,pitch", [(30, 350), (45, 300), (33, 340), (40, 350)])
def test_ordinary_and_steep_building_stairs_are_accepted_both_ways(incline, pitch):
    # the cells: building stairs (≈ 30–33°, 330–350 mm) and 45°/300 mm; the CoG can pass
    # behind the lowest edge here, but the rear drops less than the rock limit onto the tread
    for direction in Direction:
        p = plan(KENAF, stairs_from_values(incline, pitch, 4), direction)
        assert p.feasible, (direction, p.reasons)


def test_ascending_a_pitch_that_rocks_the_robot_too_far_is_refused_with_its_limit():
    p = plan(KENAF, stairs_from_values(45, 350, 4), Direction.ASCEND)  # L >= 2p holds (350 <= 390)
    assert not p.feasible and p.ascend is None
    (reason,) = p.reasons
    # from the geometry: the CoG's vertical meets the stair line M ahead of the rear end of the
    # support; the lowest edge can be up to a pitch ahead of it, the tread under the rear end
    # then lies (p − M) sin θs below the line
    margin = support_margin(KENAF, DEG(45))
    assert margin * 1000 == pytest.approx(297, abs=0.5)
    rock = (0.350 - margin) * math.sin(DEG(45))
    assert rock * 1000 == pytest.approx(37.7, abs=0.1) and rock > MAX_BACKWARD_ROCK_M
    limit = margin + MAX_BACKWARD_ROCK_M / math.sin(DEG(45))
    assert reason.startswith("pitch 350 mm at 45.0°, climbing up: at every step edge the robot rocks back")
    assert f"passes {(0.350 - margin) * 1000:.0f} mm behind the lowest edge" in reason
    assert f"its rear drops {rock * 1000:.0f} mm onto the tread below" in reason
    assert reason.endswith(f"at 45.0° the pitch must be at most {limit * 1000:.0f} mm")
    assert plan(KENAF, stairs_from_values(45, 350, 4), Direction.DESCEND).feasible  # no odometry switch down
    assert plan(KENAF, stairs_from_values(45, limit * 1000 - 1, 4), Direction.ASCEND).feasible


def test_the_rock_is_the_drop_onto_the_tread_in_the_geometry():
    """Slide the robot along the stair line (flippers in line); where its CoG's vertical is behind
    the lowest edge under it, turn it back about that edge until the rear end of the support
    meets the tread below: the largest such drop is backward_rock."""
    theta_s, stairs = DEG(40), stairs_from_values(40, 400, 12)
    rear_end_body = (-(G.l_m / 2 + G.l_r * math.cos(T.rear)), -G.r_m)
    worst = 0.0
    for i in range(400):  # one pitch's worth of positions
        s = 4 * stairs.pitch + stairs.pitch * i / 400
        pose = rg.pose_with_body_point_at((0.0, -G.r_m), sg.stair_line_point(stairs, s), theta_s)
        rear = rg.body_to_world(pose, rear_end_body)
        front_end = G.l_m / 2 + G.l_f * math.cos(T.front)
        under = [e for e in sg.edges(stairs) if rear_end_body[0] < rg.world_to_body(pose, e)[0] <= front_end]
        lowest = min(under, key=lambda e: e[0])
        cog = rg.body_to_world(pose, rg.centre_of_gravity(KENAF, T.front, T.rear))
        if cog[0] < lowest[0]:  # behind it: the rear end comes down onto the tread below
            worst = max(worst, rear[1] - sg.ground_height(stairs, rear[0]))
    assert worst == pytest.approx(backward_rock(KENAF, theta_s, stairs.pitch), abs=0.002)
    assert backward_rock(KENAF, theta_s, support_margin(KENAF, theta_s) - 0.001) == 0.0


def test_support_margin_is_where_the_gravity_line_leaves_the_support():
    """Geometry: on the stair line with flippers in line, slide the robot along; the rearmost
    edge under its flat can sit up to one pitch ahead of the flat's rear end."""
    theta_s = DEG(30)
    margin = support_margin(KENAF, theta_s)
    for p_mm, falls in ((margin * 1000 - 10, False), (margin * 1000 + 10, True)):
        stairs = stairs_from_values(30, p_mm, 12)
        worst = math.inf
        for i in range(200):  # positions along the flight, one pitch's worth
            s = 3 * stairs.pitch + stairs.pitch * i / 200
            pose = rg.pose_with_body_point_at((0.0, -G.r_m), sg.stair_line_point(stairs, s), theta_s)
            rear_end = -(G.l_m / 2 + G.l_r * math.cos(T.rear))
            front_end = G.l_m / 2 + G.l_f * math.cos(T.front)
            under = [e for e in sg.edges(stairs) if rear_end <= rg.world_to_body(pose, e)[0] <= front_end]
            rearmost = min(under, key=lambda e: e[0])
            cog = rg.body_to_world(pose, rg.centre_of_gravity(KENAF, T.front, T.rear))
            worst = min(worst, cog[0] - rearmost[0])  # gravity line ahead of the rearmost contact?
        assert (worst < 0) is falls
    p = plan(KENAF, stairs_from_values(30, margin * 1000 - 10, 4), Direction.ASCEND)
    assert p.feasible


@pytest.mark.parametrize("incline", [10, 55])
def test_inclination_outside_the_robots_range(incline):
    p = plan(KENAF, stairs_from_values(incline, 200, 4), Direction.ASCEND)
    assert not p.feasible
    assert f"inclination {incline:.1f}° is outside this robot's range 15.0° to 50.0°" in p.reasons


def test_no_steps():
    stairs = dataclasses.replace(load_stairs("paper-30-200"), steps=0)  # not from a file: unchecked
    p = plan(KENAF, stairs, Direction.ASCEND)
    assert not p.feasible
    assert "steps 0 breaks n >= 1: a flight needs at least one step" in p.reasons


def test_free_fall_margin_over_h_max():
    p = plan(with_controller(h_max=0.04), load_stairs("paper-30-200"), Direction.ASCEND)
    assert not p.feasible
    assert "free-fall margin h = 50 mm exceeds h_max = 40 mm" in p.reasons


def test_flipper_angles_outside_the_range_are_named():
    p = plan(with_flippers(angle_min=DEG(-45)), load_stairs("paper-30-200"), Direction.ASCEND)
    assert not p.feasible
    assert any(r.startswith("pitch-down ascend front flipper (eq. 10) needs -51.2°") for r in p.reasons)
    assert all("outside the flipper range -45.0° to 170.0°" in r for r in p.reasons)
    p = plan(with_flippers(angle_min=DEG(-30)), load_stairs("paper-30-200"), Direction.DESCEND)
    assert any(r.startswith("descend-ready rear flipper (eq. 17) needs -36.0°") for r in p.reasons)


def test_slow_flipper_cannot_swing_down_within_the_lead():
    p = plan(with_flippers(max_rate=DEG(20)), load_stairs("paper-30-200"), Direction.ASCEND)
    assert not p.feasible
    assert any("needs 3.08 s to swing to -51.2°" in r and "leaves only 2.00 s" in r for r in p.reasons)


def test_too_little_descend_ready_tilt():
    p = plan(with_controller(theta_de=0.0), load_stairs("paper-30-200"), Direction.DESCEND)
    assert not p.feasible
    assert any("tilts only -2.6°, within the pitch detection error e_p = 2.9°" in r for r in p.reasons)


def on_the_stair_line_with_the_cog_over(stairs, theta_s, theta_f, theta_r, x_world):
    """The body on the stair line at θs (rad) slid so that the CoG's vertical is at ``x_world`` (m)."""
    origin = rg.pose_with_body_point_at((0.0, -G.r_m), sg.stair_line_point(stairs, 0.0), theta_s)
    cog = rg.body_to_world(origin, rg.centre_of_gravity(KENAF, theta_f, theta_r))
    s = (x_world - cog[0]) / math.cos(theta_s)
    return rg.pose_with_body_point_at((0.0, -G.r_m), sg.stair_line_point(stairs, s), theta_s)


def test_every_reason_is_listed_at_once():
    """60°, 500 mm: too steep for Kenaf, too long a pitch, a backward fall, and no pitch-down front
    angle; each reason derived here from the profile and the geometry, not from the planner."""
    stairs = stairs_from_values(60, 500, 4)
    theta_s = DEG(60)
    p = plan(KENAF, stairs, Direction.ASCEND)
    assert not p.feasible and p.ascend is None

    # 1. the profile's inclination range
    assert not C.incline_min <= theta_s <= C.incline_max
    steep = (f"inclination 60.0° is outside this robot's range {math.degrees(C.incline_min):.1f}° to "
             f"{math.degrees(C.incline_max):.1f}°")
    # 2. L >= 2p, with L the length of the tracks in line
    length = G.l_f + G.l_m + G.l_r
    assert length < 2 * stairs.pitch
    long_pitch = (f"pitch 500 mm breaks L >= 2p: L = {length * 1000:.0f} mm allows at most {length * 500:.0f} mm "
                  "(climbing up, the robot would at times rest on a single step edge)")
    # 3. flippers in line on the stair line: where the CoG's vertical meets the stair line, measured
    # from the rear flipper's tangent point; the lowest edge can lie a pitch ahead of that end, and
    # the rear end then drops (p − margin) sin θs onto the tread below
    on_line = sg.stair_line_point(stairs, 0.0)  # body point (0, −r_m) here
    pose = rg.pose_with_body_point_at((0.0, -G.r_m), on_line, theta_s)
    cog = rg.body_to_world(pose, rg.centre_of_gravity(KENAF, T.front, T.rear))
    margin_mm = 1000 * ((cog[0] - on_line[0]) / math.cos(theta_s) + G.l_m / 2 + G.l_r * math.cos(T.rear))
    assert margin_mm == pytest.approx(226, abs=1) and margin_mm < 500
    # 4. eq. (10): with the CoG over the top edge, no front flipper angle in the whole range brings
    # the tip's lowest point down to h above the upper floor: the body is too steep, the axle too high
    h = KENAF.free_fall_margin_at(theta_s)
    assert h == pytest.approx(0.08)  # the table's last row (45°) holds beyond it
    lowest = []
    for i in range(181):
        theta_f = KENAF.flippers.angle_min + (KENAF.flippers.angle_max - KENAF.flippers.angle_min) * i / 180
        at_edge = on_the_stair_line_with_the_cog_over(stairs, theta_s, theta_f, T.rear, sg.top_edge(stairs)[0])
        tip = rg.body_to_world(at_edge, rg.pulley_centres(KENAF, theta_f, T.rear).front_tip)
        lowest.append(tip[1] - G.r_f - sg.upper_floor_height(stairs))
    assert min(lowest) > h

    reasons = list(p.reasons)
    assert len(reasons) == 4, reasons
    assert steep in reasons and long_pitch in reasons
    (fall,) = [r for r in reasons if "rocks back" in r]
    rock_mm = (500 - margin_mm) * math.sin(theta_s)
    assert fall.startswith("pitch 500 mm at 60.0°, climbing up: at every step edge the robot rocks back")
    assert f"passes {500 - margin_mm:.0f} mm behind the lowest edge it rests on" in fall
    assert f"its rear drops {rock_mm:.0f} mm onto the tread below" in fall
    (front,) = [r for r in reasons if "eq. 10" in r]
    assert front == (f"the front flipper ({G.l_f * 1000:.0f} mm) cannot put its tip {h * 1000:.0f} mm above the "
                     "upper floor when the centre of gravity passes the top edge (eq. 10 has no solution)")


# ---------------------------------------------------------------- preview


# Kenaf by hand: taper angle Δ = asin((r_f − r_m) / l_f) = asin(28 / 155) for both flippers
# (eq. 1, exact form: the lower belt in line with the main track's); §6.2: e_p = 2.9°, θde = −36°.
TAPER = math.asin((84 - 56) / 155)
E_P = DEG(2.9)
ASCEND_LAW_VALUES = ("pitch_up_exit_pitch_rad", "h_m", "pitch_down_front_rad", "pitch_down_rear_rad",
                     "switch_distance_m")
DESCEND_LAW_VALUES = ("ready_rear_rad", "ready_level_pitch_rad", "normal_entry_pitch_rad", "critical_pitch_rad",
                      "pitch_down_pitch_rad")


def test_ascend_preview_carries_the_plan_in_si_and_survives_the_wire():
    pv = plan(KENAF, load_stairs("paper-30-200"), Direction.ASCEND).preview()
    assert pv.feasible and pv.reasons == [] and pv.descend is None  # one direction planned
    assert (pv.incline_rad, pv.pitch_m, pv.steps) == (pytest.approx(DEG(30)), pytest.approx(0.2), 4)
    a = pv.ascend
    assert a.feasible and a.reasons == [] and a.speed_mps == pytest.approx(0.05)  # §6.2: 50 mm/s forward
    assert a.normal_front_rad == pytest.approx(TAPER) and a.normal_rear_rad == pytest.approx(TAPER)  # eq. (5)
    assert a.pitch_up_exit_pitch_rad == pytest.approx(DEG(30) - E_P)  # eq. (9): θs − e_p
    assert a.h_m == pytest.approx(0.050)  # §6.2: h = 50 mm at 30°
    assert math.degrees(a.pitch_down_front_rad) == pytest.approx(-51.8, abs=1.0)  # geometry.md's figure
    assert a.pitch_down_rear_rad < TAPER  # eq. (12): rotated down from in line until it meets the flight
    assert 0 < a.switch_distance_m < 4 * 0.2  # the switch fires before the flight's length is travelled
    back = msgspec.msgpack.decode(msgspec.msgpack.encode(pv), type=PlanPreview)
    assert back == pv


def test_descend_preview_carries_the_thresholds_of_eqs_17_to_29():
    pv = plan(KENAF, load_stairs("paper-30-200"), Direction.DESCEND).preview()
    assert pv.feasible and pv.ascend is None
    d = pv.descend
    assert d.speed_mps == pytest.approx(-0.05)  # §6.2: 50 mm/s backward
    assert d.normal_front_rad == pytest.approx(TAPER) and d.normal_rear_rad == pytest.approx(TAPER)  # eq. (5)
    assert d.ready_rear_rad == pytest.approx(DEG(-36))  # eq. (17): θde
    assert d.ready_level_pitch_rad == pytest.approx(-E_P)  # eq. (20)
    assert d.normal_entry_pitch_rad == pytest.approx(DEG(30) - E_P)  # eq. (26)
    assert 0 < d.critical_pitch_rad < DEG(30)  # eq. (28): between level and the stairs
    assert d.pitch_down_pitch_rad == pytest.approx(d.critical_pitch_rad - E_P)  # eq. (29)


def test_preview_of_a_refusal_has_its_reasons_and_no_law_values():
    pv = plan(KENAF, stairs_from_values(30, 500, 4), Direction.ASCEND).preview()
    a = pv.ascend
    assert not pv.feasible and not a.feasible
    assert any(r.startswith("pitch 500 mm breaks L >= 2p: L = 780 mm allows at most 390 mm") for r in a.reasons)
    assert pv.reasons == a.reasons  # one direction planned: its reasons as they are, unprefixed
    assert all(getattr(a, name) is None for name in ASCEND_LAW_VALUES)
    assert a.normal_front_rad == pytest.approx(TAPER)  # eq. (5) needs no law: there for any stairs


# ---------------------------------------------------------------- the agent's merged preview

SLOW_FLIPPERS = with_flippers(max_rate=DEG(20))  # the front cannot swing to −51° within the 2 s lead


def test_merged_preview_is_feasible_either_way_and_prefixes_only_the_refused_directions_reasons():
    s30 = load_stairs("paper-30-200")
    pv = merged_preview(plan(SLOW_FLIPPERS, s30, Direction.ASCEND), plan(SLOW_FLIPPERS, s30, Direction.DESCEND))
    assert pv.feasible and not pv.ascend.feasible and pv.descend.feasible
    (reason,) = pv.ascend.reasons
    assert reason.startswith("the front flipper needs 3.08 s to swing")  # 61.6° at 20°/s
    assert pv.reasons == [f"ascend: {reason}"]  # for the Ack's text
    assert pv.descend.reasons == [] and pv.descend.ready_rear_rad == pytest.approx(DEG(-36))
    assert all(getattr(pv.ascend, name) is None for name in ASCEND_LAW_VALUES)


def test_merged_preview_of_stairs_both_directions_refuse():
    # 500 mm: L = 780 mm spans at most 390 mm climbing up; climbing down it is longer than the main
    # track (l_m = 470 mm): each direction refused for its own reasons, prefixed in the merged list
    s = stairs_from_values(30, 500, 4)
    pv = merged_preview(plan(KENAF, s, Direction.ASCEND), plan(KENAF, s, Direction.DESCEND))
    assert not pv.feasible and not pv.ascend.feasible and not pv.descend.feasible
    assert pv.ascend.reasons[0].startswith("pitch 500 mm breaks L >= 2p: L = 780 mm allows at most 390 mm")
    assert any("longer than the main track (l_m = 470 mm)" in r for r in pv.descend.reasons)
    assert pv.reasons == [f"ascend: {r}" for r in pv.ascend.reasons] + [f"descend: {r}" for r in pv.descend.reasons]
    assert all(getattr(pv.descend, name) is None for name in DESCEND_LAW_VALUES)
    # flippers that reach only −30°: each direction refused for its own flipper, prefixed
    narrow = with_flippers(angle_min=DEG(-30))
    s30 = load_stairs("paper-30-200")
    pv = merged_preview(plan(narrow, s30, Direction.ASCEND), plan(narrow, s30, Direction.DESCEND))
    assert pv.reasons == ["ascend: " + pv.ascend.reasons[0], "descend: " + pv.descend.reasons[0]]
    assert pv.ascend.reasons[0].startswith("pitch-down ascend front flipper (eq. 10) needs -51.2°")
    assert pv.descend.reasons[0].startswith("descend-ready rear flipper (eq. 17) needs -36.0°")


def test_merged_preview_takes_the_ascend_plan_first():
    s30 = load_stairs("paper-30-200")
    with pytest.raises(ValueError):
        merged_preview(plan(KENAF, s30, Direction.DESCEND), plan(KENAF, s30, Direction.ASCEND))


# ---------------------------------------------------------------- phase → references


def test_phase_references_follow_the_laws():
    up = plan(KENAF, load_stairs("paper-30-200"), Direction.ASCEND)
    down = plan(KENAF, load_stairs("paper-30-200"), Direction.DESCEND)
    pitch = DEG(12)
    refs, _ = phase_refs.flipper_refs(Phase.PITCH_UP_ASCEND, up, pitch)
    assert rg.belt_angles(KENAF, refs.front, refs.rear, pitch) == pytest.approx((math.atan(1 / C.mu), C.delta))
    assert phase_refs.flipper_refs(Phase.NORMAL_CLIMBING_UP, up, pitch)[0] == (T.front, T.rear)
    assert phase_refs.flipper_refs(Phase.NORMAL_CLIMBING_DOWN, down, pitch)[0] == (T.front, T.rear)
    assert phase_refs.flipper_refs(Phase.PITCH_DOWN_ASCEND, up, pitch)[0] == (
        up.ascend.pitch_down_front, up.ascend.pitch_down_rear)
    ready, _ = phase_refs.flipper_refs(Phase.DESCEND_READY, down, DEG(-8))
    assert ready.rear == C.theta_de
    assert rg.belt_angles(KENAF, ready.front, ready.rear, DEG(-8)).front == pytest.approx(C.delta)
    refs, state = phase_refs.flipper_refs(Phase.PITCH_UP_DESCEND, down, 0.0, PIState(), 0.005)
    assert refs.front < 0 and state.integral > 0
    assert rg.belt_angles(KENAF, refs.front, refs.rear, 0.0).rear == pytest.approx(-DEG(30))
    same, _ = phase_refs.flipper_refs(Phase.PITCH_DOWN_DESCEND, down, pitch)
    assert same == phase_refs.pitch_up_ascend_refs(down, pitch)
    assert phase_refs.flipper_refs(Phase.IDLE, up, pitch) is None


def test_phase_guards_use_the_plan():
    up = plan(KENAF, load_stairs("paper-30-200"), Direction.ASCEND)
    down = plan(KENAF, load_stairs("paper-30-200"), Direction.DESCEND)
    assert phase_refs.pitch_up_ascend_complete(up, DEG(27.2))  # pitch reached θs − e_p → normal
    assert not phase_refs.pitch_down_ascend_due(up, up.ascend.switch_distance - 0.001)
    assert phase_refs.pitch_down_ascend_due(up, up.ascend.switch_distance)
    assert phase_refs.descend_ready_tilted(down, DEG(-5)) and not phase_refs.descend_ready_tilted(down, DEG(-2))
    assert phase_refs.descend_ready_complete(down, DEG(-1), was_tilted=True)
    assert phase_refs.pitch_up_descend_complete(down, DEG(28), down.descend.normal_entry_front + 0.01)
    assert not phase_refs.pitch_up_descend_complete(down, DEG(28), down.descend.normal_entry_front - 0.01)
    assert phase_refs.pitch_down_descend_due(down, down.descend.pitch_down_pitch - 0.001)
    assert phase_refs.climb_complete(up, DEG(1)) and not phase_refs.climb_complete(up, DEG(5))
    with pytest.raises(phase_refs.NotPlanned):
        phase_refs.pitch_down_ascend_due(down, 1.0)


def test_steered_track_speeds_turn_a_left_yawed_robot_right():
    up = plan(KENAF, load_stairs("paper-30-200"), Direction.ASCEND)
    roll = laws.roll_on_slope(DEG(5), up.incline)
    s = phase_refs.steered_track_speeds(up, roll, KENAF.tracks.max_speed)
    assert s.left > s.right and (s.left + s.right) / 2 == pytest.approx(C.ascend_speed)


# ---------------------------------------------------------------- stairpilot plan


def test_cli_feasible_plan_in_degrees_and_millimetres(capsys):
    assert main(["plan", "--robot", "kenaf", "--stairs", "paper-30-200"]) == 0
    out = capsys.readouterr().out
    assert "feasible." in out and "-51.2 °" in out and "mm" in out


def test_cli_refusal_exits_2_with_the_reasons(capsys):
    assert main(["plan", "--incline", "30", "--pitch", "500", "--steps", "4"]) == 2
    out = capsys.readouterr().out
    assert "REFUSED" in out and "L = 780 mm allows at most 390 mm" in out


def test_cli_json_is_the_preview(capsys):
    assert main(["plan", "--stairs", "paper-45-200", "--direction", "descend", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["feasible"] is True and data["incline_rad"] == pytest.approx(DEG(45)) and data["ascend"] is None
    assert data["descend"]["normal_entry_pitch_rad"] == pytest.approx(DEG(45 - 2.9))  # eq. (26): θs − e_p


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--incline", "steep", "--pitch", "200", "--steps", "4"], "--incline must be a number of degrees, got 'steep'"),
        (["--incline", "30", "--pitch", "inf", "--steps", "4"], "--pitch must be a finite number of millimetres"),
        (["--incline", "30", "--pitch", "200", "--steps", "four"], "--steps must be a whole number, got 'four'"),
        (["--incline", "30"], "missing: --pitch, --steps"),
        (["--stairs", "paper-30-200", "--pitch", "200"], "not both"),
        (["--stairs", "paper-30-200", "--direction", "up"], "--direction must be ascend or descend, got 'up'"),
        (["--stairs", "nope"], "no stair profile named 'nope'"),
        (["--incline", "30", "--pitch", "5", "--steps", "4"], "field 'pitch_mm' = 5.0 is not allowed"),
    ],
)
def test_cli_bad_input_is_one_clear_line(capsys, argv, message):
    assert main(["plan", *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err
