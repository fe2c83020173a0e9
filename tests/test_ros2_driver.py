"""The ROS 2 driver (`stairpilot driver ros2`): its pure bridge by bytes and ticks, then the node
in-process on loopback zenoh against a fake robot (rmw_zenoh keys, attachments, tokens).

Expected bytes and keys are built with rosbags' own typestore and by hand, not with the
driver's helpers; Kenaf's [ros2] table: tread 330 mm, sprocket radius 56 mm, signs +1."""

from __future__ import annotations

import math
import struct
import subprocess
import threading
import time

import msgspec
import pytest

from robot_agent.drivers.gate import CommandGate, CommandLimits
from robot_agent.drivers.ros2 import mapping as M
from robot_agent.drivers.ros2.node import STOP_BURST_S, Bridge, SequenceWatch, StopBurst, frame_payload, run_driver
from robot_agent.drivers.pairing import AgentPairing
from robot_agent.drivers.ros2.rmw import RmwNode
from shared import keys
from shared.messages import ActuatorCommand, SensorFrame, WireError
from shared.proc import stairpilot_argv
from shared.profiles import load_robot, profiles_root
from shared.ros2 import types as T
from shared.ros2.rmw_zenoh import Attachment, Gid
from shared.security.hwlink import ActuatorSigner
from shared.wire import decode, encode

KENAF = load_robot("kenaf")
MAP = M.require_mapping(KENAF)
T0 = 1_700_000_000 * 1_000_000_000  # an epoch-like ROS stamp, ns
MS = 1_000_000
JOINTS = ["left_sprocket_joint", "right_sprocket_joint", "front_flipper_joint", "rear_flipper_joint"]
TIMEOUT_TICKS = round(KENAF.supervisor.driver_command_timeout / 0.001)  # the profile's 0.2 s of 1 ms ticks, as the node
RID = "drv-unit"
AGENT = ActuatorSigner(RID)  # the agent this driver is paired with: it signs what it sends


class FakeAgent:
    """What the agent does towards its driver: a pairing token, and signed actuator commands."""

    def __init__(self, session, robot_id: str) -> None:
        self.signer = ActuatorSigner(robot_id)
        self.token = session.liveliness().declare_token(self.signer.token_key)
        self.pub = session.declare_publisher(keys.actuators(robot_id))

    def put(self, payload: bytes) -> None:
        self.pub.put(payload, attachment=self.signer.sign(payload))

    def undeclare(self) -> None:
        self.pub.undeclare()
        self.token.undeclare()


def paired_bridge(robot=KENAF, mapping=MAP) -> Bridge:
    """A bridge whose gate has seen AGENT's pairing token (as a live driver would)."""
    b = Bridge(robot, mapping, TIMEOUT_TICKS, RID)
    assert "paired with" in b.gate.token(AGENT.token_key, True)
    return b


def offer(b: Bridge, payload: bytes, tick: int) -> str | None:
    """``payload`` as the paired agent sends it: signed, in the attachment."""
    return b.on_command(payload, tick, AGENT.sign(payload))


def rosbags_store():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def imu_bytes(stamp_ns: int, accel=(0.1, -0.2, 9.81), gyro=(0.01, 0.02, -0.03)) -> bytes:
    return bytes(T.typestore().serialize_cdr(T.imu(stamp_ns, accel, gyro), T.IMU))


def js_bytes(stamp_ns: int, positions=(1.0, 2.0, 0.5, -0.25), names=JOINTS) -> bytes:
    return bytes(T.typestore().serialize_cdr(T.joint_state(stamp_ns, names, positions), T.JOINT_STATE))


def attachment(seq: int, gid: bytes = b"\x07" * 16) -> bytes:
    return struct.pack("<qqB", seq, T0, 16) + gid


def command(left=0.0, right=None, front=0.3, rear=-0.2, seq=1) -> ActuatorCommand:
    return ActuatorCommand(seq=seq, stamp_s=1.0, track_left_mps=left, track_right_mps=left if right is None else right,
                           flipper_front_rad=front, flipper_rear_rad=rear)


# ---------------------------------------------------------------- the gate, for commands a driver builds


