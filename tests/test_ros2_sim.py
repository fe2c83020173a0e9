"""The mock ROS 2 robot (`stairpilot sim --ros2`): what it puts on zenoh is what a Jazzy robot with
rmw_zenoh would put there, checked against rosbags' own encoder and keys written out by hand —
never against the ROS 2 driver, which must not be the yardstick of its own counterpart.

The node runs in-process (robot_agent.drivers.sim.node.run_node with Ros2Hardware) on loopback zenoh."""

from __future__ import annotations

import struct
import subprocess
import threading
import time

import numpy as np
import pytest

from robot_agent.drivers.sim import Simulator
from robot_agent.drivers.sim.messages import decode_status
from robot_agent.drivers.sim.node import run_node
from robot_agent.drivers.sim.ros2_node import NODE_NAME, Ros2Hardware
from shared import keys
from shared.proc import stairpilot_argv
from shared.profiles import load_robot, load_stairs, profiles_root

KENAF = load_robot("kenaf")
STAIRS = load_stairs("paper-30-200")
R_SPROCKET = 0.056  # m, Kenaf's [ros2] sprocket_radius_mm
JOINTS = ["left_sprocket_joint", "right_sprocket_joint", "front_flipper_joint", "rear_flipper_joint"]
EPOCH_NS = 1_700_000_000 * 1_000_000_000

pytestmark = pytest.mark.live


def store():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def key(topic: str, dds_type: str, typename: str) -> str:
    """rmw_zenoh's data key, written out: <domain>/<topic>/<pkg>::msg::dds_::<Type>_/<RIHS01 hash>."""
    return f"0/{topic}/{dds_type}/{store().hash_rihs01(typename)}"


IMU_KEY = key("imu/data", "sensor_msgs::msg::dds_::Imu_", "sensor_msgs/msg/Imu")
JS_KEY = key("joint_states", "sensor_msgs::msg::dds_::JointState_", "sensor_msgs/msg/JointState")
CMD_VEL_KEY = key("cmd_vel", "geometry_msgs::msg::dds_::Twist_", "geometry_msgs/msg/Twist")
FLIPPER_KEY = key("flipper_position_controller/commands", "std_msgs::msg::dds_::Float64MultiArray_",
                  "std_msgs/msg/Float64MultiArray")


class Recording(Ros2Hardware):
    """The mock's hardware, keeping every frame it was given to publish (the expected values)."""

    frames: list = []

    def __init__(self, *args, **kw) -> None:
        super().__init__(*args, epoch_ns=EPOCH_NS, **kw)
        Recording.frames = self.frames = []

    def publish(self, frame) -> None:
        super().publish(frame)
        self.frames.append(frame)


def expected_messages(frame):
    """(JointState, Imu) as rosbags' own classes, from the frame, with the mapping written out here."""
    ts = store()
    Time, Header = ts.types["builtin_interfaces/msg/Time"], ts.types["std_msgs/msg/Header"]
    V3, Q = ts.types["geometry_msgs/msg/Vector3"], ts.types["geometry_msgs/msg/Quaternion"]
    ns = EPOCH_NS + round(frame.stamp_s * 1e9)
    header = lambda fid: Header(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id=fid)  # noqa: E731
    js = ts.types["sensor_msgs/msg/JointState"](
        header=header(""), name=JOINTS,
        position=np.array([frame.track_left_m / R_SPROCKET, frame.track_right_m / R_SPROCKET,
                           frame.flipper_front_rad, frame.flipper_rear_rad]),  # signs +1, offsets 0
        velocity=np.array([], dtype=np.float64), effort=np.array([], dtype=np.float64))
    no_orientation = np.zeros(9)
    no_orientation[0] = -1.0  # sensor_msgs/Imu: "no orientation estimate"
    imu = ts.types["sensor_msgs/msg/Imu"](
        header=header("imu_link"), orientation=Q(x=0.0, y=0.0, z=0.0, w=1.0), orientation_covariance=no_orientation,
        angular_velocity=V3(*frame.gyro_radps), angular_velocity_covariance=np.zeros(9),
        linear_acceleration=V3(*frame.accel_mps2), linear_acceleration_covariance=np.zeros(9))
    return js, imu


@pytest.fixture
def mock_robot(zenoh_pair):
    """The mock robot running in a thread on the first session; the test talks on the second."""
    sim_side, test_side = zenoh_pair
    sim = Simulator(KENAF, STAIRS, seed=0, noise="default")
    first = sim.reset(placement="ascend")
    stop = threading.Event()
    ready = threading.Event()
    box: dict = {}
    samples: dict[str, list] = {"imu": [], "js": [], "status": []}
    test_side.declare_subscriber(IMU_KEY, lambda s: samples["imu"].append((s.payload.to_bytes(),
                                                                            s.attachment.to_bytes())))
    test_side.declare_subscriber(JS_KEY, lambda s: samples["js"].append((s.payload.to_bytes(),
                                                                          s.attachment.to_bytes())))
    test_side.declare_subscriber(keys.sim_status("mock"), lambda s: samples["status"].append(decode_status(s.payload)))
    thread = threading.Thread(target=lambda: box.setdefault("report", run_node(
        sim_side, sim, "mock", first, stop, on_ready=ready.set, hardware=Recording)), daemon=True)
    thread.start()
    assert ready.wait(10.0)
    yield sim_side, test_side, samples
    stop.set()
    thread.join(5.0)
    assert not thread.is_alive()


def wait_for(predicate, timeout_s=5.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.005)
    return True


