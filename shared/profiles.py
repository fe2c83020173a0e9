"""Robot and stair profiles: TOML files in degrees and millimetres, loaded once
into frozen, typed dataclasses in SI.

Every numeric field declares its file unit (the suffix of its TOML key, e.g.
``l_f_mm``) and its allowed range in file units. The loader converts to SI once
and refuses a missing field, a wrong type, a non-finite or out-of-range value
and an unknown key with one :class:`ProfileError` naming the file, the field,
the value and what is allowed.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import tomllib
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from shared.units import G_MPS2, TO_SI

# An accelerometer bias up to this many 1σ of the profile's imu.accel_bias on both horizontal
# axes is believable (RobotProfile.arming_tilt_limit); beyond it the floor is taken as tilted.
LEVEL_BIAS_SIGMAS = 3.0


from shared.errors import UserError


class ProfileError(UserError, ValueError):
    """A profile that cannot be used; the message says where and why."""


def spec(unit: str, lo: float, hi: float, doc: str, default: float | None = None) -> Any:
    """A numeric profile field: its file unit, its allowed range (file units), its meaning; with
    a ``default`` (file units) the file may leave it out."""
    if unit not in TO_SI:
        raise KeyError(unit)
    meta = {"unit": unit, "lo": lo, "hi": hi, "doc": doc}
    if default is None:
        return field(metadata=meta)
    return field(default=default * TO_SI[unit], metadata={**meta, "default": default})


def text(doc: str) -> Any:
    return field(metadata={"doc": doc})


def optional_table(doc: str) -> Any:
    """A table the file may leave out: then the field is None."""
    return field(default=None, metadata={"doc": doc, "optional": True})


def field_range(cls: type, name: str) -> tuple[Any, Any]:
    """The allowed range (lo, hi) of a numeric profile field, in its file unit, as its
    :func:`spec` declares it: what the loader and :func:`stairs_from_values` check, so that a
    form can check the same, e.g. ``field_range(StairProfile, "pitch") == (10, 3000)`` (mm).

    KeyError for a field that does not exist or is not numeric.
    """
    for f in dataclasses.fields(cls):
        if f.name == name and "lo" in f.metadata:
            return f.metadata["lo"], f.metadata["hi"]
    raise KeyError(f"{cls.__name__} has no numeric profile field {name!r}")


# ---------------------------------------------------------------- robot profile


@dataclass(frozen=True)
class Geometry:
    """Table 1 of the paper; the flipper pivots are coaxial with the main axles."""

    l_f: float = spec("mm", 1, 2000, "front flipper: axle-to-tip-pulley distance (flat length)")
    l_m: float = spec("mm", 1, 3000, "main track: front-to-rear axle distance (flat length)")
    l_r: float = spec("mm", 1, 2000, "rear flipper: axle-to-tip-pulley distance (flat length)")
    r_f: float = spec("mm", 1, 500, "front flipper tip pulley radius (incl. grousers)")
    r_m: float = spec("mm", 1, 500, "main track pulley radius (incl. grousers)")
    r_r: float = spec("mm", 1, 500, "rear flipper tip pulley radius (incl. grousers)")
    width: float = spec("mm", 50, 3000, "overall robot width (not in Table 1)")
    tread: float = spec("mm", 50, 3000, "distance between left and right track centrelines")


@dataclass(frozen=True)
class Masses:
    m_f: float = spec("kg", 0.01, 500, "front flipper pair")
    m_m: float = spec("kg", 0.1, 2000, "main body with main tracks")
    m_r: float = spec("kg", 0.01, 500, "rear flipper pair")


@dataclass(frozen=True)
class Centroids:
    """Part centroids in each part's own frame: origin at its pivot (the body
    origin for the main track), x along the part toward its tip, y up (geometry.md)."""

    x_f: float = spec("mm", -2000, 2000, "front flipper centroid, along the flipper")
    y_f: float = spec("mm", -500, 500, "front flipper centroid, normal to the flipper")
    x_m: float = spec("mm", -2000, 2000, "main body centroid, forward of the body origin")
    y_m: float = spec("mm", -500, 500, "main body centroid, above the axle line")
    x_r: float = spec("mm", -2000, 2000, "rear flipper centroid, along the flipper")
    y_r: float = spec("mm", -500, 500, "rear flipper centroid, normal to the flipper")


@dataclass(frozen=True)
class FreeFallMargin:
    """One point of h(θs): the free-fall margin used at that inclination (paper §6.2)."""

    incline: float = spec("deg", 0, 89, "stair inclination of this point")
    h: float = spec("mm", 0, 1000, "free-fall height margin h at that inclination")


@dataclass(frozen=True)
class Controller:
    """Controller parameters of the paper's §6.2, plus the gains it leaves open."""

    mu: float = spec("1", 0.05, 5, "grouser-stair friction coefficient μ used by eq. (3)")
    delta: float = spec("deg", 0, 45, "rear flipper clearance margin δ, eqs. (4), (16)")
    free_fall_margin: tuple[FreeFallMargin, ...] = text(
        "h per inclination, linearly interpolated and clamped at the ends"
    )
    h_max: float = spec("mm", 0, 1000, "largest acceptable free-fall height h_max")
    theta_de: float = spec("deg", -90, 0, "rear flipper target in descend-ready, eq. (17)")
    e_p: float = spec("deg", 0, 20, "pitch detection error e_p, eqs. (9), (20), (26), (29)")
    ascend_speed: float = spec("mm_s", 1, 2000, "main track speed climbing up (forward)")
    descend_speed: float = spec("mm_s", -2000, -1, "main track speed climbing down (backward)")
    folded_start: float = spec("deg", -180, 180, "both flippers folded inward at start")
    k_phi: float = spec("1", 0, 50, "heading gain k_φ of eq. (6), (rad/s) per rad")
    k_p_descend: float = spec("1", 0, 50, "proportional gain K_p of eq. (18), rad per rad")
    k_i_descend: float = spec("1", 0, 50, "integral gain K_I of eq. (18), rad per rad·s")
    incline_min: float = spec("deg", 0, 89, "smallest stair inclination the method is used on")
    incline_max: float = spec("deg", 0, 89, "largest stair inclination the method is used on")


