"""ROS 2 codec: rosbags' types and CDR, rmw_zenoh's keys, tokens and attachments.

Golden values come from outside the code under test:
* type hashes: what Jazzy systems print in `ros2 topic info -v` (and, for
  std_msgs/String, rmw_zenoh's docs/design.md);
* key expressions and liveliness tokens: the examples of rmw_zenoh's
  docs/design.md (rolling, 2025), copied verbatim;
* CDR and attachment bytes: written out by hand from the encoding rules.
"""

from __future__ import annotations

import math
import random
import struct

import numpy as np
import pytest

from shared.ros2 import cdr
from shared.ros2 import rmw_zenoh as rz
from shared.ros2 import types as T
from shared.ros2.names import fully_qualified, is_namespace, is_node_name, is_topic_name

# ---------------------------------------------------------------- published RIHS01 hashes

# Printed by `ros2 topic info -v` on Jazzy (geometry_msgs 5.3, sensor_msgs 5.3,
# std_msgs 5.3, trajectory_msgs 5.3); String also in rmw_zenoh docs/design.md.
PUBLISHED_HASHES = {
    "geometry_msgs/msg/Twist": "RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a",
    "sensor_msgs/msg/Imu": "RIHS01_7d9a00ff131080897a5ec7e26e315954b8eae3353c3f995c55faf71574000b5b",
    "sensor_msgs/msg/JointState": "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e",
    "std_msgs/msg/Float64MultiArray": "RIHS01_1025ddc6b9552d191f89ef1a8d2f60f3d373e28b283d8891ddcc974e8c55397f",
    "trajectory_msgs/msg/JointTrajectory": "RIHS01_179b33eba59d676f6d967ac71fe35e7ca2f64b2f3928f4a018cec115e213796e",
    "std_msgs/msg/String": "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18",
    "builtin_interfaces/msg/Time": "RIHS01_b106235e25a4c5ed35098aa0a61a3ee9c9b18d197f398b0e4206cea9acf9c197",
}

STRING_HASH = PUBLISHED_HASHES["std_msgs/msg/String"]
# design.md's add_two_ints service examples (a service hash: not computed here, only carried)
ADD_TWO_INTS_HASH = "RIHS01_e118de6bf5eeb66a2491b5bda11202e7b68f198d6f67922cf30364858239c81a"


@pytest.mark.parametrize(("typename", "published"), sorted(PUBLISHED_HASHES.items()))
def test_rihs01_hash_equals_the_published_one(typename, published):
    assert T.type_hash(typename) == published


def test_the_types_the_driver_uses_are_the_published_ones():
    # the constants point at the hashed types, not at look-alikes
    for name in (T.TWIST, T.IMU, T.JOINT_STATE, T.FLOAT64_MULTI_ARRAY, T.JOINT_TRAJECTORY):
        assert T.type_hash(name) == PUBLISHED_HASHES[name]


def test_stairpilot_types_have_well_formed_distinct_hashes():
    hashes = {name: T.type_hash(name) for name in T.STAIRPILOT_TYPES}
    for h in hashes.values():
        assert h.startswith("RIHS01_") and len(h) == 7 + 64
        int(h[7:], 16)
    assert len(set(hashes.values())) == len(hashes)


def test_unknown_type_is_a_clear_error():
    with pytest.raises(KeyError, match="no ROS 2 jazzy message type 'nope_msgs/msg/Nope'"):
        T.type_hash("nope_msgs/msg/Nope")


# ---------------------------------------------------------------- CDR: hand-written bytes

CDR_HEADER = bytes.fromhex("00010000")


def test_twist_cdr_bytes_by_hand():
    # Twist = 2 × Vector3 = six float64, little-endian, after the 4-byte header
    msg = T.twist(0.05, 0.02 / 0.33)
    expected = CDR_HEADER + struct.pack("<6d", 0.05, 0.0, 0.0, 0.0, 0.0, 0.02 / 0.33)
    assert cdr.serialize(msg) == expected
    back = cdr.deserialize(expected, T.TWIST)
    assert back.linear.x == 0.05 and back.angular.z == 0.02 / 0.33


