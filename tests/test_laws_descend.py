"""Climbing-down laws (18)–(29) against their geometric intent."""

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robot_agent.laws import common as laws
from robot_agent.laws import descend as laws_descend
from robot_agent.laws.plan import plan
from shared import robot_geometry as rg
from shared import stair_geometry as sg
from shared.messages import Direction
from shared.profiles import load_robot, load_stairs

KENAF = load_robot("kenaf")
G, C, FL = KENAF.geometry, KENAF.controller, KENAF.flippers
T = rg.taper_angles(KENAF)
DEG = math.radians


def bisect(f, lo, hi, iterations=45):
    flo = f(lo)
    assert (flo > 0) != (f(hi) > 0), "no sign change"
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        if (f(mid) > 0) == (flo > 0):
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def on_stair_line(stairs, s):
    return rg.pose_with_body_point_at((0.0, -G.r_m), sg.stair_line_point(stairs, s), stairs.incline)


def cog_over_top_edge(stairs, tf, tr):
    top_x = sg.top_edge(stairs)[0]
    s = bisect(lambda s: rg.body_to_world(on_stair_line(stairs, s), rg.centre_of_gravity(KENAF, tf, tr))[0] - top_x, 0, 10)
    return s, on_stair_line(stairs, s)


def front_lowest_above_floor(stairs, pose, tf):
    """Lowest point of the front pulleys (tip, axle) above the upper floor (m)."""
    tip = rg.tip_lowest_points(KENAF, tf, T.rear, pose).front[1]
    axle = rg.body_to_world(pose, (G.l_m / 2, 0.0))[1] - G.r_m
    return min(tip, axle) - sg.upper_floor_height(stairs)


# ---------------------------------------------------------------- (18)


def test_eq18_pushes_the_front_flipper_down_while_the_pitch_is_below_the_slope():
    state = laws_descend.PIState()
    refs = []
    for _tick in range(5):
        ref, state = laws_descend.pitch_up_descend_front_angle(state, 0.0, DEG(30), 0.01, C.k_p_descend, C.k_i_descend)
        refs.append(ref)
    assert all(r < 0 for r in refs) and refs == sorted(refs, reverse=True)  # down, and further down
    ref, _ = laws_descend.pitch_up_descend_front_angle(laws_descend.PIState(), DEG(35), DEG(30), 0.01, 1.5, 0.5)
    assert ref > 0  # past the slope: lift it, letting the nose down


def test_eq18_never_points_past_straight_down_and_does_not_wind_up():
    state = laws_descend.PIState()
    for _tick in range(500):  # a target it cannot reach: 5 s held at the limit
        ref, state = laws_descend.pitch_up_descend_front_angle(state, DEG(0), DEG(30), 0.01, 1.5, 0.5)
    assert ref == pytest.approx(-math.pi / 2)  # θf + θp = −90°: straight down in the world
    for tick in range(1, 50):  # overshoot: it must come off the limit at once
        ref, state = laws_descend.pitch_up_descend_front_angle(state, DEG(33), DEG(30), 0.01, 1.5, 0.5)
        if ref > -math.pi / 2 + 1e-6:
            break
    assert tick == 1


def test_eq18_closed_loop_on_the_top_edge_raises_the_pitch_to_the_slope():
    stairs = load_stairs("paper-30-200")
    d = plan(KENAF, stairs, Direction.DESCEND).descend
    _s, at_edge = cog_over_top_edge(stairs, d.normal_entry_front, T.rear)
    edge_body = rg.world_to_body(at_edge, sg.top_edge(stairs))  # the body pivots about the top edge

    def plant(tf):  # the pitch at which the front rests on the upper floor
        def gap(pitch):
            pose = rg.pose_with_body_point_at(edge_body, sg.top_edge(stairs), pitch)
            return front_lowest_above_floor(stairs, pose, tf)

        return bisect(gap, DEG(-5), DEG(80))

    # Here the pitch moves ~0.35 rad per rad of flipper, so the loop's time constant is
    # (1 + K_p g) / (K_I g): ~9 s with K_I = 0.5, ~1.5 s with the profile's K_I = 3.
    k_p, k_i = C.k_p_descend, C.k_i_descend
    assert (k_p, k_i) == (1.5, 3.0)
    dt, state = 0.01, laws_descend.PIState()
    tf = laws_descend.descend_ready_front_angle(0.0, T.front, C.delta)
    pitch = plant(tf)
    for _tick in range(1000):  # 10 s at 100 Hz
        ref, state = laws_descend.pitch_up_descend_front_angle(
            state, pitch, stairs.incline, dt, k_p, k_i, FL.angle_min, FL.angle_max
        )
        tf = laws.rate_limit(tf, ref, FL.max_rate, dt)  # an ideal rate-limited servo
        pitch = plant(tf)
    assert math.degrees(pitch) == pytest.approx(30.0, abs=0.1)
    # holding θs with the CoG over the edge takes exactly eq. (24)'s angle
    assert math.degrees(tf) == pytest.approx(math.degrees(d.normal_entry_front), abs=0.3)