@dataclass(frozen=True)
class FlipperLimits:
    angle_min: float = spec("deg", -180, 180, "lowest flipper angle (0 = straight out)")
    angle_max: float = spec("deg", -180, 180, "highest flipper angle (folded inward ~165°)")
    max_rate: float = spec("deg_s", 0.1, 1000, "largest flipper joint speed")
    max_torque: float = spec("nm", 0.1, 10000, "largest flipper joint torque (per pair)")
    tracking_error_limit: float = spec("deg", 0.1, 180, "|reference − measured| that holds")
    tracking_error_time: float = spec("s", 0, 60, "how long the error may persist first")


@dataclass(frozen=True)
class Tracks:
    max_speed: float = spec("mm_s", 1, 5000, "largest main track belt speed")
    max_yaw_rate: float = spec("deg_s", 0, 360, "largest commanded yaw rate")


@dataclass(frozen=True)
class Imu:
    """MPU-9250-class defaults (datasheet noise densities; biases after start-up calibration)."""

    rate: float = spec("hz", 1, 5000, "IMU output rate")
    accel_noise_density: float = spec("ug_rthz", 0, 100000, "accelerometer white noise")
    accel_bias: float = spec("mg", 0, 1000, "accelerometer constant bias, 1σ per axis")
    accel_bias_walk: float = spec("ug_rthz", 0, 100000, "accelerometer bias random walk per √s")
    gyro_noise_density: float = spec("dps_rthz", 0, 10, "gyroscope white noise")
    gyro_bias: float = spec("dps", 0, 100, "gyroscope constant bias, 1σ per axis")
    gyro_bias_walk: float = spec("dps_rthz", 0, 10, "gyroscope bias random walk per √s")