def test_the_gate_judges_a_built_command_by_its_values_as_it_judges_a_payload():
    gate = CommandGate(CommandLimits.of(KENAF), 10, AgentPairing(RID))  # built commands: no agent signs them
    assert gate.offer_command(command(0.05), 1) is None and not gate.stopped(1)
    reason = gate.offer_command(command(math.nan), 2)
    assert reason is not None and "track_left_mps" in reason and "finite" in reason
    assert "out of range" in gate.offer_command(command(0.9), 3)
    assert "flipper_front_rad" in gate.offer_command(command(front=math.radians(171)), 4)
    assert gate.refuse("a Twist that does not decode") == "a Twist that does not decode"
    assert (gate.valid, gate.refused) == (1, 4)
    assert gate.command_for(5, 0.0, (0.0, 0.0)) == command(0.05)  # the last valid one stays in force


# ---------------------------------------------------------------- the bridge: sensors


def test_an_imu_sample_and_the_joint_state_of_its_instant_become_one_frame():
    b = paired_bridge()
    b.on_joint_state(js_bytes(T0), attachment(1))
    frame = b.on_imu(imu_bytes(T0), attachment(1))
    assert frame is not None and frame.seq == 0
    assert abs(frame.stamp_s - T0 / 1e9) < 1e-6
    assert frame.accel_mps2 == (0.1, -0.2, 9.81) and frame.gyro_radps == (0.01, 0.02, -0.03)
    assert (frame.track_left_m, frame.track_right_m) == (0.0, 0.0)  # belt travel counts from the first frame
    assert (frame.flipper_front_rad, frame.flipper_rear_rad) == (0.5, -0.25)
    b.on_joint_state(js_bytes(T0 + 5 * MS, (1.5, 2.0, 0.5, -0.25)), attachment(2))
    frame = b.on_imu(imu_bytes(T0 + 5 * MS), attachment(2))
    assert frame.seq == 1 and frame.track_left_m == pytest.approx(0.5 * 0.056)  # 0.5 rad × 56 mm
    assert b.counts.frames == 2 and b.counts.frames_nonfinite == 0 and b.counts.attachment_errors == 0


def test_undecodable_messages_are_counted_and_make_no_frame():
    b = paired_bridge()
    assert b.on_imu(b"\x00\x01\x00\x00\x01", attachment(1)) is None
    b.on_joint_state(b"garbage", attachment(1))
    assert (b.counts.imu_decode_errors, b.counts.joint_state_decode_errors, b.counts.frames) == (1, 1, 0)
    assert "sensor_msgs/msg/JointState" in b.last_error and "\n" not in b.last_error


def test_frames_wait_for_the_first_joint_state_then_a_missing_one_is_nan_never_guessed():
    b = paired_bridge()
    # at the start the IMU often comes first: nothing is sent (a NaN would latch a hold at once)
    assert b.on_imu(imu_bytes(T0), None) is None and b.on_imu(imu_bytes(T0 + 5 * MS), None) is None
    assert b.counts.frames_held_back == 2 and not b.started
    assert b.why_no_frame() == "no JointState has arrived on /joint_states"
    b.on_joint_state(js_bytes(T0 + 10 * MS, names=["left_sprocket_joint", "front_flipper_joint"]), None)
    assert b.on_imu(imu_bytes(T0 + 10 * MS), None) is None
    assert "has no joint right_sprocket_joint, rear_flipper_joint" in b.why_no_frame()
    b.on_joint_state(js_bytes(T0 + 15 * MS), None)
    first = b.on_imu(imu_bytes(T0 + 15 * MS), None)
    assert first is not None and first.seq == 0 and b.started  # seq counts the frames sent
    # then the joint states stop: 25 ms later (limit 20 ms) the readings are NaN, and sent
    frame = b.on_imu(imu_bytes(T0 + 40 * MS), None)
    assert frame.seq == 1 and math.isnan(frame.track_left_m) and math.isnan(frame.flipper_front_rad)
    assert b.counts.frames_nonfinite == 1 and b.counts.attachment_errors == 7  # 5 IMU + 2 joint states without one: used anyway
    with pytest.raises(WireError):
        encode(frame)
    sent = frame_payload(frame)  # the contract: NaN sent with a plain msgpack encoder
    back = msgspec.msgpack.decode(sent, type=SensorFrame)
    assert math.isnan(back.flipper_front_rad) and back.accel_mps2 == frame.accel_mps2
    with pytest.raises(WireError) as err:
        decode(sent, SensorFrame)
    assert err.value.kind == "nonfinite"  # what the agent's inbox passes on so the supervisor holds


