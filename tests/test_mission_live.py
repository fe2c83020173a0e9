"""``stairpilot mission --live``: the lockstep mission's script and result, over zenoh in real time.

The full live ascent through the client library is test_agent_live.py's; here: the command's
own plumbing (children started and always stopped, the same JSON, Ctrl-C) and driving a
robot that is already running (``--robot-id``, no simulator: truth figures are null)."""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
from pathlib import Path

import pytest
from agent_live_helpers import realtime_prefix, wait_until
from live_stall import rerun_on_stall, scheduling_holds_in_text, stall_explains

from robot_agent.mission.lockstep import RESULT_KEYS, MissionConfig
from robot_agent.mission.live import FailureWatch, run_live, stairs_toml
from shared import keys
from shared.discovery import wait_for_token
from shared.messages import Direction
from shared.proc import stairpilot_argv
from shared.profiles import load_robot, load_stairs, stairs_from_values
from shared.zenoh_config import make_config, open_session

# Real-time processes on a shared 2-core VM: CPU steal stalls them for 20-800 ms now and
# then and the supervisor rightly holds the robot. The tests whose mission such a hold spoils
# say so (live_stall.LiveStall) and are rerun for it only; the others are not rerun.
pytestmark = [pytest.mark.live]
ROBOT = load_robot("kenaf")
STAIRS = load_stairs("paper-30-200")


def processes_mentioning(text: str) -> list[int]:
    """Pids whose command line contains ``text`` (children left behind would show here)."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            except OSError:
                continue
            if text in cmdline:
                found.append(int(entry.name))
    return found


def mission_argv(port: int, *extra: str) -> list[str]:
    return realtime_prefix() + stairpilot_argv("mission", "--live", "--stairs", STAIRS.name, "--direction", "ascend",
                                "--zenoh-port", str(port), *extra)


@rerun_on_stall
@pytest.mark.slow
def test_a_live_mission_prints_the_lockstep_json_and_stops_its_children(child_processes, zenoh_port):
    mission = child_processes(mission_argv(zenoh_port, "--timeout", "3", "--json"), name="mission")
    mission.wait_until(lambda: not mission.running, 150.0, "finished")
    # a hold for sensor_stale or loop_overrun ends the mission "aborted": its reason says so
    with stall_explains(lambda: scheduling_holds_in_text(mission.stdout_text() + mission.stderr_text())):
        assert mission.returncode == 1, mission.stderr_text()[-2000:]  # timeout, as the lockstep exit codes say
        result = json.loads(mission.stdout_text().strip().splitlines()[-1])
        assert list(result) == list(RESULT_KEYS)
        assert result["outcome"] == "timeout" and "within 3 s" in result["reason"]
        assert [p["phase"] for p in result["phases"]] == ["idle", "armed", "pitch_up_ascend"]
        t = [p["t_s"] for p in result["phases"]]
        assert t[1] == pytest.approx(0.5, abs=0.1) and t[2] == pytest.approx(1.0, abs=0.1)  # the script's times
        assert 2.9 < result["duration_s"] < 3.5 and result["failures"] == []
        assert result["peak_accel_g"] is not None and result["peak_accel_g"] < 0.5  # truth: standing, then creeping
        assert 0.8 < result["realtime_factor"] < 1.2  # it is real time
    assert processes_mentioning(f"mission-{mission.pid}") == []  # simulator and agent are gone


@pytest.mark.slow
def test_ctrl_c_stops_the_children_too(child_processes, zenoh_port):
    mission = child_processes(mission_argv(zenoh_port, "--timeout", "120"), name="mission")
    robot_id = f"mission-{mission.pid}"
    with open_session(make_config(connect_ports=[zenoh_port])) as session:
        mission.wait_until(lambda: wait_for_token(session, keys.alive(robot_id), 0.2), 150.0, "running its agent")
    assert len(processes_mentioning(robot_id)) >= 2
    os.kill(mission.pid, signal.SIGINT)
    mission.wait_until(lambda: not mission.running, 30.0, "stopped")
    assert mission.returncode == 130
    assert wait_until(lambda: processes_mentioning(robot_id) == [], 10.0), processes_mentioning(robot_id)


@rerun_on_stall
def test_driving_a_running_robot_without_a_simulator(agent_with_stand_in):
    live = agent_with_stand_in
    since = live.mark()
    args = argparse.Namespace(robot_id=live.robot_id, zenoh_config=None, zenoh_port=live.port, rerun="off",
                              robot="kenaf", stairs=STAIRS.name)
    cfg = MissionConfig(ROBOT, STAIRS, Direction.ASCEND, timeout_s=2.0)
    r = run_live(args, cfg)
    with live.stall_explains(since):
        assert r.outcome == "timeout", f"{r.reason}: {[e.text for e in live.events.values()]}"
        assert [p["phase"] for p in r.phases] == ["idle", "armed", "pitch_up_ascend"]
        assert [a.command for a in r.acks] == ["take_control", "set_stairs", "arm", "start"] and all(
            a.accepted for a in r.acks)
    assert math.isnan(r.peak_accel_g) and math.isnan(r.final_pitch_deg)  # no truth topic: not made up


def test_failures_come_from_the_simulators_failure_key_in_their_order(zenoh_pair):
    """What --live reads instead of a child's log: GroundTruthFailure messages, ordered by their seq
    whatever order they arrive in; a payload that is not one is counted and ignored."""
    from shared.messages import GroundTruthFailure
    from shared.wire import encode

    robot, operator = zenoh_pair
    watch = FailureWatch()
    sub = operator.declare_subscriber(keys.sim_failures("r-f"), watch.on_sample)
    pub = robot.declare_publisher(keys.sim_failures("r-f"))
    late = GroundTruthFailure(robot_id="r-f", seq=1, mode="slipping", t_s=40.5, detail="belt ran, no progress")
    first = GroundTruthFailure(robot_id="r-f", seq=0, mode="excessive_shock", t_s=31.25,
                               detail="20 ms mean acceleration 2.41 g > 2 g")
    assert wait_until(lambda: (pub.put(b"\x00not msgpack"), watch.bad > 0)[1], 5.0)
    for msg in (late, first):
        pub.put(encode(msg))
    assert wait_until(lambda: len(watch()) == 2, 5.0)
    sub.undeclare()
    assert [(f.mode, f.t_s) for f in watch()] == [("excessive_shock", 31.25), ("slipping", 40.5)]
    assert watch()[0].text() == "excessive_shock at 31.25 s: 20 ms mean acceleration 2.41 g > 2 g"


def test_typed_stairs_reach_the_simulator_unchanged(tmp_path):
    from shared.profiles import load_stairs as load

    typed = stairs_from_values(33.3, 187.5, 5, name="operator")
    path = tmp_path / "s.toml"
    path.write_text(stairs_toml(typed))
    assert load(str(path)) == typed
