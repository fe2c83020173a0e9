"""ROS 2 MCAP recordings of one robot's traffic (shared.mcap_tap; `monitor --mcap`, `mission --live --mcap`):
what arrived on zenoh is what the file holds, read back with mcap-ros2-support (mcap_ros2.reader)."""

from __future__ import annotations

import math
import re
import subprocess
import time
from collections import Counter

import msgspec
import pytest

from shared import keys
from shared.discovery import wait_for_subscriber
from shared.errors import UserError
from shared.mcap_tap import McapTap, check_mcap_path
from shared.messages import (
    ActuatorCommand,
    Direction,
    Event,
    EventKind,
    HoldReason,
    Phase,
    SensorFrame,
    SupervisorState,
    Telemetry,
)
from shared.proc import stairpilot_argv
from shared.wire import encode

RID = "mcap-r1"
TOPICS = ("/stairpilot/telemetry", "/stairpilot/events", "/stairpilot/sensor_frames", "/stairpilot/actuator_commands")


def telemetry(seq: int) -> Telemetry:
    return Telemetry(robot_id=RID, seq=seq, stamp_s=0.02 * seq, phase=Phase.NORMAL_CLIMBING_UP,
                     direction=Direction.ASCEND, armed=True, manual=False, pitch_rad=0.5, roll_rad=-0.01,
                     heading_error_rad=None, flipper_front_rad=0.1, flipper_rear_rad=-0.2,
                     flipper_front_ref_rad=0.11, flipper_rear_ref_rad=-0.21, track_left_mps=0.05,
                     track_right_mps=0.05, distance_m=1.0, steps_passed=2, supervisor=SupervisorState.OK,
                     hold_reason=HoldReason.NONE, controller="op", link_age_s=0.004)


def event(seq: int) -> Event:
    return Event(robot_id=RID, seq=seq, stamp_s=float(seq), kind=EventKind.PHASE, phase=Phase.ARMED, text=f"e{seq}")


def frame(seq: int, front: float = 0.3) -> SensorFrame:
    return SensorFrame(seq=seq, stamp_s=0.005 * seq, accel_mps2=(0.0, 0.0, 9.81), gyro_radps=(0.0, 0.0, 0.0),
                       track_left_m=0.001 * seq, track_right_m=0.001 * seq, flipper_front_rad=front,
                       flipper_rear_rad=0.2)


def command(seq: int) -> ActuatorCommand:
    return ActuatorCommand(seq=seq, stamp_s=0.005 * seq, track_left_mps=0.05, track_right_mps=0.05,
                           flipper_front_rad=0.3, flipper_rear_rad=0.2)


def publish_all(session, n: int) -> None:
    """n of each kind (a frame with a NaN reading among them), one garbage payload, in order."""
    pubs = {k: session.declare_publisher(key) for k, key in (
        ("tel", keys.telemetry(RID)), ("ev", keys.events(RID)), ("hw", keys.sensors(RID)),
        ("cmd", keys.actuators(RID)))}
    for i in range(n):
        pubs["tel"].put(encode(telemetry(i)))
        pubs["ev"].put(encode(event(i)))
        pubs["hw"].put(msgspec.msgpack.encode(frame(i, math.nan)) if i == 3 else encode(frame(i)))
        pubs["cmd"].put(encode(command(i)))
    pubs["cmd"].put(b"\x00 not an ActuatorCommand")
    for p in pubs.values():
        p.undeclare()