def test_gaps_in_the_attachment_sequence_count_as_lost_samples_per_publisher():
    watch = SequenceWatch()
    for seq in (1, 2, 5, 6):  # 3 and 4 never arrived
        watch.see(Attachment.decode(attachment(seq)))
    watch.see(Attachment.decode(attachment(1, b"\x08" * 16)))  # another publisher: its own count
    watch.see(Attachment.decode(attachment(1)))  # the first one restarted: no gap
    assert watch.lost == 2
    b = paired_bridge()
    for i, seq in enumerate((1, 2, 4)):
        b.on_joint_state(js_bytes(T0 + i * 5 * MS), attachment(seq))
        b.on_imu(imu_bytes(T0 + i * 5 * MS), attachment(seq))
    assert b.counts.imu_lost == 1 and b.counts.imu_received == 3


# ---------------------------------------------------------------- the bridge: commands


def decoded(cdr: bytes, typename: str):
    """With rosbags' own Jazzy store, not the driver's."""
    return rosbags_store().deserialize_cdr(cdr, typename)


def test_a_valid_command_becomes_a_twist_and_a_flipper_array():
    b = paired_bridge()
    assert offer(b, encode(command(0.04, 0.06, 0.3, -0.2)), 10) is None
    msgs = dict(b.messages_for(b.command_for(10), 0))
    tw = decoded(msgs["cmd_vel"], "geometry_msgs/msg/Twist")
    assert tw.linear.x == pytest.approx(0.05) and tw.angular.z == pytest.approx(0.02 / 0.33)
    arr = decoded(msgs["flipper"], "std_msgs/msg/Float64MultiArray")
    assert list(arr.data) == [0.3, -0.2] and list(arr.layout.dim) == []


def test_a_refused_command_changes_nothing():
    b = paired_bridge()
    assert offer(b, encode(command(0.05)), 1) is None
    assert "out of range" in offer(b, msgspec.msgpack.encode(command(2.0, seq=2)), 2)
    assert "ActuatorCommand" in offer(b, b"\x00junk", 3)
    assert b.command_for(4) == command(0.05) and b.gate.refused == 2


def test_when_commands_stop_the_tracks_stop_and_the_flippers_hold_where_measured():
    b = paired_bridge()
    # before any frame: a zero Twist only (no angle to hold the flippers at)
    stop = b.command_for(0)
    assert stop.track_left_mps == 0.0 and [w for w, _ in b.messages_for(stop, 0)] == ["cmd_vel"]
    b.on_joint_state(js_bytes(T0), None)
    b.on_imu(imu_bytes(T0), None)  # flippers measured at 0.5, -0.25 rad
    assert offer(b, encode(command(0.05)), 100) is None
    assert b.command_for(100 + TIMEOUT_TICKS - 1) == command(0.05)  # still fresh
    stop = b.command_for(100 + TIMEOUT_TICKS)
    assert (stop.track_left_mps, stop.track_right_mps) == (0.0, 0.0)
    assert (stop.flipper_front_rad, stop.flipper_rear_rad) == (0.5, -0.25)
    msgs = dict(b.messages_for(stop, 0))
    assert decoded(msgs["cmd_vel"], "geometry_msgs/msg/Twist").linear.x == 0.0
    assert list(decoded(msgs["flipper"], "std_msgs/msg/Float64MultiArray").data) == [0.5, -0.25]


def test_the_stop_is_sent_at_once_then_every_repeat_for_the_burst_then_never():
    burst = StopBurst(repeat_ticks=100, burst_ticks=1000)
    due = [t for t in range(0, 3000, 5) if burst.due(t, True)]
    assert due == list(range(0, 1001, 100))
    assert not burst.due(3000, False)  # commands came back ...
    assert burst.due(3005, True)  # ... and stopped again: a new burst at once


