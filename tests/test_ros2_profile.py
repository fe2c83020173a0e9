"""The robot profile's optional [ros2] table: Kenaf's loads in SI, a profile
without one still loads, and every bad table is refused with one line naming
the file and the field. Variants are the real kenaf.toml, one line changed."""

from __future__ import annotations

import functools
import math
import re
from pathlib import Path

import pytest

from shared import profiles
from shared.profiles import ProfileError, load_robot


@functools.cache
def kenaf_text() -> str:
    return (profiles.profiles_root() / "robots" / "kenaf.toml").read_text(encoding="utf-8")


def ros2_span(lines: list[str]) -> tuple[int, int]:
    """[start, end) of the [ros2] table, header included."""
    start = next(i for i, line in enumerate(lines) if re.match(r"^\[ros2\]", line))
    end = next((i for i in range(start + 1, len(lines)) if lines[i].startswith("[")), len(lines))
    return start, end


def with_key(key: str, literal: str | None) -> str:
    """kenaf.toml with [ros2] ``key`` set to ``literal`` (None: the line removed)."""
    lines = kenaf_text().splitlines()
    start, end = ros2_span(lines)
    for i in range(start + 1, end):
        if re.match(rf"^{re.escape(key)}\s*=", lines[i]):
            if literal is None:
                del lines[i]
            else:
                lines[i] = f"{key} = {literal}"
            return "\n".join(lines) + "\n"
    raise AssertionError(f"test setup: no key {key!r} in [ros2]")


def with_line(line: str) -> str:
    lines = kenaf_text().splitlines()
    start, _ = ros2_span(lines)
    lines.insert(start + 1, line)
    return "\n".join(lines) + "\n"


def without_ros2() -> str:
    lines = kenaf_text().splitlines()
    start, end = ros2_span(lines)
    return "\n".join(lines[:start] + lines[end:]) + "\n"


def refusal(tmp_path: Path, text: str) -> str:
    path = tmp_path / "variant.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ProfileError) as err:
        load_robot(path)
    msg = str(err.value)
    assert msg.startswith(f"{path}: "), "the message names the file first"
    assert "\n" not in msg, "one line"
    return msg


# ---------------------------------------------------------------- what loads


def test_kenaf_ros2_table_is_in_si():
    r = load_robot("kenaf").ros2
    assert r is not None
    assert r.imu_topic == "/imu/data" and r.joint_states_topic == "/joint_states"
    assert r.cmd_vel_topic == "/cmd_vel" and r.cmd_vel_type == "twist"
    assert r.flipper_command_type == "float64_multi_array"
    assert r.sprocket_radius == pytest.approx(0.056, rel=1e-12)  # 56 mm
    assert r.tread == pytest.approx(0.330, rel=1e-12)  # 330 mm
    assert r.joint_state_max_age == pytest.approx(0.020, rel=1e-12)  # 20 ms
    assert r.trajectory_time_from_start == pytest.approx(0.05, rel=1e-12)
    assert r.flipper_front_offset == 0.0 and r.flipper_rear_offset == 0.0
    assert (r.track_left_sign, r.track_right_sign, r.flipper_front_sign, r.flipper_rear_sign) == (1, 1, 1, 1)
    assert all(isinstance(s, int) for s in (r.track_left_sign, r.flipper_rear_sign))
    assert isinstance(r.domain_id, int) and r.domain_id == 0


def test_offsets_in_degrees_become_radians(tmp_path):
    path = tmp_path / "k.toml"
    path.write_text(with_key("flipper_rear_offset_deg", "-90.0"), encoding="utf-8")
    assert load_robot(path).ros2.flipper_rear_offset == pytest.approx(-math.pi / 2, rel=1e-12)


def test_a_profile_without_ros2_table_still_loads(tmp_path):
    path = tmp_path / "no_ros2.toml"
    path.write_text(without_ros2(), encoding="utf-8")
    p = load_robot(path)
    assert p.ros2 is None
    assert p.geometry.r_m == pytest.approx(0.056, rel=1e-12)  # the rest as before


@pytest.mark.parametrize(("key", "literal"), [("flipper_command_type", '"joint_trajectory"'),
                                              ("cmd_vel_type", '"twist_stamped"'),
                                              ("track_right_sign", "-1"),
                                              ("cmd_vel_topic", '"cmd_vel"'),  # relative: resolved in the namespace
                                              ("namespace", '"/kenaf"')])
def test_other_allowed_values_load(tmp_path, key, literal):
    path = tmp_path / "k.toml"
    path.write_text(with_key(key, literal), encoding="utf-8")
    r = load_robot(path).ros2
    assert str(getattr(r, key)) == literal.strip('"')


# ---------------------------------------------------------------- what is refused


@pytest.mark.parametrize("key", ["cmd_vel_topic", "imu_topic", "joint_states_topic", "flipper_command_topic"])
def test_missing_topic_is_refused(tmp_path, key):
    msg = refusal(tmp_path, with_key(key, None))
    assert f"missing field 'ros2.{key}'" in msg