@dataclass(frozen=True)
class Encoders:
    rate: float = spec("hz", 1, 5000, "encoder sampling rate")
    track_resolution: float = spec("mm", 0.001, 100, "belt travel per encoder count")
    flipper_resolution: float = spec("deg", 0.0001, 10, "flipper angle per encoder count")
    track_slip: float = spec("pct", 0, 50, "extra belt slip on each track, 1σ")


@dataclass(frozen=True)
class Supervisor:
    control_rate: float = spec("hz", 1, 2000, "agent control loop rate")
    heartbeat_timeout: float = spec("s", 0.05, 60, "operator heartbeat loss that holds")
    stale_imu_periods: int = spec("count", 1, 100, "sensor data older than this many IMU periods is stale")
    sensor_grace: float = spec("s", 0, 10, "a sensor gap or loop stall up to this long pauses; longer holds")
    imu_stuck_frames: int = spec("count", 2, 10000, "bit-identical IMU frames while the tracks move that hold")
    pitch_limit: float = spec("deg", 1, 90, "|pitch| beyond this (debounced) holds")
    roll_limit: float = spec("deg", 1, 90, "|roll| beyond this (debounced) holds")
    attitude_debounce: float = spec("s", 0, 10, "how long an attitude limit must be exceeded")
    level_tolerance: float = spec("deg", 0.1, 30, "|pitch|, |roll| below this count as level (pre-arm)")
    auto_disarm: float = spec("s", 1, 3600, "armed but not started for this long disarms")
    deadman_timeout: float = spec("s", 0.05, 10, "manual setpoints older than this are ignored")
    # the driver's motor watchdog (robot_agent.drivers.gate): a real motor driver stops when its
    # controller goes quiet; 0.2 s = 40 agent ticks, 10 mm at the 50 mm/s climbing speed
    driver_command_timeout: float = spec("s", 0.01, 5, "the driver stops the tracks and holds the flippers "
                                         "after this long without a valid actuator command", default=0.2)


@dataclass(frozen=True)
class FailureLimits:
    """Ground-truth failure detection thresholds (the simulator's judge, paper §3.3)."""

    slip_window: float = spec("s", 0.1, 60, "window over which progress is judged")
    slip_min_progress: float = spec("pct", 0, 100, "progress below this share of belt travel is slipping")
    backward_pitch_limit: float = spec("deg", 1, 180, "pitch beyond this is a backward fall")
    slide_back_distance: float = spec("mm", 1, 5000, "sliding back this far downhill while driven up")
    heading_limit: float = spec("deg", 1, 90, "|heading error| beyond this is a direction error")
    lateral_margin: float = spec("mm", 0, 3000, "closer than this to a stair side wall is a direction error")
    shock_limit: float = spec("g", 0.1, 100, "20 ms mean body acceleration above this is excessive shock")


@dataclass(frozen=True)
class SimParams:
    physics_rate: float = spec("hz", 100, 20000, "physics step rate; an integer multiple of the IMU rate")
    belt_friction: float = spec("1", 0.01, 10, "friction factor of the belts (contact μ = product)")
    flipper_servo_gain: float = spec("1", 0.1, 1000, "position servo gain, (rad/s) per rad")
    yaw_slip: float = spec("pct", 0, 100, "skid-steer yaw rate disturbance, 1σ")
    heading_drift: float = spec("deg_s", 0, 45, "random-walk yaw disturbance on the slope, per √s")


