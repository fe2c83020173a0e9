"""Rerun logging of the simulated world: the pure geometry (the outlines as the viewer composes the
logged transforms), the sink choice, and a recording made by `stairpilot sim --rerun save=FILE` read back."""

from __future__ import annotations

import math
import socket
import time

import msgspec
import numpy as np
import pytest

from shared.rerun_target import DEFAULT_VIEWER_URL, RerunTarget, parse_rerun, web_viewer_url
from robot_agent.drivers.sim.truth import Truth
from robot_agent.drivers.sim.rerun_log import contact_points, robot_strips, sagittal_pitch
from shared.rerun_log import Placement, open_recording, part_strips, stairs_strips
from shared.errors import UserError
from shared.proc import stairpilot_argv
from shared.profiles import load_robot, load_stairs
from shared.robot_geometry import Pose, body_to_world, pulley_centres

KENAF = load_robot("kenaf")
STAIRS = load_stairs("paper-30-200")


def truth(**kw) -> Truth:
    base = dict(t_s=0.0, x_m=0.0, z_m=KENAF.geometry.r_m, pitch_rad=0.0, roll_rad=0.0, heading_rad=0.0,
                lateral_m=0.0, wall_contact=False, cog_x_m=0.0, cog_z_m=0.1, flipper_front_rad=0.0,
                flipper_rear_rad=0.0, belt_speed_mps=0.0, contacts=[], travel_m=0.0, belt_travel_m=0.0,
                slip_ratio=0.0, free_fall_m=0.0, accel_filtered_g=0.0, accel_peak_g=0.0, steps_passed=0,
                region="lower_floor")
    return Truth(**{**base, **kw})


# ---------------------------------------------------------------- geometry


def test_the_sagittal_pitch_is_recovered_from_the_elevation_pitch_and_heading():
    for theta_p, phi in ((30.0, 0.0), (30.0, 10.0), (45.0, -15.0), (-20.0, 5.0)):
        elevation = math.asin(math.sin(math.radians(theta_p)) * math.cos(math.radians(phi)))
        t = truth(pitch_rad=elevation, heading_rad=math.radians(phi))
        assert math.degrees(sagittal_pitch(t)) == pytest.approx(theta_p, abs=1e-9)


def test_a_level_robot_with_flippers_out_spans_the_table_1_length_at_the_right_height():
    g = KENAF.geometry
    strips = robot_strips(KENAF, truth(lateral_m=0.05))
    assert strips.shape[0] == 6 and strips.shape[2] == 3  # 3 parts × 2 track sides
    xs, zs = strips[:, :, 0], strips[:, :, 2]
    # flat out, the tips' pulley rims are the ends: l_m/2 + l_f + r_f ahead, l_m/2 + l_r + r_r behind
    # (12 rim samples per pulley: inscribed, at most r (1 − cos 15°) = 2.9 mm inside)
    assert xs.max() == pytest.approx(g.l_m / 2 + g.l_f + g.r_f, abs=0.003)
    assert xs.min() == pytest.approx(-(g.l_m / 2 + g.l_r + g.r_r), abs=0.003)
    # the origin r_m above z = 0; straight out, the larger tip pulleys (r_f) reach r_f − r_m lower
    assert zs.min() == pytest.approx(g.r_m - g.r_f, abs=0.003)
    main = strips[:2, :, 2]
    assert main.min() == pytest.approx(0.0, abs=0.003)  # the main track's ground line on z = 0
    ys = sorted(set(np.round(strips[:, :, 1].ravel(), 9)))
    assert ys == pytest.approx([0.05 - g.tread / 2, 0.05 + g.tread / 2])
    assert np.allclose(strips[:, 0], strips[:, -1])  # closed outlines


def test_a_pitched_robot_is_drawn_rotated_nose_up_about_its_origin():
    g, pitch = KENAF.geometry, math.radians(30)
    strips = robot_strips(KENAF, truth(x_m=1.0, z_m=0.5, pitch_rad=pitch))
    main = strips[0]  # the main track: hull of the two axle pulleys
    # its far corner ahead: the front axle (l_m/2 along the pitched body x) plus r_m, rotated
    tip = (1.0 + g.l_m / 2 * math.cos(pitch), 0.5 + g.l_m / 2 * math.sin(pitch))
    d = np.hypot(main[:, 0] - tip[0], main[:, 2] - tip[1])
    assert d.max() > g.r_m and np.min(np.abs(d - g.r_m)) < 1e-9  # rim points of the front pulley