def test_joint_state_cdr_bytes_by_hand():
    # header.stamp 1.5 s, frame_id "", names "a" "bc", positions 1.0 2.0, no velocity/effort
    msg = T.joint_state(1_500_000_000, ["a", "bc"], [1.0, 2.0])
    expected = CDR_HEADER + bytes.fromhex(
        "01000000"  # stamp.sec = 1 (int32)
        "0065cd1d"  # stamp.nanosec = 500_000_000 (uint32)
        "01000000" "00" "000000"  # frame_id: length 1 (the NUL), NUL, pad to 4
        "02000000"  # 2 names
        "02000000" "6100" "0000"  # "a": length 2, 'a' NUL, pad
        "03000000" "626300" "00"  # "bc": length 3, 'b' 'c' NUL, pad
        "02000000"  # 2 positions; offset 36 + 4 = 40, already 8-aligned
        "000000000000f03f" "0000000000000040"  # 1.0, 2.0
        "00000000"  # 0 velocities
        "00000000"  # 0 efforts
    )
    assert cdr.serialize(msg) == expected


def test_float64_multi_array_cdr_bytes_by_hand():
    msg = T.float64_multi_array([0.5, -0.25])
    expected = CDR_HEADER + bytes.fromhex(
        "00000000"  # layout.dim: 0 dimensions
        "00000000"  # layout.data_offset = 0
        "02000000"  # 2 values; offset 12 -> pad to 16
        "00000000"
        "000000000000e03f" "000000000000d0bf"  # 0.5, -0.25
    )
    assert cdr.serialize(msg) == expected


# ---------------------------------------------------------------- CDR: round trips


def _examples():
    """One message of every type the driver and the mock robot use, non-trivial values."""
    return [
        (T.TWIST, T.twist(0.05, 0.0606)),
        (T.TWIST_STAMPED, T.twist_stamped(-0.3, 1.25, stamp_ns=1_700_000_000_123_456_789, frame_id="base_link")),
        (T.IMU, T.imu(1_700_000_000_005_000_000, (0.1, -0.2, 9.81), (0.01, 0.02, -0.03))),
        (T.IMU, T.imu(42, (0.0, 0.0, 9.8), (0.0, 0.0, 0.0), orientation_xyzw=(0.0, 0.0, 0.3826834, 0.9238795))),
        (T.JOINT_STATE, T.joint_state(7, ["left_sprocket_joint", "right_sprocket_joint", "f", "r"],
                                      [12.5, -3.0, 0.7, -0.2], [1.0, 1.0, 0.0, 0.0], [])),
        (T.FLOAT64_MULTI_ARRAY, T.float64_multi_array([0.3, -1.1])),
        (T.JOINT_TRAJECTORY, T.joint_trajectory(["front_flipper_joint", "rear_flipper_joint"], [0.4, -0.6], 0.05)),
    ]


@pytest.mark.parametrize(("typename", "msg"), _examples(), ids=lambda v: v if isinstance(v, str) else "")
def test_round_trip_through_rosbags_is_byte_exact(typename, msg):
    data = cdr.serialize(msg)
    assert data[:4] == CDR_HEADER
    again = cdr.serialize(cdr.deserialize(data, typename))
    assert again == data


def test_joint_trajectory_point_carries_time_from_start():
    msg = cdr.deserialize(cdr.serialize(T.joint_trajectory(["a", "b"], [0.1, 0.2], 1.25)), T.JOINT_TRAJECTORY)
    assert list(msg.joint_names) == ["a", "b"]
    (point,) = msg.points
    assert list(point.positions) == [0.1, 0.2]
    assert (point.time_from_start.sec, point.time_from_start.nanosec) == (1, 250_000_000)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (0, 0)  # "start now"


def test_imu_without_orientation_says_so():
    msg = T.imu(0, (0, 0, 9.81), (0, 0, 0))
    assert msg.orientation_covariance[0] == -1.0  # sensor_msgs/Imu: no orientation estimate


def test_stamps_split_into_sec_and_nanosec():
    assert T.stamp_to_ns(T.ns_to_stamp(1_700_000_000_123_456_789)) == 1_700_000_000_123_456_789
    s = T.ns_to_stamp(1_700_000_000_123_456_789)
    assert (s.sec, s.nanosec) == (1_700_000_000, 123_456_789)
    s = T.ns_to_stamp(-1)  # before the epoch: nanosec stays in [0, 1e9)
    assert (s.sec, s.nanosec) == (-1, 999_999_999)
    d = T.seconds_to_duration(0.05)
    assert (d.sec, d.nanosec) == (0, 50_000_000)
    with pytest.raises(ValueError):
        T.seconds_to_duration(math.nan)