@dataclass(frozen=True)
class Ros2Mapping:
    """How the ROS 2 driver maps a robot's topics and joints onto the hardware
    contract (docs/ros2.md). Optional: only the ROS 2 driver needs it, and it
    refuses to start without it."""

    domain_id: int = spec("count", 0, 232, "ROS_DOMAIN_ID of the robot's ROS 2 graph")
    namespace: str = text("the driver node's namespace, '/' for none")
    node_name: str = text("the driver node's name, as `ros2 node list` shows it")
    imu_topic: str = text("sensor_msgs/Imu the driver subscribes to")
    joint_states_topic: str = text("sensor_msgs/JointState the driver subscribes to")
    cmd_vel_topic: str = text("where the driver publishes track speeds")
    cmd_vel_type: Literal["twist", "twist_stamped"] = text(
        "geometry_msgs Twist, or TwistStamped (Jazzy's diff_drive_controller wants stamped)"
    )
    flipper_command_topic: str = text("where the driver publishes flipper position targets")
    flipper_command_type: Literal["float64_multi_array", "joint_trajectory"] = text(
        "std_msgs/Float64MultiArray (forward position controller) or trajectory_msgs/JointTrajectory"
    )
    trajectory_time_from_start: float = spec("s", 0, 10, "time_from_start of the one trajectory point")
    track_left_joint: str = text("left main track sprocket joint, in JointState.name")
    track_right_joint: str = text("right main track sprocket joint, in JointState.name")
    track_left_sign: int = spec("1", -1, 1, "+1 if a positive joint angle drives the left belt forward, else -1")
    track_right_sign: int = spec("1", -1, 1, "+1 if a positive joint angle drives the right belt forward, else -1")
    flipper_front_joint: str = text("front flipper pair joint, in JointState.name")
    flipper_rear_joint: str = text("rear flipper pair joint, in JointState.name")
    flipper_front_sign: int = spec("1", -1, 1, "contract angle = sign × joint angle + offset: +1 or -1")
    flipper_rear_sign: int = spec("1", -1, 1, "contract angle = sign × joint angle + offset: +1 or -1")
    flipper_front_offset: float = spec("deg", -360, 360, "contract angle at joint angle 0")
    flipper_rear_offset: float = spec("deg", -360, 360, "contract angle at joint angle 0")
    sprocket_radius: float = spec("mm", 1, 500, "belt metres per radian of the track joint")
    tread: float = spec("mm", 50, 3000, "left/right track distance the robot's base controller uses")
    joint_state_max_age: float = spec("ms", 1, 1000, "older joint states at an IMU sample count as missing")


@dataclass(frozen=True)
class RobotProfile:
    name: str = text("profile name")
    geometry: Geometry = text("Table 1 lengths and radii")
    masses: Masses = text("Table 1 masses")
    centroids: Centroids = text("Table 1 centroids")
    controller: Controller = text("paper §6.2 parameters")
    flippers: FlipperLimits = text("flipper joint limits")
    tracks: Tracks = text("main track limits")
    imu: Imu = text("IMU model and rate")
    encoders: Encoders = text("encoder model and rate")
    supervisor: Supervisor = text("safety supervisor")
    failures: FailureLimits = text("ground-truth failure detection")
    sim: SimParams = text("simulator parameters")
    ros2: Ros2Mapping | None = optional_table("ROS 2 driver topics and joints (docs/ros2.md)")

    def arming_tilt_limit(self) -> float:
        """Largest apparent tilt (rad) at which a still robot may arm (and so calibrate level):
        the floor's ``supervisor.level_tolerance`` plus the tilt an accelerometer bias the
        profile calls believable shows — LEVEL_BIAS_SIGMAS × ``imu.accel_bias`` on both
        horizontal axes — since a still robot on a level floor reads its bias as a tilt
        (docs/estimation.md, "Level calibration"). Kenaf: 5° + 2.4° = 7.4°."""
        bias = LEVEL_BIAS_SIGMAS * self.imu.accel_bias * math.sqrt(2.0)
        return self.supervisor.level_tolerance + math.asin(min(1.0, bias / G_MPS2))

    def free_fall_margin_at(self, incline_rad: float) -> float:
        """h (m) for a stair inclination, linear between the profile's points, clamped."""
        pts = sorted(self.controller.free_fall_margin, key=lambda p: p.incline)
        if incline_rad <= pts[0].incline:
            return pts[0].h
        for a, b in zip(pts, pts[1:]):
            if incline_rad <= b.incline:
                s = (incline_rad - a.incline) / (b.incline - a.incline)
                return a.h + s * (b.h - a.h)
        return pts[-1].h