@pytest.mark.parametrize(("pitch_deg", "front_deg", "rear_deg"), [(0, 0, 0), (30, 40, -20), (-25, 165, 100)])
def test_every_outline_vertex_lies_on_a_rim_of_its_parts_two_pulleys(pitch_deg, front_deg, rear_deg):
    """Placed by rotation, the outline must agree with pulley_centres: each drawn vertex is on the
    rim of one of its part's pulleys, and each pulley's rim is drawn (its far side reached)."""
    g = KENAF.geometry
    pitch, tf, tr = math.radians(pitch_deg), math.radians(front_deg), math.radians(rear_deg)
    pose = Pose(0.7, 0.4, pitch)
    c = pulley_centres(KENAF, tf, tr)
    parts = {  # strip index (left side) -> the part's two pulleys in the world frame
        0: [(c.front_axle, g.r_m), (c.rear_axle, g.r_m)],
        2: [(c.front_axle, g.r_m), (c.front_tip, g.r_f)],
        4: [(c.rear_axle, g.r_m), (c.rear_tip, g.r_r)],
    }
    strips = robot_strips(KENAF, truth(x_m=0.7, z_m=0.4, pitch_rad=pitch, flipper_front_rad=tf,
                                       flipper_rear_rad=tr))
    for i, pulleys in parts.items():
        xz = strips[i][:, [0, 2]]
        centres = [np.array(body_to_world(pose, centre)) for centre, _ in pulleys]
        off_rim = [min(abs(np.hypot(*(p - ctr)) - r) for ctr, (_, r) in zip(centres, pulleys)) for p in xz]
        assert max(off_rim) < 1e-9, (i, max(off_rim))
        for ctr, (_, r) in zip(centres, pulleys):  # some vertex on each rim
            assert np.min(np.abs(np.hypot(*(xz - ctr).T) - r)) < 1e-9


def test_the_stairs_are_drawn_at_both_side_walls_through_every_edge():
    theta, p, n, half = STAIRS.incline, STAIRS.pitch, STAIRS.steps, STAIRS.width / 2
    pts = np.concatenate(stairs_strips(STAIRS))
    for k in range(1, n + 1):  # edge k at ((k−1) p cos θs, k p sin θs), conventions.md
        for y in (-half, half):
            d = np.abs(pts - ((k - 1) * p * math.cos(theta), y, k * p * math.sin(theta))).max(axis=1)
            assert d.min() < 1e-9, (k, y)
    assert pts[:, 2].min() == 0.0 and pts[:, 2].max() == pytest.approx(n * p * math.sin(theta))


def test_each_part_is_logged_once_in_its_own_frame_and_placed_by_transforms():
    g = KENAF.geometry
    parts = part_strips(KENAF)
    assert set(parts) == {"main_track", "front_flipper", "rear_flipper"} and all(len(v) == 2 for v in parts.values())
    front = np.concatenate(parts["front_flipper"])  # in the flipper frame: axle at 0, tip along +x
    assert front[:, 0].max() == pytest.approx(g.l_f + g.r_f, abs=0.003)
    assert front[:, 0].min() == pytest.approx(-g.r_m, abs=0.003)
    # a Placement is what rerun does with the logged Transform3D: rotation about +y by -angle
    p = Placement((1.0, 0.2, 0.5), math.radians(90))
    assert p.apply(np.array([[1.0, 0.0, 0.0]]))[0].tolist() == pytest.approx([1.0, 0.2, 1.5])  # nose up: x -> z
    t = p.transform()
    assert t.translation is not None and t.rotation_axis_angle is not None


def test_contacts_sit_at_the_robots_lateral_offset():
    pts = contact_points(truth(contacts=[(0.1, 0.0), (-0.2, 0.0)], lateral_m=-0.03))
    assert pts.tolist() == [[0.1, -0.03, 0.0], [-0.2, -0.03, 0.0]]
    assert contact_points(truth()).shape == (0, 3)


# ---------------------------------------------------------------- sinks