@pytest.mark.parametrize(
    "data",
    [b"", b"\x00\x01", b"\x00\x01\x00\x00", CDR_HEADER + b"\x01\x00", b"\xff\xff\x00\x00" + bytes(48)],
)
def test_bad_cdr_is_refused_with_cdr_error(data):
    with pytest.raises(cdr.CdrError, match="sensor_msgs/msg/JointState"):
        cdr.deserialize(data, T.JOINT_STATE)


def test_serializer_takes_the_type_from_the_message():
    assert cdr.typename_of(T.twist(0, 0)) == T.TWIST
    with pytest.raises(TypeError):
        cdr.typename_of(object())


# ---------------------------------------------------------------- names


@pytest.mark.parametrize("name", ["/imu/data", "cmd_vel", "/a_1/b2", "_x"])
def test_valid_topic_names(name):
    assert is_topic_name(name)


@pytest.mark.parametrize("name", ["", "/", "//a", "/a/", "1abc", "/a/1b", "a b", "~/x", "/{ns}/x", "a//b", "a*"])
def test_invalid_topic_names(name):
    assert not is_topic_name(name)


def test_node_names_and_namespaces():
    assert is_node_name("stairpilot_driver") and not is_node_name("a/b") and not is_node_name("9x")
    assert is_namespace("/") and is_namespace("/robot1") and is_namespace("/a/b")
    assert not is_namespace("robot1") and not is_namespace("/robot1/") and not is_namespace("")


def test_fully_qualified_names():
    assert fully_qualified("cmd_vel") == "/cmd_vel"
    assert fully_qualified("cmd_vel", "/robot1") == "/robot1/cmd_vel"
    assert fully_qualified("/imu/data", "/robot1") == "/imu/data"
    with pytest.raises(ValueError):
        fully_qualified("bad name")


# ---------------------------------------------------------------- data keys (design.md)

# rmw_zenoh docs/design.md, "Topic and Service name mapping to Zenoh key expressions":
DOC_KEY_CHATTER = "0/chatter/std_msgs::msg::dds_::String_/RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"
DOC_KEY_CHATTER_NS = (
    "0/robot1/chatter/std_msgs::msg::dds_::String_/RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"
)
DOC_KEY_ADD_TWO_INTS = (
    "2/add_two_ints/example_interfaces::srv::dds_::AddTwoInts_/"
    "RIHS01_e118de6bf5eeb66a2491b5bda11202e7b68f198d6f67922cf30364858239c81a"
)


def test_data_key_matches_design_doc_examples():
    assert rz.data_key(0, "/chatter", "std_msgs/msg/String", STRING_HASH) == DOC_KEY_CHATTER
    assert rz.data_key(0, "chatter", "std_msgs/msg/String", STRING_HASH, namespace="/robot1") == DOC_KEY_CHATTER_NS
    assert rz.data_key(0, "/robot1/chatter", "std_msgs/msg/String", STRING_HASH) == DOC_KEY_CHATTER_NS
    assert rz.data_key(2, "/add_two_ints", "example_interfaces/srv/AddTwoInts", ADD_TWO_INTS_HASH) == DOC_KEY_ADD_TWO_INTS


def test_data_key_with_the_computed_hash_matches_the_doc():
    assert rz.data_key(0, "/chatter", "std_msgs/msg/String", T.type_hash("std_msgs/msg/String")) == DOC_KEY_CHATTER


def test_data_key_of_the_driver_topics():
    # the same rule, the hashes of the published table
    assert rz.data_key(0, "/cmd_vel", T.TWIST, PUBLISHED_HASHES[T.TWIST]) == (
        "0/cmd_vel/geometry_msgs::msg::dds_::Twist_/"
        "RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a"
    )
    assert rz.data_key(7, "/imu/data", T.IMU, PUBLISHED_HASHES[T.IMU]) == (
        "7/imu/data/sensor_msgs::msg::dds_::Imu_/"
        "RIHS01_7d9a00ff131080897a5ec7e26e315954b8eae3353c3f995c55faf71574000b5b"
    )


@pytest.mark.parametrize(
    ("args", "match"),
    [
        ((-1, "/a", "std_msgs/msg/String", STRING_HASH), "domain id"),
        ((True, "/a", "std_msgs/msg/String", STRING_HASH), "domain id"),
        ((0, "/a b", "std_msgs/msg/String", STRING_HASH), "topic name"),
        ((0, "/a", "std_msgs/String", STRING_HASH), "package/msg/Name"),
        ((0, "/a", "std_msgs/msg/String", "RIHS01_a/b"), "type hash"),
        ((0, "/a", "std_msgs/msg/String", "*"), "type hash"),
    ],
)
def test_data_key_refuses_bad_parts(args, match):
    with pytest.raises(ValueError, match=match):
        rz.data_key(*args)


