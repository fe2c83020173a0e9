"""The agent's rerun logging: what it logs (pure), where it draws the robot (geometric intent),
that it never blocks, and a real ``stairpilot agent --rerun save=FILE`` read back."""

from __future__ import annotations

import math
import time

import numpy as np
import pyarrow as pa
import pytest
from live_stall import rerun_on_stall, scheduling_holds, stall_explains
import rerun as rr
import rerun.blueprint as rrb

from robot_agent.node.rerun_log import (
    START_GAP_M,
    AgentLogger,
    PoseTracker,
    blueprint,
    estimate_placement,
    open_logger,
    series_values,
)
from shared.rerun_log import robot_world_strips
from shared.rerun_target import RerunTarget
from shared import messages as m
from shared.messages import Direction, Phase
from shared.profiles import load_robot, load_stairs
from shared.robot_geometry import Pose, body_to_world, part_outlines, pulley_centres
from shared.stair_geometry import ground_height, top_edge, upper_floor_height

ROBOT = load_robot("kenaf")
STAIRS = load_stairs("paper-30-200")
FOLDED = ROBOT.controller.folded_start


def telemetry(**kw) -> m.Telemetry:
    base = {"robot_id": "r", "seq": 1, "stamp_s": 0.0, "phase": Phase.IDLE, "direction": None, "armed": False,
            "manual": False, "pitch_rad": 0.0, "roll_rad": 0.0, "heading_error_rad": None,
            "flipper_front_rad": FOLDED, "flipper_rear_rad": FOLDED, "flipper_front_ref_rad": FOLDED,
            "flipper_rear_ref_rad": FOLDED, "track_left_mps": 0.0, "track_right_mps": 0.0, "distance_m": 0.0,
            "steps_passed": 0, "supervisor": m.SupervisorState.OK, "hold_reason": m.HoldReason.NONE,
            "controller": "", "link_age_s": 0.0}
    return m.Telemetry(**{**base, **kw})


# ---------------------------------------------------------------- what is logged


def test_series_are_in_display_units():
    v = series_values(telemetry(pitch_rad=math.radians(30.0), roll_rad=-0.1, flipper_front_rad=0.5,
                                flipper_front_ref_rad=0.6, track_left_mps=0.05, track_right_mps=0.04,
                                phase=Phase.NORMAL_CLIMBING_UP))
    assert v["estimate/pitch_deg"] == pytest.approx(30.0)
    assert v["estimate/roll_deg"] == pytest.approx(-5.7296, abs=1e-3)
    assert v["flippers/front_deg"] == pytest.approx(28.648, abs=1e-3)
    assert v["flippers/front_ref_deg"] == pytest.approx(34.377, abs=1e-3)
    assert v["tracks/left_mm_s"] == pytest.approx(50.0) and v["tracks/right_mm_s"] == pytest.approx(40.0)
    assert "estimate/heading_error_deg" not in v  # not observable off the slope: no point rather than a fake 0
    assert series_values(telemetry(heading_error_rad=0.02))["estimate/heading_error_deg"] == pytest.approx(
        1.1459, abs=1e-3)


def test_the_blueprint_shows_the_side_view_estimate_against_truth_flippers_and_the_phases():
    bp = blueprint("r", STAIRS)
    assert isinstance(bp, rrb.Blueprint)
    left, right = bp.root_container.contents
    side, logs = left.contents
    assert isinstance(side, rrb.Spatial3DView) and str(side.origin) == "/robots/r"
    assert {"+ $origin/stairs", "+ $origin/truth/body/**", "+ $origin/estimate/body/**"} <= set(side.contents)
    texts = {v.name: v for v in logs.contents}
    assert isinstance(texts["phases"], rrb.TextLogView) and list(texts["phases"].contents) == ["+ $origin/log/phases"]
    views = {v.name: list(v.contents) for v in right.contents}
    assert {"+ $origin/estimate/pitch_deg", "+ $origin/truth/pitch_deg",
            "+ $origin/estimate/roll_deg", "+ $origin/truth/roll_deg"} <= set(views["attitude: estimate against truth"])
    assert views["flipper angles and references"] == ["+ $origin/flippers/**"]
    assert views["tracks"] == ["+ $origin/tracks/**"]


# ---------------------------------------------------------------- where the estimate is drawn


def lowest_clearance(pose: Pose, tel: m.Telemetry) -> float:
    """min over the outline of (height above the stairs) (m): 0 = resting, < 0 = inside them."""
    parts = part_outlines(ROBOT, tel.flipper_front_rad, tel.flipper_rear_rad, pose, 12)
    return min(z - ground_height(STAIRS, x) for part in parts for x, z in part)


