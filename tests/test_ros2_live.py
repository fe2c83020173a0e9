"""Acceptance of the ROS 2 path, live: `stairpilot sim --ros2` (a mock ROS 2 robot) + `stairpilot driver ros2`
+ `stairpilot agent`, real zenoh on loopback (multicast scouting off, a port of this module's own), no ROS
installed. Every child is stopped by its id (ChildProcess, as the conftest fixtures do).

One run serves the two acceptance tests (it is long: ~10 s idle, a ~40 s ascent, start-up): (a) the agent
idles 10 s with the supervisor OK, then a full ascent on paper-30-200 completes, ≥ 99 % of the mock's
200 Hz IMU samples became sensor frames, no message failed to decode; (b) the MCAP file a monitor
(`--mcap`) wrote during it opens with mcap-ros2-support and holds, per topic, what the monitor saw.
Then the command's own plumbing: `mission --live --ros2 --mcap` (children started, stopped, a file).

A hold for a scheduling reason (a process not run for 15 ms on the shared 2-core machine) is not what
these tests are about: it is raised as agent_live_helpers.LiveStall when that exists, else as an
AssertionError saying so. No reruns.
"""

from __future__ import annotations

import json
import re
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
from agent_live_helpers import Recorder, latest, wait_until
from live_stall import SCHEDULING_HOLDS, LiveStall
from test_demo import without_automatic_pauses
from test_mission_live import processes_mentioning

from robot_agent.mission.live import FailureWatch, TruthWatch, drive
from robot_agent.mission.lockstep import OPERATOR_ID, RESULT_KEYS, MissionConfig
from shared import keys
from shared import messages as m
from shared.client import StairpilotClient
from shared.discovery import wait_for_queryable, wait_for_subscriber
from shared.proc import ChildProcess, free_port, realtime_prefix, stairpilot_argv
from shared.profiles import load_robot, load_stairs
from shared.zenoh_config import make_config, open_session

pytestmark = [pytest.mark.live, pytest.mark.slow]

ROBOT = load_robot("kenaf")
STAIRS = load_stairs("paper-30-200")
RID = "ros2-live"
IDLE_S = 10.0
READY_TIMEOUT_S = 90.0
FRAMES_RATIO_MIN = 0.99
TOPICS = ("/stairpilot/telemetry", "/stairpilot/events", "/stairpilot/sensor_frames", "/stairpilot/actuator_commands")
# the mock robot's Imu on its rmw_zenoh data key, written out (not taken from the code under test)
IMU_KEY = "0/imu/data/sensor_msgs::msg::dds_::Imu_/RIHS01_7d9a00ff131080897a5ec7e26e315954b8eae3353c3f995c55faf71574000b5b"


def stalled(text: str) -> None:
    raise LiveStall(text)


def counts_of(line: str) -> dict[str, int]:
    """A NodeReport line's tallies: 'frames published 12' -> {'frames published': 12}."""
    return {k.strip(): int(v) for k, v in re.findall(r"(?:; |, )([a-z ]+?) (\d+)(?=,|$)", line)}


def report_line(child: ChildProcess) -> str:
    lines = [ln for ln in child.stderr_text().splitlines() if ": stopped " in ln]
    assert lines, f"{child.name} printed no report: {child.stderr_text()[-1500:]}"
    return lines[-1]


class Counted:
    """Samples on a key, counted in the callback (no decoding), with their arrival times."""

    def __init__(self) -> None:
        self.times: list[float] = []

    def on_sample(self, _sample: Any) -> None:
        self.times.append(time.monotonic())

    def between(self, t0: float, t1: float) -> int:
        return sum(1 for t in list(self.times) if t0 <= t < t1)


@dataclass
class Run:
    result: Any = None
    idle: list[m.Telemetry] = field(default_factory=list)
    window: tuple[float, float] = (0.0, 0.0)
    imu_seen: int = 0  # on the mock's Imu key, in the window (this test's own subscriber)
    frames_seen: int = 0  # on hw/sensors, in the window
    sim: str = ""
    driver: str = ""
    agent: str = ""
    monitor_stderr: str = ""
    mcap: Path | None = None
    events: list[m.Event] = field(default_factory=list)