def test_dds_type_names():
    assert rz.dds_type_name("geometry_msgs/msg/Twist") == "geometry_msgs::msg::dds_::Twist_"
    assert rz.dds_type_name("trajectory_msgs/msg/JointTrajectory") == "trajectory_msgs::msg::dds_::JointTrajectory_"


# ---------------------------------------------------------------- liveliness tokens (design.md)

# rmw_zenoh docs/design.md, "Graph Cache", "Examples using the demo_nodes_cpp package":
DOC_TOKEN_LISTENER_NODE = "@ros2_lv/2/aac3178e146ba6f1fc6e6a4085e77f21/0/0/NN/%/%/listener"
DOC_TOKEN_LISTENER_SUB = (
    "@ros2_lv/2/aac3178e146ba6f1fc6e6a4085e77f21/0/10/MS/%/%/listener/%chatter/std_msgs::msg::dds_::String_/"
    "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18/::,10:,:,:,,"
)
DOC_TOKEN_TALKER_PUB = (
    "@ros2_lv/2/8b20917502ee955ac4476e0266340d5c/0/10/MP/%/%/talker/%chatter/std_msgs::msg::dds_::String_/"
    "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18/::,7:,:,:,,"
)
DOC_TOKEN_SERVER = (
    "@ros2_lv/2/f9980ee0495eaafb3e38f0d19e2eae12/0/10/SS/%/%/add_two_ints_server/%add_two_ints/"
    "example_interfaces::srv::dds_::AddTwoInts_/"
    "RIHS01_e118de6bf5eeb66a2491b5bda11202e7b68f198d6f67922cf30364858239c81a/::,10:,:,:,,"
)
DOC_TOKEN_CLIENT = (
    "@ros2_lv/2/e1dc8d1b45ae8717fce78689cc655685/0/10/SC/%/%/add_two_ints_client/%add_two_ints/"
    "example_interfaces::srv::dds_::AddTwoInts_/"
    "RIHS01_e118de6bf5eeb66a2491b5bda11202e7b68f198d6f67922cf30364858239c81a/::,10:,:,:,,"
)


def test_node_token_matches_design_doc():
    assert rz.node_token(2, "aac3178e146ba6f1fc6e6a4085e77f21", 0, "listener") == DOC_TOKEN_LISTENER_NODE


def test_subscription_and_publisher_tokens_match_design_doc():
    # listener: rclcpp default QoS with depth 10; talker: KeepLast(7) (demo_nodes_cpp)
    sub = rz.entity_token(
        rz.EntityKind.SUBSCRIPTION, 2, "aac3178e146ba6f1fc6e6a4085e77f21", 0, 10, "listener",
        "/chatter", "std_msgs/msg/String", STRING_HASH, rz.Qos(depth=10),
    )
    assert sub == DOC_TOKEN_LISTENER_SUB
    pub = rz.entity_token(
        rz.EntityKind.PUBLISHER, 2, "8b20917502ee955ac4476e0266340d5c", 0, 10, "talker",
        "chatter", "std_msgs/msg/String", STRING_HASH, rz.Qos(depth=7),
    )
    assert pub == DOC_TOKEN_TALKER_PUB


def test_service_tokens_match_design_doc():
    srv = rz.entity_token(
        rz.EntityKind.SERVICE_SERVER, 2, "f9980ee0495eaafb3e38f0d19e2eae12", 0, 10, "add_two_ints_server",
        "/add_two_ints", "example_interfaces/srv/AddTwoInts", ADD_TWO_INTS_HASH, rz.Qos(depth=10),
    )
    assert srv == DOC_TOKEN_SERVER
    cli = rz.entity_token(
        rz.EntityKind.SERVICE_CLIENT, 2, "e1dc8d1b45ae8717fce78689cc655685", 0, 10, "add_two_ints_client",
        "/add_two_ints", "example_interfaces/srv/AddTwoInts", ADD_TWO_INTS_HASH, rz.Qos(depth=10),
    )
    assert cli == DOC_TOKEN_CLIENT


