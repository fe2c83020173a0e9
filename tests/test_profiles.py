"""Profile loader: the real profiles load in SI, and every bad file or operator
value is refused with one message naming the file, the field (its unit-suffixed
key), the value and what is allowed.

Variant files are the real kenaf.toml text, mutated one line at a time.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import re
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from shared import profiles
from shared.errors import UserError
from shared.profiles import ProfileError, load_robot, load_stairs, stairs_from_values


@functools.cache
def kenaf_text() -> str:
    return (profiles.profiles_root() / "robots" / "kenaf.toml").read_text(encoding="utf-8")


def _section_span(lines: list[str], table: str, occurrence: int) -> tuple[int, int]:
    """Line range [start, end) of the body of ``[table]`` / ``[[table]]`` number ``occurrence``."""
    header = re.compile(rf"^\[\[?{re.escape(table)}\]\]?\s*(#.*)?$")
    starts = [i for i, line in enumerate(lines) if header.match(line)]
    assert len(starts) > occurrence, f"test setup: no [{table}] #{occurrence} in kenaf.toml"
    start = starts[occurrence] + 1
    end = next((i for i in range(start, len(lines)) if lines[i].startswith("[")), len(lines))
    return start, end


def set_key(text: str, table: str | None, key: str, literal: str | None, occurrence: int = 0) -> str:
    """The TOML text with ``key`` in ``table`` set to ``literal`` (None: the line removed)."""
    lines = text.splitlines()
    if table is None:
        start = 0
        end = next((i for i, line in enumerate(lines) if line.startswith("[")), len(lines))
    else:
        start, end = _section_span(lines, table, occurrence)
    for i in range(start, end):
        if re.match(rf"^{re.escape(key)}\s*=", lines[i]):
            if literal is None:
                del lines[i]
            else:
                lines[i] = f"{key} = {literal}"
            return "\n".join(lines) + "\n"
    raise AssertionError(f"test setup: no key {key!r} in [{table}]")


def add_line(text: str, table: str, line: str) -> str:
    lines = text.splitlines()
    start, _ = _section_span(lines, table, 0)
    lines.insert(start, line)
    return "\n".join(lines) + "\n"


def write(tmp_path: Path, text: str, name: str = "variant.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def refusal(tmp_path: Path, text: str) -> str:
    path = write(tmp_path, text)
    with pytest.raises(ProfileError) as err:
        load_robot(path)
    msg = str(err.value)
    assert str(path) in msg, "the message names the file"
    assert "\n" not in msg, "one line"
    return msg


# ---------------------------------------------------------------- the real profiles


def test_every_shipped_profile_loads():
    assert "kenaf" in profiles.available("robots")
    assert {"paper-30-200", "paper-30-300", "paper-45-200"} <= set(profiles.available("stairs"))
    for name in profiles.available("robots"):
        assert load_robot(name).name == name
    for name in profiles.available("stairs"):
        assert load_stairs(name).name == name


def test_kenaf_is_converted_to_si_once():
    p = load_robot("kenaf")
    # Table 1 in mm -> m
    assert p.geometry.l_f == pytest.approx(0.155, rel=1e-12)
    assert p.geometry.l_m == pytest.approx(0.470, rel=1e-12)
    assert p.geometry.r_m == pytest.approx(0.056, rel=1e-12)
    assert p.centroids.y_m == pytest.approx(0.045, rel=1e-12)
    # §6.2: δ = 6°, θde = −36°, e_p = 2.9° in rad; speeds 50 mm/s in m/s
    assert p.controller.delta == pytest.approx(6 * math.pi / 180, rel=1e-12)
    assert p.controller.theta_de == pytest.approx(-36 * math.pi / 180, rel=1e-12)
    assert p.controller.e_p == pytest.approx(2.9 * math.pi / 180, rel=1e-12)
    assert p.controller.ascend_speed == pytest.approx(0.05, rel=1e-12)
    assert p.controller.descend_speed == pytest.approx(-0.05, rel=1e-12)
    assert p.controller.mu == pytest.approx(0.74, rel=1e-12)  # dimensionless: unchanged
    assert p.masses.m_m == pytest.approx(22.8, rel=1e-12)
    # rates and IMU figures
    assert p.flippers.max_rate == pytest.approx(60 * math.pi / 180, rel=1e-12)  # rad/s
    assert p.imu.accel_bias == pytest.approx(10e-3 * 9.80665, rel=1e-12)  # 10 mg in m/s²
    assert p.failures.shock_limit == pytest.approx(2 * 9.80665, rel=1e-12)
    assert p.encoders.track_slip == pytest.approx(0.02, rel=1e-12)  # 2 %
    assert p.supervisor.stale_imu_periods == 3 and isinstance(p.supervisor.stale_imu_periods, int)
    h = [m.h for m in p.controller.free_fall_margin]
    assert h == pytest.approx([0.050, 0.080, 0.030], rel=1e-12)  # §6.2's two points, its line at 20°


def test_paper_stairs_are_in_si():
    s = load_stairs("paper-45-200")
    assert s.incline == pytest.approx(math.pi / 4, rel=1e-12)
    assert s.pitch == pytest.approx(0.2, rel=1e-12)
    assert s.steps == 4 and isinstance(s.steps, int)
    assert s.riser == "vertical"


def test_field_range_is_the_spec_in_file_units_and_what_the_stairs_check_refuses():
    # StairProfile declares pitch 10-3000 mm and steps 1-200 (its field specs)
    assert profiles.field_range(profiles.StairProfile, "pitch") == (10, 3000)
    assert profiles.field_range(profiles.StairProfile, "steps") == (1, 200)
    assert profiles.field_range(profiles.Geometry, "l_f") == (1, 2000)
    # the ends are what stairs_from_values (the agent's SetStairs check) allows and refuses
    assert stairs_from_values(30, 10, 1).pitch == pytest.approx(0.010)
    assert stairs_from_values(30, 3000, 200).steps == 200
    for pitch_mm, steps in ((9.9, 4), (3000.1, 4), (200, 0), (200, 201)):
        with pytest.raises(ProfileError):
            stairs_from_values(30, pitch_mm, steps)
    for cls, name in ((profiles.StairProfile, "riser"), (profiles.StairProfile, "nope")):
        with pytest.raises(KeyError, match=name):
            profiles.field_range(cls, name)


def test_profiles_are_frozen():
    p = load_robot("kenaf")
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.geometry.l_f = 1.0  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.name = "other"  # type: ignore[misc]
    s = load_stairs("paper-30-200")
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.steps = 5  # type: ignore[misc]
    assert isinstance(p.controller.free_fall_margin, tuple)  # no mutable list inside


@pytest.mark.parametrize(
    ("incline_deg", "h_mm"),
    [
        (30.0, 50.0),  # §6.2 point
        (45.0, 80.0),  # §6.2 point
        (37.5, 65.0),  # half way: linear
        (33.0, 56.0),  # a fifth of the way
        (25.0, 40.0),  # between the 20° point (the paper's line extended) and 30°
        (10.0, 30.0),  # below the lowest point: clamped
        (60.0, 80.0),  # above the last point: clamped
    ],
)
def test_free_fall_margin_interpolates_and_clamps(incline_deg, h_mm):
    p = load_robot("kenaf")
    assert p.free_fall_margin_at(math.radians(incline_deg)) == pytest.approx(h_mm / 1000, rel=1e-9)


def test_free_fall_margin_points_may_be_listed_in_any_order(tmp_path):
    text = kenaf_text()
    text = set_key(text, "controller.free_fall_margin", "incline_deg", "45.0", occurrence=0)
    text = set_key(text, "controller.free_fall_margin", "h_mm", "80.0", occurrence=0)
    text = set_key(text, "controller.free_fall_margin", "incline_deg", "30.0", occurrence=1)
    text = set_key(text, "controller.free_fall_margin", "h_mm", "50.0", occurrence=1)
    p = load_robot(write(tmp_path, text))
    assert p.free_fall_margin_at(math.radians(37.5)) == pytest.approx(0.065, rel=1e-9)


@pytest.mark.parametrize("command", [["profiles", "--robot"], ["plan", "--stairs", "paper-30-200", "--robot"]])
def test_a_bad_profile_reaches_the_operator_as_one_line_and_exit_2(tmp_path, capsys, command):
    """A ProfileError is a UserError: every stairpilot command that loads a profile prints it as
    one error line naming the file and the field, exit 2, and no traceback."""
    from shared.cli import main

    bad = write(tmp_path, set_key(kenaf_text(), "masses", "m_f_kg", "-2.1"))
    with pytest.raises(UserError):  # what the dispatcher catches
        load_robot(str(bad))
    assert main([*command, str(bad)]) == 2
    out, err = capsys.readouterr()
    name = command[0]
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"stairpilot {name}: error: {bad}: field 'masses.m_f_kg' = -2.1 ")
    assert "Traceback" not in err


def test_a_profile_error_is_also_a_value_error_for_code_that_parses_values():
    with pytest.raises(ValueError, match="steps"):
        stairs_from_values(30.0, 200.0, 0)


# ---------------------------------------------------------------- refusals, by content


@pytest.mark.parametrize(
    ("table", "key", "literal", "shown", "allowed"),
    [
        ("geometry", "l_f_mm", '"155"', "'155'", "a number from 1 to 2000 mm"),  # wrong type
        ("geometry", "l_f_mm", "true", "True", "a number from 1 to 2000 mm"),  # bool is not a number
        ("geometry", "l_f_mm", "[155.0]", "[155.0]", "a number from 1 to 2000 mm"),
        ("geometry", "l_f_mm", "nan", "nan", "a finite number from 1 to 2000 mm"),
        ("geometry", "l_f_mm", "inf", "inf", "a finite number from 1 to 2000 mm"),
        ("geometry", "l_f_mm", "-inf", "-inf", "a finite number from 1 to 2000 mm"),
        ("geometry", "l_f_mm", "0.5", "0.5", "a number from 1 to 2000 mm"),  # below range
        ("geometry", "l_f_mm", "2000.5", "2000.5", "a number from 1 to 2000 mm"),  # above range
        ("controller", "ascend_speed_mm_s", "-50.0", "-50.0", "a number from 1 to 2000 mm/s"),
        ("controller", "mu", "0.0", "0.0", "a number from 0.05 to 5"),  # dimensionless: no unit
        ("supervisor", "stale_imu_periods", "2.5", "2.5", "a whole number from 1 to 100"),
        ("supervisor", "stale_imu_periods", "false", "False", "a whole number from 1 to 100"),
        ("supervisor", "stale_imu_periods", "0", "0", "a whole number from 1 to 100"),
        ("imu", "rate_hz", "nan", "nan", "a finite number from 1 to 5000 hz"),
        (None, "name", '""', "''", "a non-empty string"),
        (None, "name", "7", "7", "a non-empty string"),
    ],
)
def test_bad_value_is_refused_naming_file_field_value_and_allowed(
    tmp_path, table, key, literal, shown, allowed
):
    msg = refusal(tmp_path, set_key(kenaf_text(), table, key, literal))
    field = f"{table}.{key}" if table else key
    assert f"field '{field}'" in msg
    assert f"= {shown} " in msg
    assert allowed in msg


def test_bad_value_inside_an_array_of_tables_names_its_index(tmp_path):
    text = set_key(kenaf_text(), "controller.free_fall_margin", "h_mm", "-1.0", occurrence=1)
    msg = refusal(tmp_path, text)
    assert "field 'controller.free_fall_margin[1].h_mm' = -1.0" in msg
    assert "a number from 0 to 1000 mm" in msg


def test_missing_field_is_refused(tmp_path):
    msg = refusal(tmp_path, set_key(kenaf_text(), "geometry", "l_f_mm", None))
    assert "missing field 'geometry.l_f_mm'" in msg
    assert "front flipper" in msg  # says what the field is


def test_missing_table_is_refused(tmp_path):
    text = kenaf_text()
    lines = text.splitlines()
    start, end = _section_span(lines, "tracks", 0)
    text = "\n".join(lines[: start - 1] + lines[end:]) + "\n"
    msg = refusal(tmp_path, text)
    assert "missing field 'tracks'" in msg


def test_unknown_key_is_refused_listing_the_allowed_ones(tmp_path):
    msg = refusal(tmp_path, add_line(kenaf_text(), "geometry", "l_x_mm = 1.0"))
    assert "unknown field 'geometry.l_x_mm'" in msg
    assert "l_f_mm" in msg and "tread_mm" in msg


def test_key_without_its_unit_suffix_is_unknown(tmp_path):
    # "l_f = 0.155" might be metres or millimetres: refused rather than guessed
    text = set_key(kenaf_text(), "geometry", "l_f_mm", None)
    msg = refusal(tmp_path, add_line(text, "geometry", "l_f = 0.155"))
    assert "unknown field 'geometry.l_f'" in msg
    assert "l_f_mm" in msg


def test_unknown_table_is_refused(tmp_path):
    msg = refusal(tmp_path, kenaf_text() + "\n[turbo]\nboost = 1\n")
    assert "unknown field 'turbo'" in msg


def test_value_where_a_table_belongs_is_refused(tmp_path):
    lines = kenaf_text().splitlines()
    start, end = _section_span(lines, "masses", 0)
    lines = lines[: start - 1] + lines[end:]
    text = set_key("\n".join(lines) + "\n", None, "name", '"kenaf"\nmasses = 3')
    msg = refusal(tmp_path, text)
    assert "field 'masses' = 3" in msg
    assert "a table of Masses fields" in msg


def test_empty_free_fall_margin_is_refused(tmp_path):
    text = re.sub(r"\[\[controller\.free_fall_margin\]\][^\[]*", "", kenaf_text())
    text = add_line(text, "controller", "free_fall_margin = []")
    msg = refusal(tmp_path, text)
    assert "field 'controller.free_fall_margin' = []" in msg
    assert "a non-empty array of FreeFallMargin tables" in msg


def test_bad_toml_is_refused_with_its_position(tmp_path):
    msg = refusal(tmp_path, kenaf_text().replace("l_f_mm = 155.0", "l_f_mm = "))
    assert "not valid TOML" in msg
    assert "line" in msg


def test_unreadable_and_missing_files_are_refused(tmp_path):
    path = tmp_path / "latin1.toml"
    path.write_bytes(kenaf_text().replace("§", "x").encode("utf-8") + b"# \xe9\n")
    with pytest.raises(ProfileError, match="cannot be read"):
        load_robot(path)
    with pytest.raises(ProfileError, match="no such profile file"):
        load_robot(tmp_path / "absent.toml")
    with pytest.raises(ProfileError, match=r"no robot profile named 'nope'; available: .*kenaf"):
        load_robot("nope")
    with pytest.raises(ProfileError, match=r"no stair profile named 'nope'; available: .*paper-30-200"):
        load_stairs("nope")


# ---------------------------------------------------------------- cross-field rules


def test_incline_range_must_be_ordered(tmp_path):
    msg = refusal(tmp_path, set_key(kenaf_text(), "controller", "incline_min_deg", "60.0"))
    assert "'controller.incline_min_deg' = 60" in msg
    assert "must be below 'controller.incline_max_deg' = 50" in msg


def test_flipper_range_must_be_ordered(tmp_path):
    text = set_key(kenaf_text(), "flippers", "angle_min_deg", "170.0")
    msg = refusal(tmp_path, text)
    assert "'flippers.angle_min_deg' = 170 must be below 'flippers.angle_max_deg' = 170" in msg


def test_folded_start_must_lie_within_the_flipper_range(tmp_path):
    text = set_key(kenaf_text(), "controller", "folded_start_deg", "175.0")
    msg = refusal(tmp_path, text)
    assert "'controller.folded_start_deg' = 175" in msg
    assert "-120 .. 170" in msg


def test_physics_rate_must_be_a_whole_multiple_of_the_imu_rate(tmp_path):
    msg = refusal(tmp_path, set_key(kenaf_text(), "sim", "physics_rate_hz", "500.0"))
    assert "'sim.physics_rate_hz' = 500" in msg
    assert "whole multiple of 'imu.rate_hz' = 200" in msg


def test_free_fall_margin_must_not_exceed_h_max(tmp_path):
    msg = refusal(tmp_path, set_key(kenaf_text(), "controller", "h_max_mm", "60.0"))
    assert "'controller.free_fall_margin[1].h_mm' = 80" in msg  # the 45° point, 80 mm
    assert "'controller.h_max_mm' = 60" in msg


# ---------------------------------------------------------------- stairs


def stairs_refusal(tmp_path: Path, key: str, literal: str) -> str:
    text = (profiles.profiles_root() / "stairs" / "paper-30-200.toml").read_text(encoding="utf-8")
    text = set_key(text, None, key, literal)
    path = write(tmp_path, text, "stairs.toml")
    with pytest.raises(ProfileError) as err:
        load_stairs(path)
    assert str(path) in str(err.value)
    return str(err.value)


@pytest.mark.parametrize(
    ("key", "literal", "expect"),
    [
        ("steps", "4.0", "field 'steps' = 4.0 is not allowed; expected a whole number from 1 to 200"),
        ("incline_deg", "85.0", "field 'incline_deg' = 85.0 is not allowed; expected a number from 1 to 80 deg"),
        ("pitch_mm", "nan", "field 'pitch_mm' = nan is not allowed; expected a finite number from 10 to 3000 mm"),
        ("riser", '"closed"', "field 'riser' = 'closed' is not allowed; expected one of 'vertical', 'open'"),
        ("tread_friction", "true", "field 'tread_friction' = True is not allowed; expected a number"),
    ],
)
def test_bad_stair_file_is_refused(tmp_path, key, literal, expect):
    assert expect in stairs_refusal(tmp_path, key, literal)


def test_stairs_from_values_converts_to_si():
    s = stairs_from_values(30.0, 200.0, 4)
    assert s.incline == pytest.approx(math.pi / 6, rel=1e-12)
    assert s.pitch == pytest.approx(0.2, rel=1e-12)
    assert s.steps == 4
    assert s.width == pytest.approx(1.0, rel=1e-12)  # default 1000 mm


@pytest.mark.parametrize(
    ("args", "kwargs", "expect"),
    [
        ((0.0, 200.0, 4), {}, "field 'incline_deg' = 0.0 is not allowed; expected a number from 1 to 80 deg"),
        ((math.nan, 200.0, 4), {}, "field 'incline_deg' = nan is not allowed; expected a finite number"),
        ((30.0, math.inf, 4), {}, "field 'pitch_mm' = inf is not allowed; expected a finite number"),
        ((30.0, 200.0, 0), {}, "field 'steps' = 0 is not allowed; expected a whole number from 1 to 200"),
        ((30.0, 200.0, 2.5), {}, "field 'steps' = 2.5 is not allowed; expected a whole number"),
        ((30.0, 200.0, True), {}, "field 'steps' = True is not allowed; expected a whole number"),
        ((True, 200.0, 4), {}, "field 'incline_deg' = True is not allowed; expected a number"),
        (("30", 200.0, 4), {}, "field 'incline_deg' = '30' is not allowed; expected a number"),
        ((30.0, 200.0, 4), {"riser": "ramp"}, "field 'riser' = 'ramp' is not allowed; expected one of"),
        ((30.0, 200.0, 4), {"name": ""}, "field 'name' = '' is not allowed; expected a non-empty string"),
    ],
)
def test_stairs_from_values_refuses_bad_operator_values(args, kwargs, expect):
    with pytest.raises(ProfileError) as err:
        stairs_from_values(*args, **kwargs)
    assert str(err.value).startswith("stair values: ")
    assert expect in str(err.value)


@settings(max_examples=200, deadline=None)
@given(st.floats(allow_nan=True, allow_infinity=True))
def test_stairs_from_values_accepts_exactly_the_documented_incline_range(incline_deg):
    ok = math.isfinite(incline_deg) and 1.0 <= incline_deg <= 80.0
    if ok:
        s = stairs_from_values(incline_deg, 200.0, 4)
        assert s.incline == pytest.approx(math.radians(incline_deg), rel=1e-12)
    else:
        with pytest.raises(ProfileError, match="field 'incline_deg'"):
            stairs_from_values(incline_deg, 200.0, 4)


# ---------------------------------------------------------------- the driver's command timeout


def test_the_driver_command_timeout_comes_from_the_profile_with_a_default_of_0_2_s(tmp_path):
    assert load_robot("kenaf").supervisor.driver_command_timeout == pytest.approx(0.12)  # set in kenaf.toml
    assert load_robot("quince").supervisor.driver_command_timeout == pytest.approx(0.2)  # left out: the default
    path = tmp_path / "k.toml"
    path.write_text(set_key(kenaf_text(), "supervisor", "driver_command_timeout_s", None), encoding="utf-8")
    assert load_robot(str(path)).supervisor.driver_command_timeout == pytest.approx(0.2)
    path.write_text(set_key(kenaf_text(), "supervisor", "driver_command_timeout_s", "0.5"), encoding="utf-8")
    assert load_robot(str(path)).supervisor.driver_command_timeout == pytest.approx(0.5)


@pytest.mark.parametrize(("literal", "words"), [
    ("0.0", "= 0.0 is not allowed; expected a number from 0.01 to 5 s"),
    ("6", "= 6 is not allowed; expected a number from 0.01 to 5 s"),
    ('"0.2"', "expected a number from 0.01 to 5 s"),
    ("nan", "a finite number from 0.01 to 5 s"),
])
def test_a_bad_driver_command_timeout_is_refused_in_one_clear_line(tmp_path, literal, words):
    msg = refusal(tmp_path, set_key(kenaf_text(), "supervisor", "driver_command_timeout_s", literal))
    assert "'supervisor.driver_command_timeout_s'" in msg and words in msg and "\n" not in msg


def test_a_driver_command_timeout_shorter_than_two_agent_ticks_is_refused(tmp_path):
    text = set_key(set_key(kenaf_text(), "supervisor", "control_rate_hz", "50.0"),
                   "supervisor", "driver_command_timeout_s", "0.03")
    msg = refusal(tmp_path, text)
    assert "'supervisor.driver_command_timeout_s' = 0.03 must be at least two agent ticks and two IMU periods " \
           "(0.04 s at 'supervisor.control_rate_hz' = 50" in msg
