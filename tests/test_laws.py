"""Each control law against its geometric intent (docs/laws.md), built with the
geometry functions — not the formula typed in again."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robot_agent.laws import common as laws
from robot_agent.laws import ascend as laws_ascend
from robot_agent.laws import descend as laws_descend
from robot_agent.laws.plan import plan
from shared import robot_geometry as rg
from shared import stair_geometry as sg
from shared.messages import Direction
from shared.profiles import load_robot, load_stairs

KENAF = load_robot("kenaf")
G, C = KENAF.geometry, KENAF.controller
T = rg.taper_angles(KENAF)
DEG = math.radians
PAPER = ["paper-30-200", "paper-30-300", "paper-45-200"]


def bisect(f, lo, hi, iterations=45):
    """A root of f in [lo, hi], where f changes sign."""
    flo = f(lo)
    assert (flo > 0) != (f(hi) > 0), "no sign change"
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        if (f(mid) > 0) == (flo > 0):
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def on_stair_line(stairs, s, pitch=None):
    """Body with its ground line on the stair line, the foot below its origin at s (m) along it."""
    return rg.pose_with_body_point_at((0.0, -G.r_m), sg.stair_line_point(stairs, s), stairs.incline if pitch is None else pitch)


def cog_world(pose, tf, tr):
    return rg.body_to_world(pose, rg.centre_of_gravity(KENAF, tf, tr))


def pose_cog_over_top_edge(stairs, tf, tr):
    top_x = sg.top_edge(stairs)[0]
    s = bisect(lambda s: cog_world(on_stair_line(stairs, s), tf, tr)[0] - top_x, 0.0, 10.0)
    return on_stair_line(stairs, s)


# ---------------------------------------------------------------- (2), (3), (4), (5)


def test_eq2_is_the_friction_cone_tilted_by_the_belt_and_eq3_makes_it_infinite():
    for a_deg in (-20, 0, 10, 30):
        a = DEG(a_deg)
        phi = laws.grouser_equivalent_friction(a, 0.0, 0.0, C.mu)
        assert phi == pytest.approx(math.tan(a + math.atan(C.mu)))
    tf = laws.pitch_up_front_angle(DEG(12), C.mu, T.front)
    assert abs(laws.grouser_equivalent_friction(tf, DEG(12), T.front, C.mu)) > 1e12


@settings(max_examples=60, deadline=None, derandomize=True)
@given(st.floats(DEG(-10), DEG(60)))
def test_eq3_holds_the_front_belt_at_arctan_inverse_mu_for_any_pitch(pitch):
    tf = laws.pitch_up_front_angle(pitch, C.mu, T.front)
    belts = rg.belt_angles(KENAF, tf, T.rear, pitch)
    assert belts.front == pytest.approx(math.atan(1 / C.mu), abs=1e-9)  # 53.5° for μ = 0.74


@settings(max_examples=60, deadline=None, derandomize=True)
@given(st.floats(DEG(-10), DEG(60)))
def test_eq4_holds_the_rear_belt_delta_above_the_floor_for_any_pitch(pitch):
    tr = laws.pitch_up_rear_angle(pitch, T.rear, C.delta)
    assert rg.belt_angles(KENAF, T.front, tr, pitch).rear == pytest.approx(C.delta, abs=1e-9)
    # never dragging: the rear tip's lowest point is over a centimetre above the rear pulley's
    pose = rg.Pose(0.0, 0.0, pitch)
    rear_pulley_bottom = rg.body_to_world(pose, (-G.l_m / 2, 0.0))[1] - G.r_m
    assert rg.tip_lowest_points(KENAF, T.front, tr, pose).rear[1] - rear_pulley_bottom > 0.01


@settings(max_examples=30, deadline=None, derandomize=True)
@given(st.floats(DEG(-45), DEG(60)), st.floats(-1, 1), st.floats(-1, 1))
def test_eq5_puts_every_contact_on_one_line(pitch, x, z):
    refs = laws.normal_flipper_angles(T.front, T.rear)
    pose = rg.Pose(x, z, pitch)
    belts = rg.lower_belts(KENAF, refs.front, refs.rear, pose)
    ground = [rg.body_to_world(pose, (u, -G.r_m)) for u in (-1.0, 1.0)]
    for a, b in belts:
        for p in (a, b):  # every tangent point on the main track's ground line
            cross = (ground[1][0] - ground[0][0]) * (p[1] - ground[0][1]) - (ground[1][1] - ground[0][1]) * (p[0] - ground[0][0])
            assert abs(cross) < 1e-9


# ---------------------------------------------------------------- (6)–(8)


def roll_of_yawed_robot(phi, theta_s):
    """3-D: body on a slope rising along world +X, yawed ϕ (left +) about the slope normal.
    Roll = elevation of the body's left axis; returned with the body's pitch."""
    u = np.array([math.cos(theta_s), 0.0, math.sin(theta_s)])  # uphill fall line
    w = np.array([0.0, 1.0, 0.0])  # level, to the left facing uphill
    x_body = math.cos(phi) * u + math.sin(phi) * w  # yaw left turns x toward w
    y_body = -math.sin(phi) * u + math.cos(phi) * w
    return math.asin(y_body[2]), math.asin(x_body[2])


@settings(max_examples=60, deadline=None, derandomize=True)
@given(st.floats(DEG(-60), DEG(60)), st.floats(DEG(15), DEG(50)))
def test_eq8_recovers_the_heading_error_from_roll(phi, theta_s):
    roll, _pitch = roll_of_yawed_robot(phi, theta_s)
    assert laws.heading_error_from_roll(roll, theta_s) == pytest.approx(phi, abs=1e-9)
    assert laws.roll_on_slope(phi, theta_s) == pytest.approx(roll, abs=1e-12)


@pytest.mark.parametrize("speed", [0.05, -0.05])
def test_yawed_left_on_the_slope_turns_right_with_the_left_track_faster(speed):
    roll, _ = roll_of_yawed_robot(DEG(10), DEG(30))
    assert roll < 0  # yawed left on the slope: the left side is down
    phi = laws.heading_error_from_roll(roll, DEG(30))
    omega = laws.yaw_rate_command(phi, C.k_phi)
    assert phi > 0 and omega < 0
    left, right = laws.track_speeds(speed, omega, G.tread)
    assert left > right
    assert (left + right) / 2 == pytest.approx(speed)
    assert (right - left) / G.tread == pytest.approx(omega)


def test_heading_loop_brings_the_robot_back_onto_the_fall_line():
    phi, dt, theta_s = DEG(15), 0.005, DEG(30)
    for _tick in range(2000):  # 10 s of control at 200 Hz
        roll, _ = roll_of_yawed_robot(phi, theta_s)
        left, right = laws.track_speeds(0.05, laws.yaw_rate_command(laws.heading_error_from_roll(roll, theta_s), C.k_phi), G.tread)
        phi += (right - left) / G.tread * dt  # skid steer: yaw rate from the belt speed difference
    assert abs(phi) < DEG(0.01)


def test_yaw_rate_and_track_speeds_saturate():
    assert laws.yaw_rate_command(1.0, 10.0, max_yaw_rate=0.5) == -0.5
    s = laws.saturate_track_speeds(laws.TrackSpeeds(1.0, 0.5), 0.8)
    assert s == pytest.approx((0.8, 0.4))


def test_heading_error_stays_defined_when_noise_exceeds_the_slope():
    assert laws.heading_error_from_roll(DEG(31), DEG(30)) == pytest.approx(-math.pi / 2)


# ---------------------------------------------------------------- (9), (14), (20), (26), (29) guards


def test_eq9_switches_within_e_p_of_the_inclination():
    assert not laws.pitch_up_ascend_done(DEG(27), DEG(30), DEG(2.9))
    assert laws.pitch_up_ascend_done(DEG(27.2), DEG(30), DEG(2.9))


def test_eq20_needs_the_tilt_before_the_level_counts():
    pitches = [0.0, DEG(-1), DEG(-6), DEG(-11), DEG(-8), DEG(-2.5), DEG(0.5)]
    tilted, fired = False, []
    for tick, p in enumerate(pitches):
        tilted = tilted or laws_descend.descend_ready_tilted(p, C.e_p)
        if laws_descend.descend_ready_done(p, C.e_p, tilted):
            fired.append(tick)
    assert fired[0] == 5  # level again (−2.5° ≥ −2.9°) after the tilt, not at the level start
    assert not laws_descend.descend_ready_done(0.0, C.e_p, was_tilted=False)


def test_eq14_fires_at_the_switch_distance():
    assert not laws_ascend.pitch_down_ascend_due(0.49, 0.5)
    assert laws_ascend.pitch_down_ascend_due(0.5, 0.5)


# ---------------------------------------------------------------- pitch-down ascend (10)–(13)


def front_angle_for(stairs, h):
    """Eq. (10) with the CoG taken at the angle it sets (the CoG moves with the flipper)."""
    tf = T.front
    for _ in range(8):
        if tf is None:
            return None
        c = rg.cog_offsets(KENAF, tf, T.rear)
        tf = laws_ascend.pitch_down_ascend_front_angle(
            h, laws_ascend.edge_offset_behind_centre(c.c_l, c.c_h, stairs.incline, G.l_m), stairs.incline, G
        )
    return tf


@pytest.mark.parametrize(("name", "h"), [("paper-30-200", 0.0), ("paper-30-200", 0.03), ("paper-30-200", 0.05),
                                        ("paper-30-300", 0.08), ("paper-45-200", 0.06), ("paper-45-200", 0.08)])
def test_eq10_leaves_the_front_tip_h_above_the_upper_floor_when_the_cog_is_over_the_top_edge(name, h):
    stairs = load_stairs(name)
    tf = front_angle_for(stairs, h)
    pose = pose_cog_over_top_edge(stairs, tf, T.rear)
    tip = rg.tip_lowest_points(KENAF, tf, T.rear, pose).front
    assert tip[0] > sg.top_edge(stairs)[0]  # over the upper floor
    assert tip[1] - sg.upper_floor_height(stairs) == pytest.approx(h, abs=1e-6)


def test_eq10_has_no_answer_when_no_flipper_angle_reaches_that_low():
    stairs = load_stairs("paper-45-200")
    assert front_angle_for(stairs, 0.0) is None
    # geometry: pointing straight down, the tip still stays above h = 0
    pose = pose_cog_over_top_edge(stairs, T.front, T.rear)
    straight_down = -math.pi / 2 - stairs.incline
    assert rg.tip_lowest_points(KENAF, straight_down, T.rear, pose).front[1] > sg.upper_floor_height(stairs)


def test_eq10_as_printed_misses_h_by_centimetres():
    stairs, h = load_stairs("paper-30-200"), 0.05
    c = rg.cog_offsets(KENAF, T.front, T.rear)
    d0 = laws_ascend.edge_offset_behind_centre(c.c_l, c.c_h, stairs.incline, G.l_m)
    tf = laws_ascend.pitch_down_ascend_front_angle_as_printed(h, d0, stairs.incline, G)
    pose = pose_cog_over_top_edge(stairs, tf, T.rear)
    height = rg.tip_lowest_points(KENAF, tf, T.rear, pose).front[1] - sg.upper_floor_height(stairs)
    assert height - h > 0.05  # the printed sign leaves a free fall over twice h


def test_eq11_puts_the_top_edge_under_the_cog_on_the_ground_line():
    stairs = load_stairs("paper-30-200")
    pose = pose_cog_over_top_edge(stairs, T.front, T.rear)
    edge_in_body = rg.world_to_body(pose, sg.top_edge(stairs))
    c = rg.cog_offsets(KENAF, T.front, T.rear)
    d0 = laws_ascend.edge_offset_behind_centre(c.c_l, c.c_h, stairs.incline, G.l_m)
    assert edge_in_body == pytest.approx((-d0, -G.r_m), abs=1e-9)


def fall_pitch_by_geometry(stairs, tf, tr, d0):
    """Tip the body forward about the top edge until its outline meets the upper floor."""
    top = sg.top_edge(stairs)

    def front_gap(pitch):
        pose = rg.pose_with_body_point_at((-d0, -G.r_m), top, pitch)
        parts = rg.part_outlines(KENAF, tf, tr, pose, 360)
        return min(p[1] for p in parts.main + parts.front if p[0] > top[0] + 0.02) - top[1]

    return bisect(front_gap, -0.5, stairs.incline)


def rear_flipper_gap(stairs, pose, tr):
    poly = rg.part_outlines(KENAF, 0.0, tr, pose, 360).rear
    # outline points inside the steps, or a nosing inside the outline
    return min(min(sg.signed_clearance(stairs, p) for p in poly), gap_to_edges(poly, sg.edges(stairs)))


@pytest.mark.parametrize("name", PAPER)
def test_eq12_13_rear_flipper_just_touches_the_flight_after_the_forward_fall(name):
    stairs = load_stairs(name)
    a = plan(KENAF, stairs, Direction.ASCEND).ascend
    fall = fall_pitch_by_geometry(stairs, a.pitch_down_front, a.pitch_down_rear, a.edge_offset)
    assert math.degrees(fall) == pytest.approx(math.degrees(a.fall_pitch), abs=0.05)  # eq. (13)
    pose = rg.pose_with_body_point_at((-a.edge_offset, -G.r_m), sg.top_edge(stairs), a.fall_pitch)
    assert rear_flipper_gap(stairs, pose, a.pitch_down_rear) == pytest.approx(0.0, abs=3e-4)
    assert rear_flipper_gap(stairs, pose, a.pitch_down_rear + DEG(3)) > 1e-3  # lifted: a gap
    assert rear_flipper_gap(stairs, pose, a.pitch_down_rear - DEG(3)) < -1e-3  # lowered: pressing
    assert a.pitch_down_rear < T.rear  # "controlled downward slightly"


def test_eq12_as_printed_drives_the_rear_flipper_into_the_tread_at_200_mm():
    stairs = load_stairs("paper-30-200")
    a = plan(KENAF, stairs, Direction.ASCEND).ascend
    printed = laws_ascend.pitch_down_ascend_rear_angle_as_printed(
        a.edge_offset, a.fall_pitch, stairs.incline, stairs.pitch, T.rear, G
    )
    pose = rg.pose_with_body_point_at((-a.edge_offset, -G.r_m), sg.top_edge(stairs), a.fall_pitch)
    assert rear_flipper_gap(stairs, pose, printed) < -0.04  # 5.5 cm into the flight


# ---------------------------------------------------------------- normal → pitch-down ascend (14)–(15)


def pose_starting_normal_climb(stairs):
    """Pitch θs, ground line on the stair line, rear main pulley resting on the lower floor."""
    rear = rg.pulley_centres(KENAF, 0, 0).rear_axle
    s = bisect(lambda s: rg.body_to_world(on_stair_line(stairs, s), rear)[1] - G.r_m, -1.0, 1.0)
    return s, on_stair_line(stairs, s)


@pytest.mark.parametrize("name", PAPER)
def test_eq14_15_switch_distance_puts_the_cog_the_lead_before_the_top_edge(name):
    stairs = load_stairs(name)
    a = plan(KENAF, stairs, Direction.ASCEND).ascend
    s0, start = pose_starting_normal_climb(stairs)
    assert sg.disc_clearance(stairs, sg.Disc(rg.body_to_world(start, (-G.l_m / 2, 0)), G.r_m)) == pytest.approx(0, abs=1e-9)
    top_x = sg.top_edge(stairs)[0]
    at_d_star = on_stair_line(stairs, s0 + a.cog_over_edge_travel)
    assert cog_world(at_d_star, T.front, T.rear)[0] == pytest.approx(top_x, abs=1e-9)
    # eq. (9) fires normal_entry_offset before the stair line is reached; from there on:
    at_switch = on_stair_line(stairs, s0 + a.switch_distance - a.normal_entry_offset)
    cog_x = cog_world(at_switch, T.front, T.rear)[0]
    assert cog_x == pytest.approx(top_x - a.switch_lead * math.cos(stairs.incline), abs=1e-9)
    # the lead's intent: the pitch-down front tip is then level with the upper floor, not below it
    tip = rg.tip_lowest_points(KENAF, a.pitch_down_front, T.rear, at_switch).front
    assert tip[1] - sg.upper_floor_height(stairs) == pytest.approx(0.0, abs=2e-3)


def test_eq15_as_printed_is_the_minus_22_cm_of_geometry_md():
    stairs = load_stairs("paper-30-200")
    c = rg.cog_offsets(KENAF, T.front, T.rear)
    printed = laws_ascend.cog_over_top_edge_travel_as_printed(c.c_l, c.c_h, stairs.incline, 0.2, 1, G)
    assert printed == pytest.approx(-0.22, abs=0.01)


def gap_to_edges(poly, edges):
    """Least signed distance (m) from the stair edges to a convex outline (negative inside)."""
    best = math.inf
    for e in edges:
        d = min(sg._distance_to_segment(e, poly[i], poly[(i + 1) % len(poly)]) for i in range(len(poly)))
        inside = all(
            (poly[(i + 1) % len(poly)][0] - poly[i][0]) * (e[1] - poly[i][1])
            - (poly[(i + 1) % len(poly)][1] - poly[i][1]) * (e[0] - poly[i][0]) >= 0
            for i in range(len(poly))
        )
        best = min(best, -d if inside else d)
    return best


@pytest.mark.parametrize("name", PAPER)
def test_entry_offset_is_the_roll_left_when_eq9_fires(name):
    stairs = load_stairs(name)
    a = plan(KENAF, stairs, Direction.ASCEND).ascend
    pitch = stairs.incline - C.e_p
    refs = (laws.pitch_up_front_angle(pitch, C.mu, T.front), laws.pitch_up_rear_angle(pitch, T.rear, C.delta))

    def gap(axle_x):  # rear pulley on the floor at axle_x, body at θs − e_p: gap to the edges
        pose = rg.pose_with_body_point_at((-G.l_m / 2, 0.0), (axle_x, G.r_m), pitch)
        return gap_to_edges(rg.outline_world(KENAF, *refs, pose, 360), sg.edges(stairs))

    x_entry = bisect(gap, -1.5, 0.0)
    _s0, start = pose_starting_normal_climb(stairs)
    x_line = rg.body_to_world(start, (-G.l_m / 2, 0.0))[0]
    assert x_line - x_entry == pytest.approx(a.normal_entry_offset, abs=5e-4)


# ---------------------------------------------------------------- descend-ready (16), (17)


@settings(max_examples=40, deadline=None, derandomize=True)
@given(st.floats(DEG(-20), DEG(5)))
def test_eq16_holds_the_front_belt_delta_above_the_upper_floor(pitch):
    tf = laws_descend.descend_ready_front_angle(pitch, T.front, C.delta)
    assert rg.belt_angles(KENAF, tf, T.rear, pitch).front == pytest.approx(C.delta, abs=1e-9)


def test_descend_ready_tilt_rests_on_front_pulley_and_rear_tip():
    tilt = laws_descend.descend_ready_pitch(KENAF, C.theta_de)
    tf = laws_descend.descend_ready_front_angle(tilt, T.front, C.delta)
    lowest = min(p[1] for p in rg.outline_world(KENAF, tf, C.theta_de, rg.Pose(0.0, 0.0, tilt), 720))
    pose = rg.Pose(0.0, -lowest, tilt)  # resting on a level floor at z = 0
    pts = rg.outline_world(KENAF, tf, C.theta_de, pose, 360)
    low = [p for p in pts if p[1] < 2e-5]
    xs = sorted(p[0] for p in low)
    front_axle = rg.body_to_world(pose, (G.l_m / 2, 0))[0]
    rear_tip = rg.body_to_world(pose, rg.pulley_centres(KENAF, tf, C.theta_de).rear_tip)[0]
    assert xs[0] == pytest.approx(rear_tip, abs=2e-3) and xs[-1] == pytest.approx(front_axle, abs=2e-3)
    assert math.degrees(tilt) < -C.e_p  # beyond the detection error, as §5.4 asks
    cog_x = cog_world(pose, tf, C.theta_de)[0]
    assert xs[0] < cog_x < xs[-1]  # statically stable on the two contacts


# ---------------------------------------------------------------- reference limits


def test_clamp_and_rate_limit_flipper_references():
    fl = KENAF.flippers
    assert laws.clamp_flipper(DEG(-170), fl) == fl.angle_min
    assert laws.clamp_flipper(DEG(10), fl) == DEG(10)
    prev = laws.FlipperRefs(0.0, 0.0)
    out = laws.limit_flipper_refs(prev, laws.FlipperRefs(DEG(-170), DEG(5)), fl, dt=0.005)
    assert out.front == pytest.approx(-fl.max_rate * 0.005)  # rate-limited toward the clamped target
    assert out.rear == pytest.approx(min(DEG(5), fl.max_rate * 0.005))
    ref = prev
    for _tick in range(1000):
        ref = laws.limit_flipper_refs(ref, laws.FlipperRefs(DEG(-170), DEG(5)), fl, dt=0.005)
    assert ref == pytest.approx((fl.angle_min, DEG(5)))