# ---------------------------------------------------------------- (19)


@settings(max_examples=40, deadline=None, derandomize=True)
@given(st.floats(0.0, DEG(45)), st.floats(DEG(20), DEG(45)))
def test_eq19_lays_the_rear_belt_along_the_slope(pitch, theta_s):
    tr = laws_descend.pitch_up_descend_rear_angle(pitch, theta_s, T.rear)
    assert rg.belt_angles(KENAF, T.front, tr, pitch).rear == pytest.approx(-theta_s, abs=1e-9)


# ---------------------------------------------------------------- (21)–(26)


def test_eq21_22_24_front_tip_reaches_the_upper_floor_when_the_cog_is_over_the_edge():
    stairs = load_stairs("paper-30-200")
    d = plan(KENAF, stairs, Direction.DESCEND).descend
    _s, pose = cog_over_top_edge(stairs, d.normal_entry_front, T.rear)
    c = rg.cog_offsets(KENAF, d.normal_entry_front, T.rear)
    xy = laws_descend.front_axle_when_cog_over_edge(c.c_l, c.c_h, stairs.incline, G.r_m)
    axle = rg.body_to_world(pose, (G.l_m / 2, 0.0))
    top = sg.top_edge(stairs)
    assert axle[0] - top[0] == pytest.approx(xy.x, abs=1e-9)  # eq. (21)
    assert axle[1] - top[1] == pytest.approx(xy.y, abs=1e-9)  # eq. (22)
    tip = rg.tip_lowest_points(KENAF, d.normal_entry_front, T.rear, pose).front
    assert tip[1] == pytest.approx(top[1], abs=1e-9)  # eq. (24): the tip just on the floor


def test_eq25_flips_as_the_cog_passes_the_top_edge():
    stairs = load_stairs("paper-30-200")
    d = plan(KENAF, stairs, Direction.DESCEND).descend
    s_edge, _ = cog_over_top_edge(stairs, d.normal_entry_front, T.rear)
    for ds, past in ((0.03, False), (0.01, False), (-0.01, True), (-0.03, True)):  # backing down: s falls
        pose = on_stair_line(stairs, s_edge + ds)
        # the angle at which the PI's flipper would rest on the floor here, from the geometry
        tf = bisect(lambda tf: rg.tip_lowest_points(KENAF, tf, T.rear, pose).front[1] - top_floor(stairs), DEG(-110), 0)
        assert laws_descend.pitch_up_descend_done(tf, stairs.incline, d.normal_entry_front, stairs.incline, C.e_p) is past


def top_floor(stairs):
    return sg.upper_floor_height(stairs)


def test_eq25_is_not_applicable_when_the_flipper_cannot_reach_and_eq26_decides():
    stairs = load_stairs("paper-45-200")
    c = rg.cog_offsets(KENAF, T.front, T.rear)
    assert laws_descend.normal_descend_front_threshold(c.c_l, c.c_h, stairs.incline, G) is None
    _s, pose = cog_over_top_edge(stairs, T.front, T.rear)
    straight_down = -math.pi / 2 - stairs.incline
    assert rg.tip_lowest_points(KENAF, straight_down, T.rear, pose).front[1] > top_floor(stairs)
    assert laws_descend.pitch_up_descend_done(DEG(-80), DEG(43), None, DEG(45), C.e_p)
    assert not laws_descend.pitch_up_descend_done(DEG(-80), DEG(41), None, DEG(45), C.e_p)


# ---------------------------------------------------------------- (27)–(29)


def pose_on_edge1_and_rear_tip_on_floor(stairs, pitch):
    """Flippers in line, ground line through edge 1, rear tip pulley resting on the lower floor."""
    tip = rg.pulley_centres(KENAF, T.front, T.rear).rear_tip
    e1 = sg.edge(stairs, 1)
    s, c = math.sin(pitch), math.cos(pitch)
    z = G.r_r - s * tip[0] - c * tip[1]  # the tip centre r_r above the floor
    x = (-G.r_m + s * e1[0] - c * e1[1] + c * z) / s  # edge 1 on the ground line z_body = −r_m
    return rg.Pose(x, z, pitch)