def test_an_armed_ascent_starts_facing_the_first_riser_on_the_floor():
    tracker = PoseTracker(ROBOT)
    tel = telemetry(phase=Phase.ARMED, direction=Direction.ASCEND)
    pose = tracker.update(tel, STAIRS)
    front = max(x for part in part_outlines(ROBOT, FOLDED, FOLDED, pose, 12) for x, _z in part)
    assert front == pytest.approx(-START_GAP_M, abs=1e-9)  # frontmost point the gap before the first riser
    assert lowest_clearance(pose, tel) == pytest.approx(0.0, abs=1e-9)  # resting on the lower floor
    assert pose.pitch == 0.0


def test_an_armed_descent_starts_on_the_upper_floor_backing_onto_the_edge():
    tracker = PoseTracker(ROBOT)
    tel = telemetry(phase=Phase.ARMED, direction=Direction.DESCEND)
    pose = tracker.update(tel, STAIRS)
    rear = min(x for part in part_outlines(ROBOT, FOLDED, FOLDED, pose, 12) for x, _z in part)
    assert rear == pytest.approx(top_edge(STAIRS)[0] + START_GAP_M, abs=1e-9)
    low = min(z for part in part_outlines(ROBOT, FOLDED, FOLDED, pose, 12) for _x, z in part)
    assert low == pytest.approx(upper_floor_height(STAIRS), abs=1e-9)


def test_odometry_moves_the_drawing_along_the_estimated_pitch():
    tracker = PoseTracker(ROBOT)
    start = tracker.update(telemetry(phase=Phase.ARMED, direction=Direction.ASCEND), STAIRS)
    level = tracker.update(telemetry(phase=Phase.PITCH_UP_ASCEND, direction=Direction.ASCEND, distance_m=0.1), STAIRS)
    assert level.x - start.x == pytest.approx(0.1)  # level: all of it forward
    tilted = telemetry(phase=Phase.NORMAL_CLIMBING_UP, direction=Direction.ASCEND, distance_m=0.3,
                       pitch_rad=STAIRS.incline, flipper_front_rad=0.0, flipper_rear_rad=0.0)
    up = tracker.update(tilted, STAIRS)
    assert up.x - level.x == pytest.approx(0.2 * math.cos(STAIRS.incline))  # on the slope: its horizontal part
    assert up.pitch == STAIRS.incline
    assert lowest_clearance(up, tilted) == pytest.approx(0.0, abs=1e-9)  # on the nosings, not through them


def test_the_outline_is_drawn_at_both_track_centrelines_where_the_transforms_put_it():
    pose = Pose(0.4, 0.1, math.radians(20))
    parts = robot_world_strips(ROBOT, estimate_placement(pose), 0.3, -0.2)
    strips = [s for part in parts.values() for s in part]
    assert len(strips) == 6  # three parts x two sides
    ys = sorted({round(float(s[0, 1]), 6) for s in strips})
    assert ys == [round(-ROBOT.geometry.tread / 2, 6), round(ROBOT.geometry.tread / 2, 6)]
    assert all(np.allclose(s[0], s[-1]) for s in strips)  # closed
    # composed as the viewer composes the transforms, every vertex is on a rim of its part's pulleys
    g, c = ROBOT.geometry, pulley_centres(ROBOT, 0.3, -0.2)
    pulleys = {"main_track": [(c.front_axle, g.r_m), (c.rear_axle, g.r_m)],
               "front_flipper": [(c.front_axle, g.r_m), (c.front_tip, g.r_f)],
               "rear_flipper": [(c.rear_axle, g.r_m), (c.rear_tip, g.r_r)]}
    for part, rims in pulleys.items():
        xz = parts[part][0][:, [0, 2]]
        centres = [np.array(body_to_world(pose, centre)) for centre, _r in rims]
        off_rim = [min(abs(np.hypot(*(p - ctr)) - r) for ctr, (_c, r) in zip(centres, rims)) for p in xz]
        assert max(off_rim) < 1e-9, part


# ---------------------------------------------------------------- never blocking the loop


def test_a_full_queue_drops_and_counts_without_waiting():
    rec = rr.RecordingStream("stairpilot-test", recording_id="q")
    logger = AgentLogger(rec, ROBOT, "r", queue_length=3, clock=iter(range(10**6)).__next__)  # not started: nothing drains
    t0 = time.perf_counter()
    results = [logger.offer_telemetry(i * 0.02, telemetry(seq=i), None) for i in range(10)]
    assert time.perf_counter() - t0 < 0.05
    assert results == [True] * 3 + [False] * 7 and logger.dropped == 7