# ---------------------------------------------------------------- stair profile


@dataclass(frozen=True)
class StairProfile:
    """A straight flight: lower floor, n steps of equal pitch, upper floor (paper §2.2)."""

    name: str = text("profile name")
    incline: float = spec("deg", 1, 80, "inclination θs of the line through the step edges")
    pitch: float = spec("mm", 10, 3000, "distance p between adjacent step edges")
    steps: int = spec("count", 1, 200, "number of steps n (edge n is the upper floor's edge)")
    width: float = spec("mm", 100, 10000, "clear width between the side walls")
    riser: Literal["vertical", "open"] = text("vertical risers or open (no riser plate)")
    tread_friction: float = spec("1", 0.01, 5, "friction μ of treads and floors")
    nosing_friction: float = spec("1", 0.01, 10, "effective friction at step nosings (grousers hook)")


# ---------------------------------------------------------------- loader


def _fail(file: str, path: str, value: Any, allowed: str) -> ProfileError:
    return ProfileError(f"{file}: field '{path}' = {value!r} is not allowed; expected {allowed}")


def _build(cls: type, data: Any, file: str, prefix: str) -> Any:
    if not isinstance(data, dict):
        return _fail(file, prefix.rstrip(".") or "<top>", data, f"a table of {cls.__name__} fields")
    hints = typing.get_type_hints(cls)
    values: dict[str, Any] = {}
    expected_keys: dict[str, dataclasses.Field] = {}
    for f in dataclasses.fields(cls):
        unit = f.metadata.get("unit")
        key = f"{f.name}_{unit}" if unit and unit not in ("1", "count") else f.name
        expected_keys[key] = f
    for key in data:
        if key not in expected_keys:
            allowed = ", ".join(sorted(expected_keys))
            raise ProfileError(
                f"{file}: unknown field '{prefix}{key}'; allowed fields here: {allowed}"
            )
    for key, f in expected_keys.items():
        path = f"{prefix}{key}"
        if key not in data:
            if f.metadata.get("optional"):
                values[f.name] = None
                continue
            if "default" in f.metadata:  # the dataclass's default (SI)
                continue
            raise ProfileError(f"{file}: missing field '{path}' ({f.metadata.get('doc', '')})")
        values[f.name] = _convert(hints[f.name], f, data[key], file, path)
    return cls(**values)


def _convert(tp: Any, f: dataclasses.Field, raw: Any, file: str, path: str) -> Any:
    if f.metadata.get("optional"):  # `X | None`: present in the file, so an X
        tp = next(a for a in typing.get_args(tp) if a is not type(None))
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp):
        out = _build(tp, raw, file, path + ".")
        if isinstance(out, ProfileError):
            raise out
        return out
    if origin is tuple:
        (item_tp, _ellipsis) = typing.get_args(tp)
        if not isinstance(raw, list) or not raw:
            raise _fail(file, path, raw, f"a non-empty array of {item_tp.__name__} tables")
        return tuple(_convert(item_tp, f, r, file, f"{path}[{i}]") for i, r in enumerate(raw))
    if origin is Literal:
        choices = typing.get_args(tp)
        if raw not in choices:
            raise _fail(file, path, raw, "one of " + ", ".join(repr(c) for c in choices))
        return raw
    if tp is str:
        if not isinstance(raw, str) or not raw:
            raise _fail(file, path, raw, "a non-empty string")
        return raw
    if tp is bool:
        if not isinstance(raw, bool):
            raise _fail(file, path, raw, "true or false")
        return raw
    lo, hi, unit = f.metadata["lo"], f.metadata["hi"], f.metadata["unit"]
    if tp is int:
        if isinstance(raw, bool) or not isinstance(raw, int):
            raise _fail(file, path, raw, f"a whole number from {lo} to {hi}")
        if not lo <= raw <= hi:
            raise _fail(file, path, raw, f"a whole number from {lo} to {hi}")
        return raw
    if tp is float:
        unit_txt = "" if unit == "1" else f" {unit.replace('_', '/')}"
        if isinstance(raw, bool) or not isinstance(raw, (int, float)):
            raise _fail(file, path, raw, f"a number from {lo} to {hi}{unit_txt}")
        if not math.isfinite(raw):
            raise _fail(file, path, raw, f"a finite number from {lo} to {hi}{unit_txt}")
        if not lo <= raw <= hi:
            raise _fail(file, path, raw, f"a number from {lo} to {hi}{unit_txt}")
        return float(raw) * TO_SI[unit]
    raise TypeError(f"unsupported profile field type {tp!r}")  # a bug in this module