def test_twist_stamped_and_joint_trajectory_profiles(tmp_path):
    text = (profiles_root() / "robots" / "kenaf.toml").read_text(encoding="utf-8")
    text = text.replace('cmd_vel_type = "twist"', 'cmd_vel_type = "twist_stamped"')
    text = text.replace('flipper_command_type = "float64_multi_array"', 'flipper_command_type = "joint_trajectory"')
    path = tmp_path / "stamped.toml"
    path.write_text(text, encoding="utf-8")
    robot = load_robot(path)
    b = paired_bridge(robot, M.require_mapping(robot))
    offer(b, encode(command(0.05)), 1)
    msgs = dict(b.messages_for(b.command_for(1), T0))
    tws = decoded(msgs["cmd_vel"], "geometry_msgs/msg/TwistStamped")
    assert tws.twist.linear.x == pytest.approx(0.05) and tws.header.frame_id == "base_link"
    assert (tws.header.stamp.sec, tws.header.stamp.nanosec) == (T0 // 10**9, 0)
    traj = decoded(msgs["flipper"], "trajectory_msgs/msg/JointTrajectory")
    assert list(traj.joint_names) == ["front_flipper_joint", "rear_flipper_joint"]
    assert list(traj.points[0].positions) == [0.3, -0.2]


# ---------------------------------------------------------------- the CLI


def test_the_driver_refuses_a_profile_without_ros2_in_one_line(tmp_path):
    text = (profiles_root() / "robots" / "kenaf.toml").read_text(encoding="utf-8")
    path = tmp_path / "bare.toml"
    path.write_text(text.split("\n[ros2]", 1)[0] + "\n", encoding="utf-8")
    out = subprocess.run(stairpilot_argv("driver", "ros2", "--robot", str(path), "--zenoh-port", "1"),
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    assert out.stderr.strip().splitlines() == [
        "stairpilot driver: error: robot profile 'kenaf' has no [ros2] table; the ROS 2 driver needs one "
        "(topics, joint names, signs, offsets, sprocket radius, tread: docs/ros2.md)"]


@pytest.mark.parametrize(("args", "words"), [
    (["ros1"], "driver kind must be one of ros2"),
    (["ros2", "--ros-domain", "233"], "--ros-domain must be a whole number 0-232"),
    (["ros2", "--namespace", "robot1"], "--namespace must be '/' or an absolute ROS 2 namespace"),
    (["ros2", "--robot-id", "a b"], "--robot-id: robot id 'a b' is not allowed"),
])
def test_bad_flags_are_one_line_exit_2(args, words):
    out = subprocess.run(stairpilot_argv("driver", *args), capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and len(out.stderr.strip().splitlines()) == 1 and words in out.stderr


# ---------------------------------------------------------------- the node, in-process, on loopback


class FakeRobot:
    """A ROS 2 robot's side: Imu and JointState published with rmw_zenoh's attachment,
    cmd_vel and the flipper command recorded as raw samples (bytes, attachment, arrival)."""

    def __init__(self, session) -> None:
        self.node = RmwNode(session, MAP.domain_id, "fake_robot")
        self.js = self.node.publisher(MAP.joint_states_topic, T.JOINT_STATE)
        self.imu = self.node.publisher(MAP.imu_topic, T.IMU)
        self.samples: dict[str, list[tuple[bytes, bytes, float]]] = {"cmd_vel": [], "flipper": []}
        h = rosbags_store().hash_rihs01
        # the data keys written out here, not taken from the driver: <domain>/<topic>/<dds type>/<hash>
        for which, key in (
            ("cmd_vel", f"0/cmd_vel/geometry_msgs::msg::dds_::Twist_/{h('geometry_msgs/msg/Twist')}"),
            ("flipper", "0/flipper_position_controller/commands/std_msgs::msg::dds_::Float64MultiArray_/"
                        f"{h('std_msgs/msg/Float64MultiArray')}"),
        ):
            session.declare_subscriber(key, self._recorder(which))

    def wait_for_the_driver(self, session) -> None:
        """Until the driver's two subscriptions are known here (else the first samples go nowhere)."""
        from shared.discovery import wait_for_subscriber

        for pub in (self.js, self.imu):
            assert wait_for_subscriber(session, pub.key, 5.0)

    def _recorder(self, which):
        def on_sample(s):
            self.samples[which].append((s.payload.to_bytes(), s.attachment.to_bytes(), time.monotonic()))
        return on_sample

    def send(self, stamp_ns: int, positions=(0.0, 0.0, 0.4, -0.1)) -> None:
        self.js.put(js_bytes(stamp_ns, positions))
        self.imu.put(imu_bytes(stamp_ns))


def wait_for(predicate, timeout_s=5.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.005)
    return True


@pytest.fixture
def driver_in_process(zenoh_pair):
    """(robot side session, agent side session, the ready line, stop() -> NodeReport)."""
    robot_side, agent_side = zenoh_pair
    stop = threading.Event()
    ready: list[str] = []
    box: dict = {}
    thread = threading.Thread(target=lambda: box.setdefault("report", run_driver(
        robot_side, KENAF, MAP, "drv-test", stop, on_ready=ready.append)), daemon=True)
    thread.start()
    assert wait_for(lambda: ready, 10.0)

    def stop_and_report():
        stop.set()
        thread.join(5.0)
        assert not thread.is_alive()
        return box["report"]

    yield robot_side, agent_side, ready[0], stop_and_report
    stop_and_report()


@pytest.mark.live
def test_the_node_announces_itself_and_bridges_both_ways(driver_in_process):
    robot_side, agent_side, ready, _stop = driver_in_process
    zid = str(robot_side.info.zid())
    assert f"node /stairpilot_driver in domain 0 (zenoh session {zid})" in ready
    # the ROS graph: one node, two subscriptions, two publishers, as rmw_zenoh's graph cache reads them
    tokens = {str(r.ok.key_expr) for r in agent_side.liveliness().get("@ros2_lv/0/**", timeout=2.0) if r.ok}
    mine = sorted(t for t in tokens if f"/{zid}/" in t)
    kinds = sorted(t.split("/")[5] for t in mine)
    assert kinds == ["MP", "MP", "MS", "MS", "NN"], mine
    assert f"@ros2_lv/0/{zid}/0/0/NN/%/%/stairpilot_driver" in mine
    assert any("/MS/%/%/stairpilot_driver/%imu%data/sensor_msgs::msg::dds_::Imu_/RIHS01_7d9a00ff" in t
               and t.endswith("/2::,5:,:,:,,") for t in mine)  # best effort, keep last 5: SENSOR_QOS
    cmd_vel_token = next(t for t in mine if "/MP/" in t and "%cmd_vel" in t)

    robot = FakeRobot(agent_side)
    frames: list[SensorFrame] = []
    agent_side.declare_subscriber(keys.sensors("drv-test"), lambda s: frames.append(decode(s.payload, SensorFrame)))
    robot.wait_for_the_driver(agent_side)
    for i in range(20):
        robot.send(T0 + i * 5 * MS)
        time.sleep(0.005)
    # the very first Imu may overtake the first JointState (two keys: no order between them): held back
    assert wait_for(lambda: len(frames) >= 19) and len(frames) <= 20, len(frames)
    assert [f.seq for f in frames] == list(range(len(frames)))
    assert abs(frames[-1].stamp_s - (T0 + 19 * 5 * MS) / 1e9) < 1e-6
    assert (frames[-1].flipper_front_rad, frames[-1].flipper_rear_rad) == (0.4, -0.1)

    # a command: at once a Twist and a flipper array, each with rmw_zenoh's attachment
    time.sleep(STOP_BURST_S + 0.1)  # the driver's start-up stop burst (zero Twists) is over
    startup_stops = len(robot.samples["cmd_vel"])
    pub = FakeAgent(agent_side, "drv-test")
    time.sleep(0.1)  # its pairing token reaches the driver
    t_sent = time.monotonic()
    pub.put(encode(command(0.04, 0.06, 0.3, -0.2)))
    assert wait_for(lambda: len(robot.samples["flipper"]) > 0 and len(robot.samples["cmd_vel"]) > startup_stops)
    cdr, att, arrived = robot.samples["cmd_vel"][startup_stops]
    assert arrived - t_sent < 0.1
    tw = decoded(cdr, "geometry_msgs/msg/Twist")
    assert tw.linear.x == pytest.approx(0.05) and tw.angular.z == pytest.approx(0.02 / 0.33)
    seq, stamp_ns, gid_len = struct.unpack_from("<qqB", att)
    assert len(att) == 33 and gid_len == 16 and seq >= 1
    seqs = [struct.unpack_from("<q", a)[0] for _c, a, _t in robot.samples["cmd_vel"]]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))  # +1 every sample (from 1 at the driver's start)
    assert abs(stamp_ns - time.time_ns()) < 5 * 10**9
    assert att[17:] == Gid.for_token(cmd_vel_token).value
    # commands stop: the profile's command timeout (0.2 s) later a zero Twist, flippers held at the
    # measured 0.4 / -0.1 rad
    n = len(robot.samples["cmd_vel"])
    assert wait_for(lambda: len(robot.samples["cmd_vel"]) > n, 2.0)
    stop_cdr, _att, stop_at = robot.samples["cmd_vel"][n]
    timeout_s = KENAF.supervisor.driver_command_timeout
    assert timeout_s - 0.05 < stop_at - t_sent < timeout_s + 0.2
    assert decoded(stop_cdr, "geometry_msgs/msg/Twist").linear.x == 0.0
    assert wait_for(lambda: len(robot.samples["flipper"]) > 1)
    assert list(decoded(robot.samples["flipper"][-1][0], "std_msgs/msg/Float64MultiArray").data) == [0.4, -0.1]
    pub.undeclare()
    robot.node.close()


@pytest.mark.live
def test_the_report_counts_what_arrived_and_what_did_not_decode(driver_in_process):
    _robot_side, agent_side, _ready, stop = driver_in_process
    robot = FakeRobot(agent_side)
    robot.wait_for_the_driver(agent_side)
    for i in range(10):  # at the robot's rate (zenoh does not order samples of two keys for us)
        robot.send(T0 + i * 5 * MS)
        time.sleep(0.005)
    robot.imu.put(b"\x00\x01\x00\x00 not an Imu")
    robot.imu.put(imu_bytes(T0 + 9 * 5 * MS))  # its stamp does not advance: dropped, counted
    time.sleep(0.5)
    report = stop()
    robot.node.close()
    c = report.counts
    assert (c["imu_received"], c["imu_decode_errors"], c["imu_stamps_not_advancing"]) == (12, 1, 1)
    # the very first Imu may overtake the first JointState (two keys: no order between them): held back
    assert c["frames_published"] + c["frames_held_back"] == 10 and c["frames_held_back"] <= 1
    assert (c["joint_states_received"], c["imu_lost"], c["attachment_errors"]) == (10, 0, 0)
    line = report.line()
    assert "imu decode errors 1" in line and f"frames published {c['frames_published']}" in line and "\n" not in line


def test_an_imu_sample_ahead_of_its_joint_state_waits_for_it_briefly(driver_in_process):
    """zenoh runs the two keys' callbacks on more than one thread, so a joint state can come after
    the IMU sample of its instant; a sample with no young-enough joint state waits MERGE_WAIT_S."""
    from robot_agent.drivers.ros2.node import MERGE_WAIT_S

    _robot_side, agent_side, _ready, stop = driver_in_process
    robot = FakeRobot(agent_side)
    robot.wait_for_the_driver(agent_side)
    frames: list[SensorFrame] = []
    agent_side.declare_subscriber(keys.sensors("drv-test"),
                                  lambda s: frames.append(msgspec.msgpack.decode(s.payload.to_bytes(), type=SensorFrame)))
    for i in range(5):
        robot.send(T0 + i * 5 * MS)
        time.sleep(0.005)
    assert wait_for(lambda: len(frames) >= 4)
    t1 = T0 + 100 * MS  # 80 ms after the last joint state: too old for this sample (limit 20 ms)
    robot.imu.put(imu_bytes(t1))
    time.sleep(MERGE_WAIT_S / 4)
    robot.js.put(js_bytes(t1, (0.0, 0.0, 0.7, -0.1)))
    assert wait_for(lambda: frames and abs(frames[-1].stamp_s - t1 / 1e9) < 1e-6)
    assert frames[-1].flipper_front_rad == 0.7  # paired with the joint state that came after it
    robot.imu.put(imu_bytes(t1 + 100 * MS))  # and no joint state at all: NaN, after the wait
    assert wait_for(lambda: math.isnan(frames[-1].flipper_front_rad))
    report = stop()
    robot.node.close()
    assert report.counts["frames_waited_for_joints"] == 2 and report.counts["frames_nonfinite"] == 1


# docs/ros2.md's robot.json5, with this test's port for rmw_zenohd's 7447
ROBOT_JSON5 = """{
  mode: "peer",
  connect: { endpoints: ["tcp/127.0.0.1:%d"] },  // the robot's zenoh router (rmw_zenohd)
  listen: { endpoints: ["tcp/127.0.0.1:0"] },
  scouting: { multicast: { enabled: false }, gossip: { enabled: true } },
}
"""


@pytest.mark.live
def test_through_a_router_as_rmw_zenohd_with_the_documented_config(zenoh_port, tmp_path):
    """ROS 2 nodes with rmw_zenoh are peers of the robot's router (rmw_zenohd, tcp/7447); the driver
    and the agent join them with the config file of docs/ros2.md. Here a Python session in router
    mode stands in for rmw_zenohd."""
    from shared.zenoh_config import load_config_file, make_config, open_session

    path = tmp_path / "robot.json5"
    path.write_text(ROBOT_JSON5 % zenoh_port, encoding="utf-8")
    router = open_session(make_config(listen_port=zenoh_port, mode="router"))
    sessions = [open_session(load_config_file(path)) for _ in range(3)]  # driver, robot, agent
    driver_s, robot_s, agent_s = sessions
    stop = threading.Event()
    ready: list[str] = []
    thread = threading.Thread(target=run_driver, args=(driver_s, KENAF, MAP, "via-router", stop),
                              kwargs={"on_ready": ready.append}, daemon=True)
    try:
        thread.start()
        assert wait_for(lambda: ready, 10.0)
        robot = FakeRobot(robot_s)
        robot.wait_for_the_driver(robot_s)
        frames: list[SensorFrame] = []
        agent_s.declare_subscriber(keys.sensors("via-router"), lambda s: frames.append(decode(s.payload, SensorFrame)))
        time.sleep(0.3)
        for i in range(10):
            robot.send(T0 + i * 5 * MS)
            time.sleep(0.005)
        assert wait_for(lambda: len(frames) >= 9), len(frames)
        time.sleep(STOP_BURST_S)  # the start-up stops are over
        n = len(robot.samples["cmd_vel"])
        agent = FakeAgent(agent_s, "via-router")
        time.sleep(0.3)  # its pairing token reaches the driver (through the router)
        agent.put(encode(command(0.1)))
        assert wait_for(lambda: len(robot.samples["cmd_vel"]) > n)
        assert decoded(robot.samples["cmd_vel"][n][0], "geometry_msgs/msg/Twist").linear.x == pytest.approx(0.1)
        robot.node.close()
    finally:
        stop.set()
        thread.join(5.0)
        for s in (*sessions, router):
            s.close()


def test_the_driver_runs_on_a_robot_without_the_simulator():
    """It runs on a real robot: its modules load neither the mock robot nor pymunk, textual or the console."""
    import sys

    code = ("import sys, shared.cli, robot_agent.drivers.ros2.cli, robot_agent.drivers.ros2.node; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('pymunk', 'textual', 'console') "
            "or m.startswith('robot_agent.drivers.sim')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and out.stdout.strip() == "[]", out.stdout + out.stderr


@pytest.mark.live
def test_the_driver_sends_a_last_stop_when_it_exits(driver_in_process):
    _robot_side, agent_side, _ready, stop = driver_in_process
    robot = FakeRobot(agent_side)
    robot.wait_for_the_driver(agent_side)
    for i in range(5):
        robot.send(T0 + i * 5 * MS, (0.0, 0.0, 0.4, -0.1))
        time.sleep(0.005)
    pub = FakeAgent(agent_side, "drv-test")
    time.sleep(STOP_BURST_S + 0.1)
    pub.put(encode(command(0.1)))
    assert wait_for(lambda: robot.samples["cmd_vel"] and decoded(robot.samples["cmd_vel"][-1][0],
                                                                 "geometry_msgs/msg/Twist").linear.x > 0)
    n = len(robot.samples["cmd_vel"])
    report = stop()
    assert wait_for(lambda: len(robot.samples["cmd_vel"]) > n, 2.0)
    assert decoded(robot.samples["cmd_vel"][-1][0], "geometry_msgs/msg/Twist").linear.x == 0.0
    assert list(decoded(robot.samples["flipper"][-1][0], "std_msgs/msg/Float64MultiArray").data) == [0.4, -0.1]
    assert report.counts["stops_published"] >= 1
    pub.undeclare()
    robot.node.close()