def test_rerun_flags_parse_and_bad_ones_name_what_is_allowed():
    assert parse_rerun("off") == RerunTarget("off")
    assert parse_rerun("spawn") == RerunTarget("spawn")
    assert parse_rerun("connect") == RerunTarget("connect", DEFAULT_VIEWER_URL)
    assert parse_rerun("connect=127.0.0.1:9000") == RerunTarget("connect", "rerun+http://127.0.0.1:9000/proxy")
    assert parse_rerun("connect=9001") == RerunTarget("connect", "rerun+http://127.0.0.1:9001/proxy")
    assert parse_rerun("save=a.rrd") == RerunTarget("save", "a.rrd")
    assert parse_rerun("serve") == RerunTarget("serve", "9876:9090")
    assert parse_rerun("serve=9877:9091") == RerunTarget("serve", "9877:9091")
    assert parse_rerun("serve,save=b.rrd") == RerunTarget("serve", "9876:9090", "b.rrd")
    assert parse_rerun("connect=9001,save=c.rrd") == RerunTarget("connect", "rerun+http://127.0.0.1:9001/proxy",
                                                                 "c.rrd")
    for bad in ("", "save", "save=", "spawn=1", "connect=nohost", "connect=http://x:1/proxy", "on",
                "serve=9876", "serve=1:1", "serve=0:9090", "serve=a:b", "save=a.rrd,save=b.rrd", "spawn,save=x.rrd",
                "serve,save=", "serve,load=x"):
        with pytest.raises(UserError, match="--rerun"):
            parse_rerun(bad)
    # the page that opens the web viewer on a served stream
    assert web_viewer_url(9090, "rerun+http://127.0.0.1:9876/proxy") == \
        "http://127.0.0.1:9090/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A9876%2Fproxy"


def test_a_serve_port_that_is_taken_is_refused_in_one_line():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        taken = s.getsockname()[1]
        with pytest.raises(UserError, match=f"--rerun serve: port {taken} on 127.0.0.1 is taken"):
            open_recording(RerunTarget("serve", f"{taken}:{taken + 1 if taken < 65535 else taken - 1}"), "t")


def test_spawn_without_a_display_says_so_in_one_line_and_does_not_block():
    lines: list[str] = []
    t0 = time.monotonic()
    assert open_recording(RerunTarget("spawn"), "t", env={}, warn=lines.append) is None
    assert time.monotonic() - t0 < 0.5
    assert len(lines) == 1 and "no display" in lines[0] and "save=" in lines[0]


def test_connect_to_an_absent_viewer_says_so_and_does_not_block(zenoh_port):
    with socket.socket() as s:  # a port nobody listens on (bound, not listening)
        s.bind(("127.0.0.1", 0))
        url = f"rerun+http://127.0.0.1:{s.getsockname()[1]}/proxy"
        lines: list[str] = []
        t0 = time.monotonic()
        assert open_recording(RerunTarget("connect", url), "t", warn=lines.append) is None
        assert time.monotonic() - t0 < 1.0  # rerun's own connect would wait ~5 s
    assert len(lines) == 1 and url in lines[0]


# ---------------------------------------------------------------- a recording read back


def _read(path, timeline: str):
    """{entity: [static batches as dicts]}, {entity: [(time on ``timeline`` s, value)]} of an .rrd file."""
    import pyarrow as pa
    from rerun.chunk import RrdReader

    columns_of_interest = ("Scalars:scalars", "LineStrips3D:strips", "Transform3D:translation",
                           "Transform3D:rotation_axis_angle")
    static: dict[str, list] = {}
    series: dict[str, list[tuple[float, list]]] = {}
    for chunk in RrdReader(path).stream():
        batch, entity = chunk.to_record_batch(), chunk.entity_path
        columns = [n for n in batch.schema.names if n in columns_of_interest]
        if chunk.is_static:
            static.setdefault(entity, []).append({n: batch.column(n).to_pylist() for n in columns})
        elif timeline in batch.schema.names and columns:
            times_ns = batch.column(timeline).cast(pa.int64()).to_pylist()
            values = [dict(zip(columns, row)) for row in zip(*(batch.column(n).to_pylist() for n in columns))] \
                if len(columns) > 1 else batch.column(columns[0]).to_pylist()
            series.setdefault(entity, []).extend((t * 1e-9, v) for t, v in zip(times_ns, values))
    return static, series


def _placement(row) -> Placement:
    """The Placement of one logged Transform3D row (translation, rotation about +y by -angle)."""
    (translation,), (rotation,) = row["Transform3D:translation"], row["Transform3D:rotation_axis_angle"]
    assert rotation["axis"] == [0.0, 1.0, 0.0]
    return Placement(tuple(translation), -rotation["angle"])