def pitch_after_switch(stairs, pitch):
    """Raise the rear flipper by eq. (4) and let the body pivot back about edge 1 until its
    rear meets the lower floor; the pitch it lands at."""
    before = pose_on_edge1_and_rear_tip_on_floor(stairs, pitch)
    edge_body = rg.world_to_body(before, sg.edge(stairs, 1))
    assert -G.l_m / 2 < edge_body[0] < G.l_m / 2  # edge 1 is under the main track

    def rear_gap(p):
        pose = rg.pose_with_body_point_at(edge_body, sg.edge(stairs, 1), p)
        parts = rg.part_outlines(KENAF, T.front, laws.pitch_up_rear_angle(p, T.rear, C.delta), pose, 360)
        return min(q[1] for q in parts.main + parts.rear if q[0] < -0.01)

    return bisect(rear_gap, pitch, DEG(70))


@pytest.mark.parametrize("name", ["paper-30-200", "paper-30-300", "paper-45-200"])
def test_eq28_is_the_pitch_that_lands_the_track_exactly_on_the_slope(name):
    stairs = load_stairs(name)
    critical = laws_descend.critical_descend_pitch(stairs.pitch, stairs.incline, T.rear, G)
    assert math.degrees(pitch_after_switch(stairs, critical)) == pytest.approx(math.degrees(stairs.incline), abs=0.05)


@pytest.mark.parametrize("name", ["paper-30-200", "paper-45-200"])
def test_eq29_after_the_switch_the_pitch_cannot_exceed_the_slope(name):
    stairs = load_stairs(name)
    d = plan(KENAF, stairs, Direction.DESCEND).descend
    for pitch in (d.pitch_down_pitch - DEG(0.01), d.pitch_down_pitch - DEG(4)):
        assert laws_descend.pitch_down_descend_due(pitch, d.critical_pitch, C.e_p)
        assert pitch_after_switch(stairs, pitch) < stairs.incline
    too_early = d.critical_pitch + DEG(2)  # switching here would land the track steeper than θs
    assert not laws_descend.pitch_down_descend_due(too_early, d.critical_pitch, C.e_p)
    assert pitch_after_switch(stairs, too_early) > stairs.incline + DEG(0.5)


def test_eq27_is_where_the_corner_pulley_meets_the_stair_line():
    stairs = load_stairs("paper-30-200")
    z = laws.rear_foot_to_first_edge(stairs.pitch, stairs.incline, G.r_m)
    foot = sg.stair_line_point(stairs, stairs.pitch - z)  # z below edge 1 along the line
    n = (-math.sin(stairs.incline), math.cos(stairs.incline))
    centre = (foot[0] + G.r_m * n[0], foot[1] + G.r_m * n[1])
    assert centre[1] == pytest.approx(G.r_m)  # tangent to the lower floor as well


# ---------------------------------------------------------------- (25*), eq. (24) at the measured pitch


def pivoted_on_top_edge_with_the_cog_over_it(stairs, pitch, tf):
    """The body at ``pitch`` (rad), its ground line on the top edge, the CoG's vertical through the edge."""
    c = rg.cog_offsets(KENAF, tf, T.rear)
    d0 = c.c_l + c.c_h * math.tan(pitch) - G.l_m / 2  # eq. (11) at this pitch
    return rg.pose_with_body_point_at((-d0, -G.r_m), sg.top_edge(stairs), pitch)


@pytest.mark.parametrize("name,short", [("paper-30-200", 2.0), ("paper-45-200", 6.0)])
def test_eq25_star_is_the_front_angle_that_reaches_the_floor_when_the_cog_is_over_the_edge(name, short):
    # held `short` degrees below the slope (the PI not there yet, or the flipper too short at 45°)
    stairs = load_stairs(name)
    pitch = stairs.incline - DEG(short)
    c = rg.cog_offsets(KENAF, T.front, T.rear)
    tf = laws_descend.normal_descend_front_threshold_at_pitch(c.c_l, c.c_h, pitch, G)
    assert tf is not None
    pose = pivoted_on_top_edge_with_the_cog_over_it(stairs, pitch, tf)
    # the front tip just touches the upper floor there (the CoG moves ~1 mm with the flipper)
    assert rg.tip_lowest_points(KENAF, tf, T.rear, pose).front[1] == pytest.approx(top_floor(stairs), abs=0.003)
    # at the slope itself it is eq. (24) as printed
    at_slope = laws_descend.normal_descend_front_threshold_at_pitch(c.c_l, c.c_h, stairs.incline, G)
    assert at_slope == laws_descend.normal_descend_front_threshold(c.c_l, c.c_h, stairs.incline, G)