def test_imu_and_joint_state_bytes_are_rosbags_own_at_the_imu_rate(mock_robot):
    sim_side, _test_side, samples = mock_robot
    t0 = time.monotonic()
    assert wait_for(lambda: len(samples["imu"]) >= 200, 5.0)
    rate = len(samples["imu"]) / (time.monotonic() - t0)
    assert 150 < rate < 250  # 200 Hz, real time (a loaded machine stretches it)
    frames = list(Recording.frames)
    ts = store()
    by_stamp = {round(f.stamp_s * 1e9): f for f in frames}
    checked = 0
    for (js_cdr, js_att), (imu_cdr, imu_att) in zip(list(samples["js"])[:100], list(samples["imu"])[:100]):
        imu = ts.deserialize_cdr(imu_cdr, "sensor_msgs/msg/Imu")
        ns = imu.header.stamp.sec * 10**9 + imu.header.stamp.nanosec - EPOCH_NS
        frame = by_stamp[ns]
        want_js, want_imu = expected_messages(frame)
        assert imu_cdr == bytes(ts.serialize_cdr(want_imu, "sensor_msgs/msg/Imu"))
        assert js_cdr == bytes(ts.serialize_cdr(want_js, "sensor_msgs/msg/JointState"))  # same instant, same order
        for att, seq_of in ((imu_att, "imu"), (js_att, "js")):
            seq, stamp_ns, gid_len = struct.unpack_from("<qqB", att)
            assert len(att) == 33 and gid_len == 16 and abs(stamp_ns - time.time_ns()) < 60 * 10**9
        checked += 1
    assert checked == 100
    imu_seqs = [struct.unpack_from("<q", a)[0] for _c, a in samples["imu"][:100]]
    assert imu_seqs == list(range(imu_seqs[0], imu_seqs[0] + 100))
    assert samples["imu"][0][1][17:] != samples["js"][0][1][17:]  # one GID per publisher
    # its node and publishers in the ROS graph, subscriptions to the two command topics
    zid = str(sim_side.info.zid())
    tokens = sorted(str(r.ok.key_expr) for r in sim_side.liveliness().get(f"@ros2_lv/0/{zid}/**", timeout=2.0)
                    if r.ok)
    assert f"@ros2_lv/0/{zid}/0/0/NN/%/%/{NODE_NAME}" in tokens
    assert sorted(t.split("/")[5] for t in tokens) == ["MP", "MP", "MS", "MS", "NN"]


def test_it_drives_on_cmd_vel_and_servos_on_the_flipper_array_and_refuses_garbage(mock_robot):
    _sim_side, test_side, samples = mock_robot
    ts = store()
    Twist, V3 = ts.types["geometry_msgs/msg/Twist"], ts.types["geometry_msgs/msg/Vector3"]
    Arr, Layout = ts.types["std_msgs/msg/Float64MultiArray"], ts.types["std_msgs/msg/MultiArrayLayout"]
    twist = bytes(ts.serialize_cdr(Twist(linear=V3(0.05, 0.0, 0.0), angular=V3(0.0, 0.0, 0.0)),
                                   "geometry_msgs/msg/Twist"))
    flippers = bytes(ts.serialize_cdr(Arr(layout=Layout(dim=[], data_offset=0), data=np.array([0.6, 0.3])),
                                      "std_msgs/msg/Float64MultiArray"))
    cmd_vel, flipper = test_side.declare_publisher(CMD_VEL_KEY), test_side.declare_publisher(FLIPPER_KEY)
    time.sleep(0.3)
    for _ in range(200):  # 1 s of commands at 200 Hz
        cmd_vel.put(twist, attachment=struct.pack("<qqB", 1, 0, 16) + bytes(16))
        flipper.put(flippers)
        time.sleep(0.005)
    cmd_vel.put(b"\x00\x01\x00\x00 not a Twist")
    time.sleep(0.6)  # the status (every 0.5 s) says what the gate did
    status = samples["status"][-1]
    assert status.commands_valid >= 300 and status.commands_refused == 1
    assert "geometry_msgs/msg/Twist" in status.last_refusal
    frames = list(Recording.frames)
    moved = frames[-1].track_left_m - frames[0].track_left_m
    # 0.05 m/s for the 1-1.5 s of commands plus the watchdog's 0.2 s after the last one (encoder slip ±2 %)
    assert 0.05 * 1.0 < moved < 0.05 * 2.5
    a, b = frames[-250], frames[-150]  # 0.5 s inside the driven time (commands, then the watchdog's 0.2 s)
    speed = (b.track_left_m - a.track_left_m) / (b.stamp_s - a.stamp_s)
    assert speed == pytest.approx(0.05, rel=0.1)  # the belt ran at the Twist's linear.x
    # from the folded start (165°) toward 0.6 rad at the servo's 60 °/s
    assert abs(frames[-1].flipper_front_rad - 0.6) < abs(frames[0].flipper_front_rad - 0.6) - 1.0
    assert abs(frames[-1].flipper_rear_rad - 0.3) < abs(frames[0].flipper_rear_rad - 0.3) - 1.0


def test_sim_ros2_refuses_a_profile_without_ros2_in_one_line(tmp_path):
    text = (profiles_root() / "robots" / "kenaf.toml").read_text(encoding="utf-8")
    path = tmp_path / "bare.toml"
    path.write_text(text.split("\n[ros2]", 1)[0] + "\n", encoding="utf-8")
    out = subprocess.run(stairpilot_argv("sim", "--ros2", "--robot", str(path), "--stairs", "paper-30-200",
                                         "--zenoh-port", "1"), capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and len(out.stderr.strip().splitlines()) == 1
    assert "has no [ros2] table" in out.stderr