def test_namespaced_names_are_mangled_slash_to_percent():
    # design.md: "A mangled name is the name with each / characters replaced by %"
    tok = rz.entity_token(
        rz.EntityKind.PUBLISHER, 0, "0123456789abcdef0123456789abcdef", 1, 3, "stairpilot_driver",
        "imu/data", T.IMU, "RIHS01_x", rz.DEFAULT_QOS, namespace="/kenaf/front",
    )
    assert tok == (
        "@ros2_lv/0/0123456789abcdef0123456789abcdef/1/3/MP/%/%kenaf%front/stairpilot_driver/"
        "%kenaf%front%imu%data/sensor_msgs::msg::dds_::Imu_/RIHS01_x/::,:,:,:,,"
    )
    assert rz.mangle("/a/b") == "%a%b" and rz.demangle("%a%b") == "/a/b" and rz.mangle("/") == "%"


@pytest.mark.parametrize(
    ("qos", "chunk"),
    [
        # worked by hand from qos_to_keyexpr (liveliness_utils.cpp): an empty part = rmw_zenoh's default
        (rz.Qos(), "::,:,:,:,,"),
        (rz.Qos(depth=7), "::,7:,:,:,,"),
        (rz.SENSOR_QOS, "2::,5:,:,:,,"),  # BEST_EFFORT = 2
        (rz.Qos(durability=rz.Durability.TRANSIENT_LOCAL, depth=1), ":1:,1:,:,:,,"),
        (rz.Qos(history=rz.History.KEEP_ALL), "::2,:,:,:,,"),
    ],
)
def test_qos_chunk(qos, chunk):
    assert rz.qos_keyexpr(qos) == chunk


def test_qos_depth_must_be_positive_with_keep_last():
    with pytest.raises(ValueError, match="depth"):
        rz.Qos(depth=0)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"zid": "AAC3"}, "session id"),  # zenoh ids print in lowercase
        ({"zid": "x" * 32}, "session id"),
        ({"zid": "a" * 33}, "session id"),
        ({"node_name": "a/b"}, "node name"),
        ({"namespace": "robot1"}, "namespace"),
        ({"node_id": -1}, "node id"),
    ],
)
def test_node_token_refuses_bad_parts(kwargs, match):
    args = {"domain_id": 0, "zid": "ab", "node_id": 0, "node_name": "n"} | kwargs
    with pytest.raises(ValueError, match=match):
        rz.node_token(**args)


def test_entity_token_refuses_a_node_kind():
    with pytest.raises(ValueError, match="node_token"):
        rz.entity_token(rz.EntityKind.NODE, 0, "ab", 0, 0, "n", "/t", T.TWIST, "RIHS01_x")


def test_graph_subscription_key():
    assert rz.graph_subscription_key(0) == "@ros2_lv/0/**"


# ---------------------------------------------------------------- attachments and GIDs


def test_attachment_bytes_by_hand():
    # design.md, "Publishers": 8 bytes seq LE, 8 bytes timestamp LE, 1 byte GID length (16), 16 bytes GID
    gid = rz.Gid(bytes(range(16)))
    att = rz.Attachment(sequence_number=0x0102, source_timestamp_ns=0x1122334455667788, gid=gid)
    expected = bytes.fromhex(
        "0201000000000000"  # sequence number 0x0102
        "8877665544332211"  # source timestamp 0x1122334455667788 ns
        "10"  # GID length 16
        "000102030405060708090a0b0c0d0e0f"
    )
    assert att.encode() == expected
    assert rz.Attachment.decode(expected) == att
    assert len(expected) == rz.ATTACHMENT_SIZE == 33


def test_attachment_round_trip_with_a_real_timestamp():
    att = rz.Attachment(1, 1_700_000_000_123_456_789, rz.Gid.random(random.Random(3)))
    assert rz.Attachment.decode(memoryview(att.encode())) == att


@pytest.mark.parametrize(
    ("data", "match"),
    [
        (b"", "0 bytes"),
        (bytes(32), "32 bytes"),
        (bytes(34), "34 bytes"),
        (bytes(16) + b"\x08" + bytes(16), "length byte is 8"),
    ],
)
def test_bad_attachment_is_refused(data, match):
    with pytest.raises(rz.AttachmentError, match=match):
        rz.Attachment.decode(data)


