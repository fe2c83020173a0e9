"""The mock robot's physics against its geometric intent: belts drive at the commanded
speed, skid steering turns at (v_r − v_l)/tread, flippers are rate-limited servos, and an
open-loop climb of the paper's 30°/200 mm stairs behaves as the paper describes."""

from __future__ import annotations

import math

import pytest

from robot_agent.drivers.sim import Simulator
from robot_agent.drivers.sim import openloop as ol
from robot_agent.drivers.sim.stairs_body import stair_edges
from robot_agent.drivers.sim.world import World, outline_extent
from shared.messages import ActuatorCommand
from shared.profiles import load_robot, load_stairs
from shared.robot_geometry import centre_of_gravity

ROBOT = load_robot("kenaf")
STAIRS = load_stairs("paper-30-200")
IN_LINE = ol.in_line_angles(ROBOT)


def command(v_left: float, v_right: float, theta_f: float, theta_r: float) -> ActuatorCommand:
    return ActuatorCommand(
        seq=0,
        stamp_s=0.0,
        track_left_mps=v_left,
        track_right_mps=v_right,
        flipper_front_rad=theta_f,
        flipper_rear_rad=theta_r,
    )


def run_for(sim: Simulator, cmd: ActuatorCommand, seconds: float) -> None:
    for _ in range(round(seconds / sim.dt)):
        sim.step(cmd)


@pytest.mark.parametrize("speed", [0.05, -0.05, 0.3])
def test_flat_floor_drive_moves_the_robot_at_the_commanded_belt_speed(speed):
    sim = Simulator(ROBOT, STAIRS, seed=1, noise="default")
    sim.reset(gap_m=3.0, flipper_rad=IN_LINE)  # far from the stairs: 3 m of flat floor ahead
    cmd = command(speed, speed, *IN_LINE)
    run_for(sim, cmd, 1.0)  # past the belt acceleration ramp
    x0, t0 = sim.truth().x_m, sim.t
    run_for(sim, cmd, 4.0)
    measured = (sim.truth().x_m - x0) / (sim.t - t0)
    assert measured == pytest.approx(speed, rel=0.05)
    assert abs(sim.truth().pitch_rad) < math.radians(0.5)  # stays level on the floor


def test_belt_sign_and_speed_do_not_depend_on_the_fast_callback_path():
    """The raw cffi callback and pymunk's public pre_solve give the same conveyor physics."""
    ext = outline_extent(ROBOT, *IN_LINE)
    xs = []
    for fast in (True, False):
        w = World(ROBOT, STAIRS, (-3.0, 0.003 - ext.bottom), 0.0, IN_LINE, fast_callbacks=fast)
        dt = 1.0 / ROBOT.sim.physics_rate
        w.advance(300, dt)  # settle
        x0 = w.main.position.x
        w.conveyor.speed = 0.05
        w.advance(1800, dt)  # 3 s
        xs.append(w.main.position.x - x0)
        assert w.conveyor.fast is fast
    assert xs[0] > 0.0  # + belt speed drives forward (+x toward the stairs)
    assert xs[0] == pytest.approx(0.05 * 3.0, rel=0.05)
    assert xs[0] == pytest.approx(xs[1], abs=1e-9)


def test_skid_steering_turns_in_place_at_speed_difference_over_tread():
    sim = Simulator(ROBOT, STAIRS, seed=1, noise="none")
    sim.reset(gap_m=2.0, flipper_rad=IN_LINE)
    v = 0.05
    cmd = command(-v, v, *IN_LINE)
    run_for(sim, cmd, 0.5)  # ramp done (0.1 s)
    h0, x0, t0 = sim.truth().heading_rad, sim.truth().x_m, sim.t
    run_for(sim, cmd, 1.0)
    rate = (sim.truth().heading_rad - h0) / (sim.t - t0)
    assert rate == pytest.approx(2 * v / ROBOT.geometry.tread, rel=0.01)  # + = turning left
    assert sim.truth().x_m == pytest.approx(x0, abs=0.002)  # in place: no sagittal travel