def _load(cls: type, path: Path) -> Any:
    file = str(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ProfileError(f"{file}: no such profile file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ProfileError(f"{file}: cannot be read ({exc})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ProfileError(f"{file}: not valid TOML ({exc})") from None
    out = _build(cls, data, file, "")
    if isinstance(out, ProfileError):
        raise out
    return out


def _in_file_units(value_si: float, unit: str) -> str:
    return f"{value_si / TO_SI[unit]:g}"


def _check_robot(p: RobotProfile, file: str) -> RobotProfile:
    c, fl = p.controller, p.flippers
    deg = functools.partial(_in_file_units, unit="deg")
    if c.incline_min >= c.incline_max:
        raise ProfileError(
            f"{file}: field 'controller.incline_min_deg' = {deg(c.incline_min)} must be below "
            f"'controller.incline_max_deg' = {deg(c.incline_max)}"
        )
    if fl.angle_min >= fl.angle_max:
        raise ProfileError(
            f"{file}: field 'flippers.angle_min_deg' = {deg(fl.angle_min)} must be below "
            f"'flippers.angle_max_deg' = {deg(fl.angle_max)}"
        )
    if not fl.angle_min <= c.folded_start <= fl.angle_max:
        raise ProfileError(
            f"{file}: field 'controller.folded_start_deg' = {deg(c.folded_start)} must lie within the "
            f"flipper range 'flippers.angle_min_deg' .. 'flippers.angle_max_deg' = "
            f"{deg(fl.angle_min)} .. {deg(fl.angle_max)}"
        )
    ratio = p.sim.physics_rate / p.imu.rate
    if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
        raise ProfileError(
            f"{file}: field 'sim.physics_rate_hz' = {p.sim.physics_rate:g} must be a whole multiple "
            f"of 'imu.rate_hz' = {p.imu.rate:g}"
        )
    for i, m in enumerate(c.free_fall_margin):
        if m.h > c.h_max:
            mm = functools.partial(_in_file_units, unit="mm")
            raise ProfileError(
                f"{file}: field 'controller.free_fall_margin[{i}].h_mm' = {mm(m.h)} must not exceed "
                f"'controller.h_max_mm' = {mm(c.h_max)}"
            )
    sv = p.supervisor
    least = max(2.0 / sv.control_rate, 2.0 / p.imu.rate)
    if sv.driver_command_timeout < least - 1e-12:
        raise ProfileError(
            f"{file}: field 'supervisor.driver_command_timeout_s' = {sv.driver_command_timeout:g} must be at "
            f"least two agent ticks and two IMU periods ({least:g} s at 'supervisor.control_rate_hz' = "
            f"{sv.control_rate:g}, 'imu.rate_hz' = {p.imu.rate:g}): shorter, the driver would stop between "
            "two commands of a healthy agent"
        )
    if p.ros2 is not None:
        _check_ros2(p.ros2, file)
    return p


def _check_ros2(r: Ros2Mapping, file: str) -> None:
    from shared.ros2 import names  # pure; no rosbags

    if not names.is_namespace(r.namespace):
        raise _fail(file, "ros2.namespace", r.namespace, names.NAMESPACE_RULE)
    if not names.is_node_name(r.node_name):
        raise _fail(file, "ros2.node_name", r.node_name, names.NODE_NAME_RULE)
    topics = ("imu_topic", "joint_states_topic", "cmd_vel_topic", "flipper_command_topic")
    for key in topics:
        if not names.is_topic_name(getattr(r, key)):
            raise _fail(file, f"ros2.{key}", getattr(r, key), names.NAME_RULE)
    seen: dict[str, str] = {}
    for key in topics:
        fqn = names.fully_qualified(getattr(r, key), r.namespace)
        if fqn in seen:
            raise ProfileError(
                f"{file}: field 'ros2.{key}' = {getattr(r, key)!r} is the same topic as 'ros2.{seen[fqn]}'"
            )
        seen[fqn] = key
    for key in ("track_left_sign", "track_right_sign", "flipper_front_sign", "flipper_rear_sign"):
        if getattr(r, key) not in (-1, 1):
            raise _fail(file, f"ros2.{key}", getattr(r, key), "-1 or 1")
    joints: dict[str, str] = {}
    for key in ("track_left_joint", "track_right_joint", "flipper_front_joint", "flipper_rear_joint"):
        name = getattr(r, key)
        if name in joints:
            raise ProfileError(f"{file}: field 'ros2.{key}' = {name!r} is the same joint as 'ros2.{joints[name]}'")
        joints[name] = key


PROFILE_ROOT_CANDIDATES = (
    Path(__file__).resolve().parent.parent / "profiles",  # source checkout / editable install
    Path(__file__).resolve().parent / "_profiles",  # wheel install
)


def profiles_root() -> Path:
    for cand in PROFILE_ROOT_CANDIDATES:
        if cand.is_dir():
            return cand
    return PROFILE_ROOT_CANDIDATES[0]


def resolve(kind: Literal["robots", "stairs"], name_or_path: str | Path) -> Path:
    """A profile name (``kenaf``) or a path to a TOML file."""
    s = str(name_or_path)
    if s.endswith(".toml") or "/" in s or "\\" in s:
        return Path(s)
    return profiles_root() / kind / f"{s}.toml"


def available(kind: Literal["robots", "stairs"]) -> list[str]:
    return sorted(p.stem for p in (profiles_root() / kind).glob("*.toml"))


def load_robot(name_or_path: str | Path) -> RobotProfile:
    path = resolve("robots", name_or_path)
    if not path.exists() and path.parent == profiles_root() / "robots":
        raise ProfileError(
            f"{path}: no robot profile named '{name_or_path}'; available: {', '.join(available('robots'))}"
        )
    return _check_robot(_load(RobotProfile, path), str(path))


def load_stairs(name_or_path: str | Path) -> StairProfile:
    path = resolve("stairs", name_or_path)
    if not path.exists() and path.parent == profiles_root() / "stairs":
        raise ProfileError(
            f"{path}: no stair profile named '{name_or_path}'; available: {', '.join(available('stairs'))}"
        )
    return _load(StairProfile, path)


def stairs_from_values(
    incline_deg: float,
    pitch_mm: float,
    steps: int,
    *,
    width_mm: float = 1000.0,
    riser: str = "vertical",
    tread_friction: float = 0.74,
    nosing_friction: float = 1.5,
    name: str = "custom",
) -> StairProfile:
    """Stairs typed by an operator, checked against the same field ranges as a file."""
    data = {
        "name": name,
        "incline_deg": incline_deg,
        "pitch_mm": pitch_mm,
        "steps": steps,
        "width_mm": width_mm,
        "riser": riser,
        "tread_friction": tread_friction,
        "nosing_friction": nosing_friction,
    }
    out = _build(StairProfile, data, "stair values", "")
    if isinstance(out, ProfileError):
        raise out
    return out