def test_unknown_command_type_is_refused(tmp_path):
    msg = refusal(tmp_path, with_key("flipper_command_type", '"velocity"'))
    assert (
        "field 'ros2.flipper_command_type' = 'velocity' is not allowed; "
        "expected one of 'float64_multi_array', 'joint_trajectory'"
    ) in msg


def test_negative_sprocket_radius_is_refused(tmp_path):
    msg = refusal(tmp_path, with_key("sprocket_radius_mm", "-56.0"))
    assert "field 'ros2.sprocket_radius_mm' = -56.0 is not allowed; expected a number from 1 to 500 mm" in msg


@pytest.mark.parametrize(
    ("key", "literal", "expect"),
    [
        ("sprocket_radius_mm", "0.0", "field 'ros2.sprocket_radius_mm' = 0.0 is not allowed"),
        ("sprocket_radius_mm", "nan", "field 'ros2.sprocket_radius_mm' = nan is not allowed; expected a finite"),
        ("tread_mm", "-330.0", "field 'ros2.tread_mm' = -330.0 is not allowed; expected a number from 50 to 3000 mm"),
        ("cmd_vel_type", '"twiststamped"', "field 'ros2.cmd_vel_type' = 'twiststamped' is not allowed; expected one of 'twist', 'twist_stamped'"),
        ("track_left_sign", "0", "field 'ros2.track_left_sign' = 0 is not allowed; expected -1 or 1"),
        ("flipper_rear_sign", "1.0", "field 'ros2.flipper_rear_sign' = 1.0 is not allowed; expected a whole number from -1 to 1"),
        ("flipper_front_sign", "2", "field 'ros2.flipper_front_sign' = 2 is not allowed; expected a whole number from -1 to 1"),
        ("flipper_front_sign", "true", "field 'ros2.flipper_front_sign' = True is not allowed"),
        ("flipper_front_offset_deg", "400.0", "field 'ros2.flipper_front_offset_deg' = 400.0 is not allowed; expected a number from -360 to 360 deg"),
        ("cmd_vel_topic", '"cmd vel"', "field 'ros2.cmd_vel_topic' = 'cmd vel' is not allowed; expected a ROS 2 topic name"),
        ("imu_topic", '"/imu/"', "field 'ros2.imu_topic' = '/imu/' is not allowed; expected a ROS 2 topic name"),
        ("imu_topic", '""', "field 'ros2.imu_topic' = '' is not allowed; expected a non-empty string"),
        ("namespace", '"kenaf"', "field 'ros2.namespace' = 'kenaf' is not allowed; expected '/' or an absolute"),
        ("node_name", '"stair-pilot"', "field 'ros2.node_name' = 'stair-pilot' is not allowed; expected a ROS 2 node name"),
        ("track_left_joint", '""', "field 'ros2.track_left_joint' = '' is not allowed; expected a non-empty string"),
        ("domain_id", "-1", "field 'ros2.domain_id' = -1 is not allowed; expected a whole number from 0 to 232"),
        ("joint_state_max_age_ms", "0.0", "field 'ros2.joint_state_max_age_ms' = 0.0 is not allowed"),
    ],
)
def test_bad_value_is_refused_naming_the_field(tmp_path, key, literal, expect):
    assert expect in refusal(tmp_path, with_key(key, literal))


def test_two_roles_on_one_topic_are_refused(tmp_path):
    msg = refusal(tmp_path, with_key("flipper_command_topic", '"/cmd_vel"'))
    assert "field 'ros2.flipper_command_topic' = '/cmd_vel' is the same topic as 'ros2.cmd_vel_topic'" in msg


def test_a_relative_name_that_resolves_to_another_topic_is_refused(tmp_path):
    msg = refusal(tmp_path, with_key("cmd_vel_topic", '"joint_states"'))  # namespace '/': -> /joint_states
    assert "field 'ros2.cmd_vel_topic' = 'joint_states' is the same topic as 'ros2.joint_states_topic'" in msg


def test_one_joint_in_two_roles_is_refused(tmp_path):
    msg = refusal(tmp_path, with_key("flipper_rear_joint", '"front_flipper_joint"'))
    assert "field 'ros2.flipper_rear_joint' = 'front_flipper_joint' is the same joint as 'ros2.flipper_front_joint'" in msg


def test_unknown_key_is_refused_listing_the_allowed_ones(tmp_path):
    msg = refusal(tmp_path, with_line('cmd_vel = "/cmd_vel"'))
    assert "unknown field 'ros2.cmd_vel'" in msg
    assert "cmd_vel_topic" in msg and "sprocket_radius_mm" in msg


def test_key_without_its_unit_suffix_is_unknown(tmp_path):
    text = with_key("sprocket_radius_mm", None)
    lines = text.splitlines()
    start, _ = ros2_span(lines)
    lines.insert(start + 1, "sprocket_radius = 0.056")
    msg = refusal(tmp_path, "\n".join(lines) + "\n")
    assert "unknown field 'ros2.sprocket_radius'" in msg


def test_ros2_that_is_not_a_table_is_refused(tmp_path):
    text = without_ros2().replace('name = "kenaf"', 'name = "kenaf"\nros2 = 3', 1)
    msg = refusal(tmp_path, text)
    assert "field 'ros2' = 3 is not allowed; expected a table of Ros2Mapping fields" in msg