def test_skid_disturbance_stays_within_its_stated_spread():
    rates = []
    for seed in range(8):
        sim = Simulator(ROBOT, STAIRS, seed=seed, noise="default")
        sim.reset(gap_m=2.0, flipper_rad=IN_LINE)
        run_for(sim, command(-0.05, 0.05, *IN_LINE), 1.0)
        rates.append(sim.truth().heading_rad)
    nominal = 2 * 0.05 / ROBOT.geometry.tread * 0.9  # 0.1 s ramp at 0.5 m/s²: 0.9 s at full rate
    spreads = [abs(r / nominal - 1.0) for r in rates]
    assert max(spreads) < 4 * ROBOT.sim.yaw_slip + 0.01
    assert len(set(rates)) > 1  # seeded, not constant


def test_robot_rests_on_its_tracks_on_the_floor():
    sim = Simulator(ROBOT, STAIRS, seed=0, noise="none")
    sim.reset(gap_m=1.0, flipper_rad=IN_LINE)
    truth = sim.truth()
    assert truth.z_m == pytest.approx(ROBOT.geometry.r_m, abs=0.001)  # axle line r_m above floor
    assert abs(truth.pitch_rad) < math.radians(0.2)
    assert truth.contacts and all(abs(z) < 0.001 for _x, z in truth.contacts)
    assert truth.region == "lower_floor" and truth.steps_passed == 0


def test_descend_placement_puts_the_rear_gap_before_the_top_edge():
    sim = Simulator(ROBOT, STAIRS, seed=0, noise="none")
    gap = 0.25
    sim.reset(placement="descend", gap_m=gap, flipper_rad=IN_LINE)
    truth = sim.truth()
    edge_x, edge_z = stair_edges(STAIRS)[-1]
    assert truth.region == "upper_floor" and truth.steps_passed == STAIRS.steps
    assert all(abs(z - edge_z) < 0.001 for _x, z in truth.contacts)
    # The rear flipper tip, in line, is the rearmost point: its pulley centre is l_r back.
    rear_tip_x = truth.x_m - ROBOT.geometry.l_m / 2 - ROBOT.geometry.l_r * math.cos(IN_LINE[1])
    assert rear_tip_x - ROBOT.geometry.r_r == pytest.approx(edge_x + gap, abs=0.002)
    assert truth.x_m > edge_x  # facing away from the flight, front toward the upper floor


def test_flipper_servo_is_rate_limited_and_reaches_its_target():
    sim = Simulator(ROBOT, STAIRS, seed=0, noise="none")
    sim.reset(gap_m=1.0)  # folded, 165.2°
    target = math.radians(10.0)
    angles = []
    for _ in range(round(4.0 / sim.dt)):
        sim.step(command(0.0, 0.0, target, target))
        angles.append(sim.truth().flipper_front_rad)
    rates = [abs(b - a) / sim.dt for a, b in zip(angles, angles[1:])]
    assert max(rates) <= ROBOT.flippers.max_rate * 1.05
    travel = ROBOT.controller.folded_start - target
    first_within = next(i for i, a in enumerate(angles) if abs(a - target) < math.radians(1.0))
    assert first_within * sim.dt >= travel / ROBOT.flippers.max_rate * 0.95
    assert angles[-1] == pytest.approx(target, abs=math.radians(0.3))
    assert sim.truth().flipper_rear_rad == pytest.approx(target, abs=math.radians(0.3))


def test_out_of_range_and_non_finite_commands_are_clamped_not_crashing():
    sim = Simulator(ROBOT, STAIRS, seed=0, noise="none")
    sim.reset(gap_m=3.0)
    run_for(sim, command(1e9, 1e9, 1e9, -1e9), 3.0)
    vmax = ROBOT.tracks.max_speed
    assert sim.truth().belt_speed_mps == pytest.approx(vmax, rel=1e-9)
    sim.step(command(math.nan, math.inf, math.nan, math.nan))  # stop; hold the flipper targets
    run_for(sim, command(math.nan, math.nan, math.nan, math.nan), 3.0)
    truth = sim.truth()
    assert truth.belt_speed_mps == 0.0
    assert truth.flipper_front_rad == pytest.approx(ROBOT.flippers.angle_max, abs=math.radians(1.0))
    assert truth.flipper_rear_rad == pytest.approx(ROBOT.flippers.angle_min, abs=math.radians(1.5))