def read_back(path):
    """(message, channel, schema, ros_msg) tuples through mcap-ros2-support's decoder, and counts per topic."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with open(path, "rb") as f:
        msgs = [(m, c, s, ros) for s, c, m, ros in
                make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages()]
    return msgs, Counter(c.topic for _m, c, _s, _r in msgs)


def test_what_arrives_is_what_the_file_holds(zenoh_pair, tmp_path):
    robot_side, recorder_side = zenoh_pair
    path = tmp_path / "run.mcap"
    with McapTap(recorder_side, RID, path) as tap:
        assert wait_for_subscriber(robot_side, keys.sensors(RID), 5.0)
        publish_all(robot_side, 50)
        deadline = time.monotonic() + 5.0
        while sum(tap.received.values()) < 201 and time.monotonic() < deadline:
            time.sleep(0.01)
    assert tap.written == {"telemetry": 50, "events": 50, "sensor_frames": 50, "actuator_commands": 50}
    assert tap.undecodable == 1 and tap.overflowed == 0
    assert "200 message(s) recorded to" in tap.summary() and "1 undecodable" in tap.summary()
    msgs, counts = read_back(path)
    assert counts == {t: 50 for t in TOPICS}
    frames = [ros for _m, c, _s, ros in msgs if c.topic == "/stairpilot/sensor_frames"]
    assert [f.seq for f in frames] == list(range(50))
    assert math.isnan(frames[3].flipper_front_rad)  # recorded as the agent saw it
    assert frames[10].track_left_m == pytest.approx(0.010)
    tel = [ros for _m, c, _s, ros in msgs if c.topic == "/stairpilot/telemetry"]
    assert tel[7].seq == 7 and tel[7].phase == "normal_climbing_up" and tel[7].heading_error_valid is False
    # log time = arrival here, ns since the epoch, in order
    times = [m.log_time for m, c, _s, _r in msgs if c.topic == "/stairpilot/actuator_commands"]
    assert times == sorted(times) and abs(times[0] - time.time_ns()) < 60 * 10**9
    assert all(c.message_encoding == "cdr" and s.encoding == "ros2msg" for _m, c, s, _r in msgs)


def test_an_mcap_path_must_end_in_mcap_and_be_writable(tmp_path):
    with pytest.raises(UserError, match="ending in .mcap"):
        check_mcap_path("--mcap", tmp_path / "x.rrd")
    with pytest.raises(UserError, match="cannot write there"):
        check_mcap_path("--mcap", tmp_path / "missing" / "x.mcap")
    assert check_mcap_path("--mcap", tmp_path / "ok.mcap").name == "ok.mcap"


@pytest.mark.parametrize(("args", "words"), [
    (["--mcap", "x.mcap"], "--mcap records one robot's sensor frames and commands; name it with --robot-id"),
    (["--robot-id", RID, "--mcap", "x.txt"], "name an MCAP file ending in .mcap"),
])
def test_monitor_mcap_flags_are_checked_in_one_line(args, words, tmp_path):
    out = subprocess.run(stairpilot_argv("monitor", *args), capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert out.returncode == 2 and len(out.stderr.strip().splitlines()) == 1 and words in out.stderr, out.stderr


@pytest.mark.live
def test_the_monitors_recording_holds_what_the_monitor_saw(child_processes, zenoh_sessions, zenoh_port, tmp_path):
    session = zenoh_sessions(listen_port=zenoh_port)
    path = tmp_path / "monitor.mcap"
    monitor = child_processes(stairpilot_argv("monitor", "--robot-id", RID, "--mcap", str(path), "--duration", "4",
                                              "--zenoh-port", str(zenoh_port)), name="monitor")
    monitor.wait_for_line("ready", 60.0)
    assert wait_for_subscriber(session, keys.actuators(RID), 10.0)
    publish_all(session, 40)
    monitor.wait_until(lambda: not monitor.running, 30.0, "finished")
    assert monitor.returncode == 0, monitor.stderr_text()[-2000:]
    err = monitor.stderr_text()
    seen = re.search(r"mcap-r1: (\d+) telemetry, (\d+) events", err)
    assert seen and seen.groups() == ("40", "40"), err[-1500:]
    assert "160 message(s) recorded to" in err and "(telemetry 40, events 40, sensor frames 40, actuator commands 40)" \
        in err and "1 undecodable, 0 dropped" in err
    _msgs, counts = read_back(path)
    assert counts == {t: 40 for t in TOPICS}