@pytest.fixture(scope="module")
def ros2_mission(tmp_path_factory):
    log_dir = tmp_path_factory.mktemp("ros2-live")
    port = free_port()
    flags = ["--zenoh-port", str(port), "--robot-id", RID]
    rt = realtime_prefix()
    run = Run(mcap=log_dir / "monitor.mcap")
    session = open_session(make_config(listen_port=port))
    monitor = ChildProcess(stairpilot_argv("monitor", *flags, "--mcap", str(run.mcap)), name="monitor",
                           log_dir=log_dir)
    sim = ChildProcess(rt + stairpilot_argv("sim", "--ros2", "--stairs", STAIRS.name, "--seed", "0", *flags),
                       name="sim", log_dir=log_dir)
    driver = ChildProcess(rt + stairpilot_argv("driver", "ros2", *flags), name="driver", log_dir=log_dir)
    agent = ChildProcess(rt + stairpilot_argv("agent", *flags), name="agent", log_dir=log_dir)
    children = [monitor, sim, driver, agent]
    declared: list[Any] = []
    try:
        monitor.start().wait_for_line("ready", READY_TIMEOUT_S)  # first: it must see everything
        assert wait_for_subscriber(session, keys.sensors(RID), 10.0)
        for child in (sim, driver, agent):
            child.start()
        for child in (sim, driver, agent):
            child.wait_for_line("ready", READY_TIMEOUT_S)
        assert wait_for_queryable(session, keys.operator_command(RID, "abort", OPERATOR_ID), 10.0)
        telemetry, events = Recorder(m.Telemetry), Recorder(m.Event)
        imu, frames = Counted(), Counted()
        truth, failures = TruthWatch(), FailureWatch()
        for key, cb in ((keys.telemetry(RID), telemetry.on_sample), (keys.events(RID), events.on_sample),
                        (IMU_KEY, imu.on_sample), (keys.sensors(RID), frames.on_sample),
                        (keys.truth(RID), truth.on_sample), (keys.sim_failures(RID), failures.on_sample)):
            declared.append(session.declare_subscriber(key, cb))
        fresh = wait_until(lambda: (t := latest(telemetry)) is not None and t.link_age_s < 0.05, 10.0)
        assert fresh, f"no fresh sensor frames at the agent: {latest(telemetry)}"
        t0 = time.monotonic()
        time.sleep(IDLE_S)  # (a) idle, nobody in control: the supervisor must stay OK throughout
        run.idle = [tel for t, tel in list(telemetry.items) if t >= t0]
        with StairpilotClient(session, RID, OPERATOR_ID) as client:
            run.result = drive(client, MissionConfig(ROBOT, STAIRS, m.Direction.ASCEND, seed=0), truth=truth,
                               failures=failures)
        t1 = time.monotonic()
        time.sleep(0.2)  # what was in flight at t1 arrives
        run.window = (t0, t1)
        run.imu_seen, run.frames_seen = imu.between(t0, t1), frames.between(t0, t1)
        run.events = events.values()
    finally:
        for d in declared:
            d.undeclare()
        for child in (sim, driver, agent, monitor):  # the robot first, so the driver saw all it sent
            child.stop()
        session.close()
    run.sim, run.driver, run.agent = report_line(sim), report_line(driver), report_line(agent)
    run.monitor_stderr = monitor.stderr_text()
    assert all(c.returncode == 0 for c in children), [(c.name, c.returncode) for c in children]
    return run


def _holds(events: list[m.Event]) -> set[str]:
    return {e.code for e in events if e.kind is m.EventKind.HOLD}


def test_a_idle_10_s_supervisor_ok_then_a_full_ascent_with_every_imu_sample_a_frame(ros2_mission):
    run = ros2_mission
    idle_holds = [t for t in run.idle if t.supervisor is not m.SupervisorState.OK or t.hold_reason is not
                  m.HoldReason.NONE]
    if idle_holds and {t.hold_reason.value for t in idle_holds} <= SCHEDULING_HOLDS:
        stalled(f"the agent held while idle: {idle_holds[0].hold_reason.value}; {run.agent}")
    assert len(run.idle) >= 0.9 * IDLE_S * 50 and not idle_holds, idle_holds[:3]  # telemetry at 50 Hz, all OK
    r = run.result
    if r.outcome != "completed" and _holds(run.events) & SCHEDULING_HOLDS:
        stalled(f"{r.outcome}: {r.reason}; sim: {run.sim}; driver: {run.driver}")
    assert r.outcome == "completed", f"{r.outcome}: {r.reason}; {run.driver}"
    # a short automatic pause (a sensor gap under a busy machine) goes on by itself: not a phase change
    assert without_automatic_pauses([p["phase"] for p in r.phases]) == [
        "idle", "armed", "pitch_up_ascend", "normal_climbing_up", "pitch_down_ascend", "completed"]
    assert r.failures == [] and r.peak_accel_g < 2.0  # the truth topic: no ground-truth failure
    d = counts_of(run.driver)
    # every IMU sample the mock sent while the driver listened (received + lost by attachment seq)
    offered = d["imu received"] + d["imu lost"]
    assert d["frames published"] >= FRAMES_RATIO_MIN * offered, run.driver
    assert d["imu decode errors"] == 0 and d["joint state decode errors"] == 0 and d["attachment errors"] == 0
    assert d["commands refused"] == 0 and d["imu stamps not advancing"] == 0
    s = counts_of(run.sim)
    assert offered <= s["frames published"]  # the mock's own count: the driver saw no more than it sent
    # and as seen from outside, over the idle + mission window: Imu samples vs frames on hw/sensors
    assert run.frames_seen >= FRAMES_RATIO_MIN * run.imu_seen, (run.frames_seen, run.imu_seen)
    duration = run.window[1] - run.window[0]
    assert run.imu_seen >= 0.95 * 200 * duration  # the mock kept its 200 Hz
    print(f"frames/IMU: driver {d['frames published']}/{offered} = {d['frames published'] / offered:.4f}; "
          f"outside {run.frames_seen}/{run.imu_seen} = {run.frames_seen / run.imu_seen:.4f} over {duration:.1f} s; "
          f"decode errors 0; phases {[(p['phase'], p['t_s']) for p in r.phases]}")