def test_telemetry_is_thinned_to_the_rate_not_counted_as_dropped():
    rec = rr.RecordingStream("stairpilot-test", recording_id="r")
    ticks = iter([0.0] + [k * 0.005 for k in range(2001)])  # s: construction, then a 200 Hz caller for 10 s
    logger = AgentLogger(rec, ROBOT, "r", max_rate_hz=50.0, clock=ticks.__next__, queue_length=10**5)
    passed = sum(logger.offer_telemetry(0.0, telemetry(), None) for _ in range(2001))
    assert 500 <= passed <= 502 and logger.dropped == 0  # 50 Hz (+ the initial burst of 2), none "dropped"
    jitter = iter([0.0] + [k * 0.02 + (0.004 if k % 2 else -0.004) for k in range(1, 500)])
    logger = AgentLogger(rec, ROBOT, "r", max_rate_hz=50.0, clock=jitter.__next__, queue_length=10**5)
    assert all(logger.offer_telemetry(0.0, telemetry(), None) for _ in range(499))  # a jittery 50 Hz: all pass


def test_spawn_without_a_display_says_how_to_connect_and_does_not_wait(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    lines: list[str] = []
    t0 = time.perf_counter()
    assert open_logger(RerunTarget("spawn"), "x", ROBOT, warn=lines.append) is None
    assert time.perf_counter() - t0 < 1.0
    assert len(lines) == 1 and "no display" in lines[0] and "connect" in lines[0] and "save=" in lines[0]


# ---------------------------------------------------------------- a real run, read back


def read_rrd(path) -> dict[str, list[pa.RecordBatch]]:
    from rerun.chunk import RrdReader

    out: dict[str, list[pa.RecordBatch]] = {}
    for chunk in RrdReader(str(path)).stream():
        out.setdefault(str(chunk.entity_path), []).append(chunk.to_record_batch())
    return out


def texts(batches: list[pa.RecordBatch]) -> list[str]:
    """Every TextLog line in an entity's chunks (each row holds a batch of one)."""
    return [t for b in batches if "TextLog:text" in b.schema.names for row in b.column("TextLog:text").to_pylist()
            for t in row]


@pytest.mark.live
@pytest.mark.slow
@rerun_on_stall
def test_agent_rerun_save_records_pitch_and_phase_changes(child_processes, zenoh_sessions, zenoh_port, tmp_path):
    from agent_live_helpers import Operator, latest, start_live

    rrd = tmp_path / "agent.rrd"
    live = start_live(child_processes, zenoh_sessions, zenoh_port, "rr", agent_args=("--rerun", f"save={rrd}"))
    op = Operator(live.session, "rr", "op")
    try:
        with stall_explains(lambda: scheduling_holds(e for _t, e in live.events.items)):
            for args in (("take_control",), ("set_stairs", STAIRS.incline, STAIRS.pitch, STAIRS.steps),
                         ("arm", Direction.ASCEND), ("start",)):
                result = op.send(*args)
                assert result.accepted, f"{args[0]}: {result.text}"
        op.idle(2.0)
        assert op.send("abort").accepted
        assert op.idle(1.0, lambda: latest(live.telemetry).phase is Phase.SAFE_HOLD)
    finally:
        op.close()
    assert live.agent.stop() == 0  # SIGTERM: the recording is flushed and closed
    print(live.agent.stderr_text().splitlines()[-1])
    data = read_rrd(rrd)
    root = "/robots/rr"
    rows = [(t, v[0]) for b in data[f"{root}/estimate/pitch_deg"] if "robot_time" in b.schema.names
            for t, v in zip(b.column("robot_time").cast(pa.int64()).to_pylist(),
                            b.column("Scalars:scalars").to_pylist())]
    assert len(rows) > 100  # ~50 Hz for ~3 s
    assert all(abs(v) < 5.0 for _t, v in rows)  # the stand-in robot is level
    times = [t for t, _v in rows]
    assert times == sorted(times) and times[-1] > times[0]  # on robot time (the agent's clock, ns), in order
    assert all("wall_clock" in b.schema.names for b in data[f"{root}/estimate/pitch_deg"] if b.num_rows
               and "robot_time" in b.schema.names)
    tel_stamps = [tel.stamp_s for tel in live.telemetry.values()]  # robot_time is telemetry's own stamp_s
    assert min(tel_stamps) - 1.0 < times[0] * 1e-9 < max(tel_stamps) + 1.0
    phases = texts(data[f"{root}/log/phases"])
    assert any("idle → armed" in t for t in phases)
    assert any("armed → pitch_up_ascend" in t for t in phases)
    assert any("→ safe_hold: abort" in t for t in phases)
    events = texts(data[f"{root}/log/events"])
    assert any("hold [abort]" in t for t in events)
    assert f"{root}/stairs_set" in data and f"{root}/estimate/body" in data
    assert f"{root}/estimate/body/front_flipper" in data