def test_belt_speed_is_acceleration_limited():
    sim = Simulator(ROBOT, STAIRS, seed=0, noise="none")
    sim.reset(gap_m=3.0)
    sim.step(command(0.5, 0.5, 0.0, 0.0))
    first = sim.truth().belt_speed_mps
    assert 0.0 < first < 0.5 * 0.1  # a step command does not jump the belts to speed


@pytest.mark.parametrize("angles_deg", [(0.0, 0.0), (10.4, 10.4), (60.0, 20.0), (165.2, 165.2)])
def test_whole_robot_centre_of_gravity_matches_the_shared_geometry(angles_deg):
    theta_f, theta_r = (math.radians(a) for a in angles_deg)
    sim = Simulator(ROBOT, STAIRS, seed=0, noise="none")
    sim.reset(gap_m=1.0, flipper_rad=(theta_f, theta_r))
    truth = sim.truth()
    # Body frame CoG from shared/robot_geometry.py, placed at the true pose.
    bx, bz = centre_of_gravity(ROBOT, truth.flipper_front_rad, truth.flipper_rear_rad)
    c, s = math.cos(truth.pitch_rad), math.sin(truth.pitch_rad)
    assert truth.cog_x_m == pytest.approx(truth.x_m + c * bx - s * bz, abs=1e-9)
    assert truth.cog_z_m == pytest.approx(truth.z_m + s * bx + c * bz, abs=1e-9)
    # pymunk's own bodies agree up to the pivot joints' compliance under load (< 1 mm).
    px, pz = sim.world.cog_world()
    assert (truth.cog_x_m, truth.cog_z_m) == pytest.approx((px, pz), abs=1e-3)


# ------------------------------------------------------------ open-loop ascent, paper 30°/200 mm


@pytest.fixture(scope="module")
def ascent():
    sim = Simulator(ROBOT, STAIRS, seed=7, noise="default")
    sim.reset(placement="ascend")  # folded start, 0.3 m before the first riser
    return ol.drive(sim, ol.ascent_script(ROBOT, IN_LINE), 60.0, record_every=2)


def test_open_loop_ascent_holds_the_stair_inclination_on_the_flight(ascent):
    on_flight = [t for t in ascent.truths if t.region == "flight" and t.steps_passed >= 2]
    assert len(on_flight) > 100  # several seconds of normal climbing
    pitches = [t.pitch_rad for t in on_flight]
    assert min(pitches) > STAIRS.incline - math.radians(1.0)
    assert max(pitches) < STAIRS.incline + math.radians(1.0)


def test_open_loop_ascent_reaches_the_upper_floor_level(ascent):
    final = ascent.truths[-1]
    assert final.region == "upper_floor" and final.steps_passed == STAIRS.steps
    assert abs(final.pitch_rad) < math.radians(1.0)
    edge_z = stair_edges(STAIRS)[-1][1]
    assert final.z_m == pytest.approx(edge_z + ROBOT.geometry.r_m, abs=0.002)


def test_open_loop_ascent_without_shock_mitigation_slams_onto_the_upper_floor(ascent):
    shocks = [f for f in ascent.failures if f.mode == "excessive_shock"]
    assert shocks, "no excessive shock recorded when tipping onto the upper floor"
    # It happens as the CoG passes the top edge, not on the way up.
    t_over_edge = next(t.t_s for t in ascent.truths if t.region == "upper_floor")
    assert all(t_over_edge - 0.5 < f.t_s < t_over_edge + 3.0 for f in shocks)
    climbing = [t.accel_peak_g for t in ascent.truths if t.t_s < t_over_edge - 0.5]
    assert max(climbing) < ROBOT.failures.shock_limit / 9.80665 / 2  # a smooth climb until then
    assert {f.mode for f in ascent.failures} == {"excessive_shock"}  # no slip, fall or yaw error