def test_eq25_star_does_not_fire_before_the_cog_passes_the_edge_where_the_printed_one_does():
    """35°/150 mm, the body pivoted on the top edge 1° below the slope: slide it back along the
    edge (the pivot at that pitch); the flipper angle that keeps its tip on the upper floor (from
    the geometry) passes θf*(θp) only once the CoG's vertical is past the edge, but passes the
    printed θf* (taken at θs) while the CoG is still 10 mm over the upper floor."""
    stairs = stairs_from_values_(35, 150)
    pitch = stairs.incline - DEG(1.0)
    c = rg.cog_offsets(KENAF, T.front, T.rear)
    printed = laws_descend.normal_descend_front_threshold(c.c_l, c.c_h, stairs.incline, G)
    at_pitch = laws_descend.normal_descend_front_threshold_at_pitch(c.c_l, c.c_h, pitch, G)
    d0 = c.c_l + c.c_h * math.tan(pitch) - G.l_m / 2
    for shift, past in ((0.01, False), (0.005, False), (-0.005, True), (-0.01, True)):  # + = edge further back
        pose = rg.pose_with_body_point_at((-d0 - shift, -G.r_m), sg.top_edge(stairs), pitch)
        tf = bisect(lambda tf: rg.tip_lowest_points(KENAF, tf, T.rear, pose).front[1] - top_floor(stairs),
                    DEG(-120), DEG(-20))
        cog_x = rg.body_to_world(pose, rg.centre_of_gravity(KENAF, tf, T.rear))[0]
        assert (cog_x < sg.top_edge(stairs)[0]) is past  # backing down: past = behind the edge
        assert (tf > at_pitch) is past
        assert tf > printed  # the printed threshold says "past" at every one of these positions


def stairs_from_values_(incline, pitch):
    from shared.profiles import stairs_from_values

    return stairs_from_values(incline, pitch, 4)


# ---------------------------------------------------------------- (S1) support hand-over rate


@settings(max_examples=40, deadline=None, derandomize=True)
@given(st.floats(DEG(-85), DEG(85)), st.floats(0.01, 0.2))
def test_s1_turning_a_flipper_on_its_tip_moves_the_pivot_no_faster_than_the_drive(phi, speed):
    # the tip rests on a floor; turn the flipper about it at the hand-over rate for one tick and
    # measure how fast its pivot (the body part on it) rises or sinks
    rate = laws_descend.support_handover_rate(-speed, G.l_f, phi, FL.max_rate)
    dt = 1e-4
    pivot_z = lambda a: -G.l_f * math.sin(a)  # pivot height over the tip centre, axis at a above horizontal
    vz = abs(pivot_z(phi + rate * dt) - pivot_z(phi)) / dt
    assert vz <= speed * 1.001
    if rate < FL.max_rate:  # not capped by the servo: exactly the drive speed
        assert vz == pytest.approx(speed, rel=1e-3)


def test_s1_is_the_servo_rate_near_vertical_and_slow_near_horizontal():
    v = C.descend_speed
    assert laws_descend.support_handover_rate(v, G.l_f, DEG(-90), FL.max_rate) == FL.max_rate
    flat = laws_descend.support_handover_rate(v, G.l_f, 0.0, FL.max_rate)
    assert math.degrees(flat) == pytest.approx(math.degrees(abs(v) / G.l_f), abs=1e-9)  # 18.5°/s for Kenaf
    assert flat < FL.max_rate / 3


# ---------------------------------------------------------------- (S2) pitch-rate-limited speed


def test_s2_slows_the_drive_in_proportion_when_the_pitch_falls_too_fast():
    v, limit = -0.05, 0.05 / G.l_m
    assert laws_descend.pitch_rate_limited_speed(v, -0.5 * limit, limit, 0.2) == v
    # quasi-static: the pitch rate scales with the speed, so the new speed brings it to the limit
    for rate in (-2 * limit, -3 * limit, 4 * limit):
        slowed = laws_descend.pitch_rate_limited_speed(v, rate, limit, 0.2)
        assert slowed / v * abs(rate) == pytest.approx(limit)
    assert laws_descend.pitch_rate_limited_speed(v, -50 * limit, limit, 0.2) == pytest.approx(0.2 * v)