@pytest.mark.live
def test_a_saved_recording_holds_the_stairs_and_the_truth_on_the_documented_timelines(tmp_path, child_processes,
                                                                                      zenoh_port):
    path = tmp_path / "sim.rrd"
    duration = 3.0
    rid = "sim-rrd"
    t_start = time.monotonic()
    child = child_processes(stairpilot_argv("sim", "--stairs", "paper-30-200", "--duration", str(duration),
                                            "--rerun", f"save={path}", "--zenoh-port", str(zenoh_port),
                                            "--robot-id", rid, "--seed", "2"), name="sim-rrd")
    child.wait_until(lambda: not child.running, 60.0, "finished")
    t_end = time.monotonic()
    assert child.returncode == 0, child.stderr_text()
    static, series = _read(path, "sim_time")
    root = f"/robots/{rid}"

    # the stairs, once and static: edge n of paper-30-200 at both walls
    theta, p, n, half = STAIRS.incline, STAIRS.pitch, STAIRS.steps, STAIRS.width / 2
    stairs = [s for batch in static[f"{root}/stairs"] for s in batch["LineStrips3D:strips"][0]]
    pts = np.array([pt for strip in stairs for pt in strip])
    top = np.array([(n - 1) * p * math.cos(theta), half, n * p * math.sin(theta)])
    assert np.abs(pts - top).max(axis=1).min() < 1e-5  # float32 in the file

    # the truth pitch at 50 Hz on sim time; on the floor, at rest, it reads ≈ 0
    pitch = sorted(series[f"{root}/truth/pitch_deg"])
    times = [t for t, _ in pitch]
    assert len(pitch) == pytest.approx(duration * 50, abs=2)
    assert times[-1] == pytest.approx(duration, abs=0.03) and all(b > a for a, b in zip(times, times[1:]))
    assert all(abs(v[0]) < 0.5 for _, v in pitch)
    for name in ("truth/roll_deg", "truth/heading_error_deg", "truth/accel_g", "truth/free_fall_mm"):
        assert len(series[f"{root}/{name}"]) == len(pitch)
    # ... and on robot time: this machine's monotonic clock while it ran (the agent's clock too)
    _static, by_robot_time = _read(path, "robot_time")
    robot_times = [t for t, _ in by_robot_time[f"{root}/truth/pitch_deg"]]
    assert t_start <= min(robot_times) and max(robot_times) <= t_end
    _static, by_wall = _read(path, "wall_clock")
    assert abs(by_wall[f"{root}/truth/pitch_deg"][-1][0] - time.time()) < 120  # s since the epoch

    # the robot as transforms at 25 Hz: resting on the floor, its front 0.3 m before the first riser
    body = sorted(series[f"{root}/truth/body"], key=lambda r: r[0])
    assert len(body) == pytest.approx(duration * 25, abs=2)
    front = {t: _placement(v) for t, v in series[f"{root}/truth/body/front_flipper"]}
    rear = {t: _placement(v) for t, v in series[f"{root}/truth/body/rear_flipper"]}
    t_last, row = body[-1]
    placement = _placement(row)
    outlines = {part: [np.array(s) for s in batch["LineStrips3D:strips"][0]]
                for part in ("main_track", "front_flipper", "rear_flipper")
                for batch in static[f"{root}/truth/body/{part}"]}
    world = [placement.apply(s) for s in outlines["main_track"]]
    world += [placement.apply(front[t_last].apply(s)) for s in outlines["front_flipper"]]
    world += [placement.apply(rear[t_last].apply(s)) for s in outlines["rear_flipper"]]
    last = np.concatenate(world)
    assert last[:, 2].min() == pytest.approx(0.0, abs=0.004)
    assert last[:, 0].max() == pytest.approx(-0.3, abs=0.004)  # Simulator.reset's default gap
    assert "rerun log calls" in child.stderr_text()


def test_truth_round_trips_through_msgpack():
    from robot_agent.drivers.sim.messages import decode_truth, encode_truth

    t = truth(contacts=[(0.1, 0.0)], region="flight", steps_passed=2)
    assert decode_truth(encode_truth(t)) == t
    assert msgspec.structs.asdict(decode_truth(encode_truth(t)))["contacts"] == [(0.1, 0.0)]
