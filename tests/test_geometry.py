"""Robot and stair geometry: frames, outline, belts, centre of gravity, stair profile."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from shared import robot_geometry as rg
from shared import stair_geometry as sg
from shared.profiles import load_robot, load_stairs, stairs_from_values

KENAF = load_robot("kenaf")
G = KENAF.geometry
DEG = math.radians
angles = st.floats(min_value=-math.pi, max_value=math.pi, allow_nan=False)
small = st.floats(min_value=-2.0, max_value=2.0, allow_nan=False)


# ---------------------------------------------------------------- taper angles (eq. 1)


def test_exact_taper_puts_both_lower_belts_on_the_ground_line():
    t = rg.taper_angles(KENAF)
    belts = rg.lower_belts(KENAF, t.front, t.rear)
    for a, b in belts:
        assert a[1] == pytest.approx(-G.r_m, abs=1e-12)
        assert b[1] == pytest.approx(-G.r_m, abs=1e-12)


def test_printed_taper_is_a_fifth_of_a_degree_short_and_lifts_the_tip():
    exact, printed = rg.taper_angles(KENAF), rg.taper_angles_printed(KENAF)
    # Kenaf: arcsin(28/155) = 10.41°, arctan(28/155) = 10.24°
    assert math.degrees(exact.front) == pytest.approx(10.407, abs=1e-3)
    assert math.degrees(printed.front) == pytest.approx(10.240, abs=1e-3)
    belts = rg.lower_belts(KENAF, printed.front, printed.rear)
    tip_end = belts.front[1][1]
    assert tip_end < -G.r_m - 0.0004  # the printed angle dips the belt below the line


# ---------------------------------------------------------------- tangents and outline


@settings(max_examples=200, deadline=None, derandomize=True)
@given(small, small, st.floats(0.01, 0.3), small, small, st.floats(0.01, 0.3), st.booleans())
def test_external_tangent_touches_both_circles(ax, az, ra, bx, bz, rb, right):
    if math.hypot(bx - ax, bz - az) <= abs(ra - rb) + 1e-3:
        return  # one circle inside the other: no outer tangent
    a, b = rg.Circle((ax, az), ra), rg.Circle((bx, bz), rb)
    pa, pb = rg.external_tangent(a, b, right)
    assert math.dist(pa, a.centre) == pytest.approx(ra, abs=1e-9)
    assert math.dist(pb, b.centre) == pytest.approx(rb, abs=1e-9)
    d = (pb[0] - pa[0], pb[1] - pa[1])
    # tangent: the line is perpendicular to both radii at the touch points
    for p, c in ((pa, a.centre), (pb, b.centre)):
        radius = (p[0] - c[0], p[1] - c[1])
        assert abs(d[0] * radius[0] + d[1] * radius[1]) <= 1e-9 * max(1.0, math.hypot(*d))
    # the chosen side: both radii point to the right (or left) of a -> b
    cross = (b.centre[0] - a.centre[0]) * (pa[1] - a.centre[1]) - (b.centre[1] - a.centre[1]) * (pa[0] - a.centre[0])
    assert (cross < 0) == right


def _inside_convex(poly, p, tol=1e-9):
    n = len(poly)
    for i in range(n):
        a, b = poly[i], poly[(i + 1) % n]
        if (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]) < -tol:
            return False
    return True


@settings(max_examples=50, deadline=None, derandomize=True)
@given(st.floats(DEG(-120), DEG(170)), st.floats(DEG(-120), DEG(170)))
def test_outline_is_convex_and_holds_every_pulley_centre_and_the_cog(tf, tr):
    poly = rg.outline(KENAF, tf, tr)
    assert _inside_convex(poly, poly[0])  # counter-clockwise: every vertex left of or on each edge
    for circle in rg.pulley_circles(KENAF, tf, tr):
        assert _inside_convex(poly, circle.centre)
    assert _inside_convex(poly, rg.centre_of_gravity(KENAF, tf, tr))


def test_outline_in_line_spans_the_whole_flat_length():
    t = rg.taper_angles(KENAF)
    poly = rg.outline(KENAF, t.front, t.rear, points_per_circle=360)
    xs, zs = [p[0] for p in poly], [p[1] for p in poly]
    assert min(zs) == pytest.approx(-G.r_m, abs=1e-9)
    front_end = G.l_m / 2 + G.l_f * math.cos(t.front) + G.r_f
    assert max(xs) == pytest.approx(front_end, abs=1e-4)


# ---------------------------------------------------------------- frames


@settings(max_examples=100, deadline=None, derandomize=True)
@given(small, small, angles, small, small)
def test_body_world_round_trip_and_rigidity(x, z, pitch, px, pz):
    pose = rg.Pose(x, z, pitch)
    w = rg.body_to_world(pose, (px, pz))
    back = rg.world_to_body(pose, w)
    assert back == pytest.approx((px, pz), abs=1e-9)
    assert math.dist(w, (x, z)) == pytest.approx(math.hypot(px, pz), abs=1e-9)


def test_nose_up_pitch_raises_the_front_axle():
    front = rg.pulley_centres(KENAF, 0, 0).front_axle
    assert rg.body_to_world(rg.Pose(0, 0, DEG(30)), front)[1] == pytest.approx(G.l_m / 2 * 0.5)


def test_pose_with_body_point_at_places_that_point():
    pose = rg.pose_with_body_point_at((0.1, -0.05), (1.0, 2.0), DEG(20))
    assert rg.body_to_world(pose, (0.1, -0.05)) == pytest.approx((1.0, 2.0))


def test_tip_lowest_points_in_line_are_on_the_ground_line_at_any_pitch():
    t = rg.taper_angles(KENAF)
    for pitch in (0.0, DEG(30)):
        pose = rg.Pose(0, 0, pitch)
        low = rg.tip_lowest_points(KENAF, t.front, t.rear, pose)
        if pitch == 0.0:
            assert low.front[1] == pytest.approx(-G.r_m) and low.rear[1] == pytest.approx(-G.r_m)
        # a lowest point is r below its pulley centre, whatever the pitch
        tips = rg.pulley_centres(KENAF, t.front, t.rear)
        assert low.front[1] == pytest.approx(rg.body_to_world(pose, tips.front_tip)[1] - G.r_f)


@settings(max_examples=50, deadline=None, derandomize=True)
@given(st.floats(DEG(-100), DEG(160)), st.floats(DEG(-100), DEG(160)), st.floats(DEG(-60), DEG(60)))
def test_belt_angles_turn_with_the_body(tf, tr, pitch):
    level = rg.belt_angles(KENAF, tf, tr, 0.0)
    pitched = rg.belt_angles(KENAF, tf, tr, pitch)
    # nose-up pitch raises the front belt and lowers the rear one (going away from the body);
    # angles compared modulo a turn: a folded flipper's belt points back over the body
    def wrapped(a):
        return (a + math.pi) % (2 * math.pi) - math.pi

    assert wrapped(pitched.front - level.front - pitch) == pytest.approx(0.0, abs=1e-9)
    assert wrapped(pitched.rear - level.rear + pitch) == pytest.approx(0.0, abs=1e-9)


# ---------------------------------------------------------------- L ≥ 2p


def test_longest_pitch_is_half_the_flat_length():
    # Table 1: L = 155 + 470 + 155 = 780 mm, so L ≥ 2p allows p up to 390 mm
    assert rg.longest_pitch(KENAF) == pytest.approx(0.390, abs=1e-12)


# ---------------------------------------------------------------- centre of gravity


def test_cog_offsets_with_flippers_straight_match_table_1_by_hand():
    # Table 1 by hand, flippers at 0: front part at (235+15, 15) mm, rear part at (-235+10, 16) mm,
    # body at (0, 45) mm; masses 2.1, 22.8, 1.6 kg (total 26.5 kg).
    x = (2.1 * 250 + 1.6 * -225) / 26.5
    z = (2.1 * 15 + 22.8 * 45 + 1.6 * 16) / 26.5
    c = rg.cog_offsets(KENAF, 0.0, 0.0)
    assert c.c_l * 1000 == pytest.approx(235 - x, abs=1e-6)
    assert c.c_h * 1000 == pytest.approx(z + 56, abs=1e-6)


def test_cog_stays_over_the_main_track_for_any_flipper_angles():
    # The paper's §2.1 assumption about the robot; true of Kenaf's Table 1
    for tf in range(-120, 171, 10):
        for tr in range(-120, 171, 10):
            c = rg.cog_offsets(KENAF, DEG(tf), DEG(tr))
            assert 0 < c.c_l < G.l_m and c.c_h > 0


# ---------------------------------------------------------------- stairs


@pytest.mark.parametrize("name", ["paper-30-200", "paper-30-300", "paper-45-200"])
def test_edges_lie_one_pitch_apart_on_a_line_at_the_inclination(name):
    s = load_stairs(name)
    e = sg.edges(s)
    assert len(e) == s.steps and e[0] == pytest.approx((0.0, sg.riser_height(s)))
    for a, b in zip(e, e[1:]):
        assert math.dist(a, b) == pytest.approx(s.pitch)
        assert math.atan2(b[1] - a[1], b[0] - a[0]) == pytest.approx(s.incline)
    assert sg.top_edge(s) == e[-1]
    assert sg.top_edge(s)[1] == pytest.approx(sg.upper_floor_height(s))
    for k in range(s.steps + 1):
        assert sg.stair_line_point(s, k * s.pitch) == pytest.approx(sg.edge(s, k))


def test_tread_and_riser():
    s = load_stairs("paper-30-200")
    assert sg.tread_depth(s) == pytest.approx(0.2 * math.sqrt(3) / 2)
    assert sg.riser_height(s) == pytest.approx(0.1)


def test_vertical_profile_is_one_staircase_of_level_and_plumb_segments():
    s = load_stairs("paper-30-200")
    (chain,) = sg.profile(s, 1.0, 1.0)
    assert chain[0] == (-1.0, 0.0) and chain[-1][1] == pytest.approx(sg.upper_floor_height(s))
    for a, b in zip(chain, chain[1:]):
        assert a[0] == pytest.approx(b[0]) or a[1] == pytest.approx(b[1])  # plumb or level
        assert b[0] >= a[0] - 1e-12 and b[1] >= a[1] - 1e-12  # never goes back or down
    for e in sg.edges(s):
        assert any(p == pytest.approx(e) for p in chain)


def test_open_profile_has_floors_and_one_plate_per_tread():
    s = stairs_from_values(30, 200, 4, riser="open")
    chains = sg.profile(s, 1.0, 1.0)
    assert len(chains) == 1 + (s.steps - 1) + 1
    for chain in chains:
        assert all(p[1] == pytest.approx(chain[0][1]) for p in chain)  # all level


def test_ground_height_under_floors_treads_and_nosings():
    s = load_stairs("paper-30-200")
    t, r = sg.tread_depth(s), sg.riser_height(s)
    assert sg.ground_height(s, -0.5) == 0.0
    assert sg.ground_height(s, 0.5 * t) == pytest.approx(r)
    assert sg.ground_height(s, 2.5 * t) == pytest.approx(3 * r)
    assert sg.ground_height(s, t) == pytest.approx(2 * r)  # at the riser: the nosing's side
    assert sg.ground_height(s, 50.0) == pytest.approx(sg.upper_floor_height(s))


def test_ground_heights_of_an_array_are_the_scalar_heights():
    s = load_stairs("paper-30-200")
    t = sg.tread_depth(s)
    risers = [k * t for k in range(-1, s.steps + 2)]  # exactly at each riser: the nosing's side
    xs = np.array([-0.5, 0.0, 0.5 * t, 2.5 * t, 50.0, *risers, *np.linspace(-0.3, 2.0, 501)])
    heights = sg.ground_heights(s, xs)
    assert heights.tolist() == [sg.ground_height(s, float(x)) for x in xs]
    assert heights[0] == 0.0 and heights[3] == pytest.approx(3 * sg.riser_height(s))


def test_signed_clearance_is_negative_inside_the_steps():
    s = load_stairs("paper-30-200")
    assert sg.signed_clearance(s, (0.05, 0.15)) == pytest.approx(0.05)  # 5 cm over tread 1
    assert sg.signed_clearance(s, (0.05, 0.08)) < 0  # inside riser 1's step


@settings(max_examples=30, deadline=None, derandomize=True)
@given(st.floats(-0.5, 1.2), st.floats(-0.1, 0.6), st.floats(DEG(-90), DEG(90)))
def test_tapered_clearance_agrees_with_the_sampled_outline(x, z, angle):
    # a flipper-like hull: r_m pulley at (x, z), r_f pulley l_f away
    s = load_stairs("paper-30-200")
    a = sg.Disc((x, z), G.r_m)
    b = sg.Disc((x + G.l_f * math.cos(angle), z + G.l_f * math.sin(angle)), G.r_f)
    gap = sg.tapered_clearance(s, a, b)
    hull = rg.hull_of_circles([rg.Circle(*a), rg.Circle(*b)], points_per_circle=720)
    if gap > 0:
        # outside: the nearest pair of outline and profile segments (no crossing: ends decide)
        segs = list(sg._segments(s))
        nearest = min(
            min(sg._distance_to_segment(p, *seg) for p in (hull[i], hull[i - 1]) for seg in segs)
            for i in range(len(hull))
        )
        nearest = min(nearest, min(sg._distance_to_segment(q, hull[i], hull[i - 1]) for q in sg.edges(s) for i in range(len(hull))))
        assert nearest == pytest.approx(gap, abs=1e-4)
    else:
        # overlapping: some outline point is inside the solid, or an edge point inside the hull
        inside = any(sg.signed_clearance(s, p) < 1e-4 for p in hull) or any(
            _inside_convex(hull, e) for e in sg.edges(s)
        )
        assert inside