def test_attachment_fields_must_be_int64():
    gid = rz.Gid(bytes(16))
    with pytest.raises(rz.AttachmentError, match="sequence number"):
        rz.Attachment(2**63, 0, gid)
    with pytest.raises(rz.AttachmentError, match="source timestamp"):
        rz.Attachment(1, 1.5, gid)  # type: ignore[arg-type]


def test_gids_from_seed_are_reproducible_and_distinct():
    a = rz.Gid.random(random.Random(7))
    assert a == rz.Gid.random(random.Random(7))
    assert a != rz.Gid.random(random.Random(8))
    assert len(a.value) == 16


def test_gid_for_token_is_stable_and_differs_per_token():
    a = rz.Gid.for_token(DOC_TOKEN_TALKER_PUB)
    assert a == rz.Gid.for_token(DOC_TOKEN_TALKER_PUB)
    assert a != rz.Gid.for_token(DOC_TOKEN_LISTENER_SUB)


def test_gid_must_be_16_bytes():
    with pytest.raises(ValueError, match="exactly 16 bytes"):
        rz.Gid(bytes(15))
    assert str(rz.Gid(bytes(range(16)))).startswith("00.01.02")


def test_imu_round_trip_keeps_numpy_arrays():
    msg = cdr.deserialize(cdr.serialize(T.imu(1, (1, 2, 3), (4, 5, 6))), T.IMU)
    assert isinstance(msg.angular_velocity_covariance, np.ndarray)
    assert msg.linear_acceleration.z == 3.0


# ---------------------------------------------------------------- MCAP recordings

from shared.messages import (  # noqa: E402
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
from shared.ros2 import mcap_record  # noqa: E402


def _telemetry(**over):
    base = dict(
        robot_id="kenaf-1", seq=12, stamp_s=3.25, phase=Phase.NORMAL_CLIMBING_UP, direction=Direction.ASCEND,
        armed=True, manual=False, pitch_rad=0.52, roll_rad=-0.01, heading_error_rad=0.03,
        flipper_front_rad=0.4, flipper_rear_rad=-0.6, flipper_front_ref_rad=0.41, flipper_rear_ref_rad=-0.59,
        track_left_mps=0.05, track_right_mps=0.051, distance_m=1.2, steps_passed=3,
        supervisor=SupervisorState.OK, hold_reason=HoldReason.NONE, controller="op_1", link_age_s=0.004,
    )
    return Telemetry(**(base | over))


def _stairpilot_examples():
    return [
        _telemetry(),
        _telemetry(seq=13, direction=None, heading_error_rad=None, supervisor=SupervisorState.HOLD,
                   hold_reason=HoldReason.SENSOR_STALE, controller="", phase=Phase.SAFE_HOLD),
        Event(robot_id="kenaf-1", seq=0, stamp_s=3.0, kind=EventKind.HOLD, phase=Phase.SAFE_HOLD,
              text="no frame for 15 ms", code="sensor_stale"),
        SensorFrame(seq=5, stamp_s=1_700_000_000.005, accel_mps2=(0.1, 0.0, 9.81), gyro_radps=(0.0, 0.01, -0.02),
                    track_left_m=1.5, track_right_m=1.49, flipper_front_rad=0.3, flipper_rear_rad=math.nan),
        ActuatorCommand(seq=7, stamp_s=3.255, track_left_mps=0.04, track_right_mps=0.06,
                        flipper_front_rad=0.5, flipper_rear_rad=-0.2),
    ]


def _same(a, b) -> bool:
    """Struct equality with NaN equal to NaN (a missing reading stays missing)."""
    import msgspec

    da, db = msgspec.structs.asdict(a), msgspec.structs.asdict(b)
    if da.keys() != db.keys():
        return False
    for k in da:
        x, y = da[k], db[k]
        if isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y):
            continue
        if x != y:
            return False
    return True


@pytest.fixture()
def recording(tmp_path):
    path = tmp_path / "run.mcap"
    msgs = _stairpilot_examples()
    with mcap_record.McapRecorder(path) as rec:
        for k, m in enumerate(msgs):
            rec.write(m, log_time_ns=1_000 + k)
        rec.write_ros("/imu/data", T.IMU, T.imu(5, (0, 0, 9.8), (0, 0, 0)), 2_000)
        rec.write_ros("/joint_states", T.JOINT_STATE, T.joint_state(6, ["a"], [1.0]), 2_001)
        rec.write_ros("/cmd_vel", T.TWIST, T.twist(0.05, 0.0606), 2_002)
    return path, msgs