def read_mcap(path: Path):
    """(channel topic, ros message) pairs through mcap-ros2-support's decoder."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        return [(c.topic, ros) for _s, c, _m, ros in reader.iter_decoded_messages()]


def test_b_the_monitors_mcap_of_the_mission_holds_what_the_monitor_saw(ros2_mission):
    run = ros2_mission
    if run.result.outcome != "completed" and _holds(run.events) & SCHEDULING_HOLDS:
        stalled(f"the mission this recording is of did not complete: {run.result.reason}")
    err = run.monitor_stderr
    saw = re.search(rf"{RID}: (\d+) telemetry, (\d+) events", err)
    rec = re.search(r"(\d+) message\(s\) recorded to .*\(telemetry (\d+), events (\d+), sensor frames (\d+), "
                    r"actuator commands (\d+)\); (\d+) undecodable, (\d+) dropped", err)
    assert saw and rec, err[-2000:]
    telemetry, events = int(saw[1]), int(saw[2])
    recorded = {"/stairpilot/telemetry": int(rec[2]), "/stairpilot/events": int(rec[3]),
                "/stairpilot/sensor_frames": int(rec[4]), "/stairpilot/actuator_commands": int(rec[5])}
    assert (int(rec[6]), int(rec[7])) == (0, 0)
    msgs = read_mcap(run.mcap)
    counts = Counter(topic for topic, _ in msgs)
    assert dict(counts) == recorded
    assert counts["/stairpilot/telemetry"] == telemetry and counts["/stairpilot/events"] == events
    d = counts_of(run.driver)
    assert counts["/stairpilot/sensor_frames"] >= FRAMES_RATIO_MIN * d["frames published"]
    assert counts["/stairpilot/actuator_commands"] >= FRAMES_RATIO_MIN * d["commands valid"]
    phases = [ros.phase for topic, ros in msgs if topic == "/stairpilot/events" and ros.kind == "phase"]
    assert "completed" in phases  # (then safe_hold: sensor_stale, when the fixture stopped the mock robot first)
    frames = [ros for topic, ros in msgs if topic == "/stairpilot/sensor_frames"]
    assert [f.seq for f in frames[:100]] == list(range(frames[0].seq, frames[0].seq + 100))


def test_b_rerun_converts_the_mcap(ros2_mission, tmp_path):
    """rerun's MCAP import (`rerun mcap convert`, from the venv's rerun-sdk) reads the same messages."""
    import shutil
    import subprocess
    import sys

    rerun = shutil.which("rerun", path=str(Path(sys.executable).parent))
    if rerun is None:
        pytest.skip("no rerun binary next to this interpreter")
    out = tmp_path / "mission.rrd"
    done = subprocess.run([rerun, "mcap", "convert", str(ros2_mission.mcap), "-o", str(out)], capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-1500:]
    from rerun.chunk import RrdReader

    rows: Counter = Counter()
    for chunk in RrdReader(str(out)).stream():
        batch = chunk.to_record_batch()
        if any(name.endswith(":message") for name in batch.schema.names):
            rows[chunk.entity_path] += batch.num_rows
    counts = Counter(topic for topic, _ in read_mcap(ros2_mission.mcap))
    assert dict(rows) == dict(counts)  # every message, on an entity named after its topic


def test_mission_live_ros2_starts_three_children_records_and_stops_them(tmp_path):
    port = free_port()
    path = tmp_path / "mission.mcap"
    argv = realtime_prefix() + stairpilot_argv("mission", "--live", "--ros2", "--mcap", str(path), "--stairs",
                                               STAIRS.name, "--direction", "ascend", "--timeout", "3", "--json",
                                               "--zenoh-port", str(port))
    with ChildProcess(argv, name="mission", log_dir=tmp_path) as mission:
        mission.wait_until(lambda: not mission.running, 150.0, "finished")
        err = mission.stderr_text()
        assert mission.returncode == 1, err[-2000:]  # the timeout, as the lockstep exit codes say
        result = json.loads(mission.stdout_text().strip().splitlines()[-1])
        robot_id = f"mission-{mission.pid}"
    assert list(result) == list(RESULT_KEYS) and result["outcome"] == "timeout", result["reason"]
    if any(p["phase"] == "safe_hold" for p in result["phases"]):
        stalled(f"a hold in a 3 s mission: {result['reason']}")
    assert [p["phase"] for p in result["phases"]] == ["idle", "armed", "pitch_up_ascend"]
    assert result["peak_accel_g"] is not None  # the truth came from the ROS 2 mock, on its stairpilot key
    assert re.search(r"\d+ message\(s\) recorded to .*mission\.mcap \(telemetry \d+", err)
    counts = Counter(topic for topic, _ in read_mcap(path))
    assert set(counts) == set(TOPICS) and counts["/stairpilot/sensor_frames"] > 3 * 200 * 0.9
    assert wait_until(lambda: processes_mentioning(robot_id) == [], 10.0), processes_mentioning(robot_id)