# mcap_ros2.reader warns that it is deprecated in favour of make_reader + DecoderFactory;
# it is the reader the issue names, and the second test below reads the file the other way
@pytest.mark.filterwarnings("ignore::DeprecationWarning")
def test_recording_reads_back_with_mcap_ros2(recording):
    from mcap_ros2.reader import read_ros2_messages

    path, msgs = recording
    got = list(read_ros2_messages(str(path)))
    assert [g.channel.topic for g in got] == [
        "/stairpilot/telemetry", "/stairpilot/telemetry", "/stairpilot/events", "/stairpilot/sensor_frames",
        "/stairpilot/actuator_commands", "/imu/data", "/joint_states", "/cmd_vel",
    ]
    assert [g.schema.name for g in got][-3:] == [T.IMU, T.JOINT_STATE, T.TWIST]
    for original, g in zip(msgs, got):  # decoded by mcap_ros2's own CDR reader, from the schema text
        assert _same(mcap_record.from_ros(g.schema.name, g.ros_msg), original)
    assert got[-1].ros_msg.linear.x == 0.05 and got[-1].ros_msg.angular.z == 0.0606
    assert [g.log_time_ns for g in got][:2] == [1_000, 1_001]


def test_recording_is_ros2_profile_cdr_with_type_hashes(recording):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    path, msgs = recording
    with open(path, "rb") as f:
        decoded = [d for *_rest, d in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages()]
    assert decoded[3].flipper_front_rad == 0.3 and math.isnan(decoded[3].flipper_rear_rad)
    with open(path, "rb") as f:
        reader = make_reader(f)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        for ch in summary.channels.values():
            schema = summary.schemas[ch.schema_id]
            assert ch.message_encoding == "cdr" and schema.encoding == "ros2msg"
            assert ch.metadata["topic_type_hash"] == T.type_hash(schema.name)
        by_topic = {ch.topic: ch for ch in summary.channels.values()}
        assert by_topic["/imu/data"].metadata["topic_type_hash"] == PUBLISHED_HASHES[T.IMU]
        raw = [m for _s, _c, m in reader.iter_messages()]
    for original, m in zip(msgs, raw):  # the file holds exactly the bytes our codec makes
        assert m.data == cdr.serialize(mcap_record.to_ros(original))
        back = mcap_record.from_ros(mcap_record.TOPICS[type(original)][1],
                                    cdr.deserialize(m.data, mcap_record.TOPICS[type(original)][1]))
        assert _same(back, original)
    assert [m.sequence for m in raw[:2]] == [1, 2]  # per channel, from 1


@pytest.mark.parametrize("typename", T.STAIRPILOT_TYPES)
def test_stairpilot_schema_text_is_documented_and_hashes_the_same(typename):
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    text = mcap_record.schema_text(typename)
    assert text.startswith("# ")  # the .msg file's documenting comments travel with the recording
    fresh = get_typestore(Stores.ROS2_JAZZY)  # a reader that knows only what the file says
    fresh.register(get_types_from_msg(text, typename))
    assert fresh.hash_rihs01(typename) == T.type_hash(typename)


def test_write_cdr_stores_received_bytes_untouched(tmp_path):
    from mcap.reader import make_reader

    payload = cdr.serialize(T.imu(9, (1, 2, 3), (4, 5, 6)))
    path = tmp_path / "raw.mcap"
    with mcap_record.McapRecorder(path, compression="none") as rec:
        rec.write_cdr("/imu/data", T.IMU, payload, 10, publish_time_ns=9)
    with open(path, "rb") as f:
        ((_s, _c, m),) = list(make_reader(f).iter_messages())
    assert m.data == payload and (m.log_time, m.publish_time) == (10, 9)


def test_one_topic_carries_one_type(tmp_path):
    with mcap_record.McapRecorder(tmp_path / "x.mcap") as rec:
        rec.write_ros("/cmd_vel", T.TWIST, T.twist(0, 0), 1)
        with pytest.raises(ValueError, match="already carries geometry_msgs/msg/Twist"):
            rec.write_ros("/cmd_vel", T.TWIST_STAMPED, T.twist_stamped(0, 0), 2)


def test_recorder_does_no_io_before_start(tmp_path):
    path = tmp_path / "later.mcap"
    rec = mcap_record.McapRecorder(path)
    assert not path.exists()
    rec.close()  # closing an unstarted recorder is harmless
    assert not path.exists()
