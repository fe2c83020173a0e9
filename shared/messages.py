"""Every message that crosses zenoh, as msgspec Structs (msgpack on the wire).

SI units in every field (m, rad, s, m/s, rad/s); the unit is in the name.
``schema`` is the wire schema version; a message of another version is refused.
Decoding is strict (see :func:`decode`): a wrong type, a missing field, a
non-finite number, an unknown enum value or an oversized payload is refused
with :class:`WireError`, never a crash.
"""

from __future__ import annotations

import enum
from typing import Annotated, Literal

import msgspec

SCHEMA_VERSION = 1
MAX_PAYLOAD_BYTES = 8192


class WireError(ValueError):
    """A payload that is not a valid message; the text says what was wrong."""


# ---------------------------------------------------------------- enums


class Phase(str, enum.Enum):
    IDLE = "idle"
    ARMED = "armed"
    PITCH_UP_ASCEND = "pitch_up_ascend"
    NORMAL_CLIMBING_UP = "normal_climbing_up"
    PITCH_DOWN_ASCEND = "pitch_down_ascend"
    DESCEND_READY = "descend_ready"
    PITCH_UP_DESCEND = "pitch_up_descend"
    NORMAL_CLIMBING_DOWN = "normal_climbing_down"
    PITCH_DOWN_DESCEND = "pitch_down_descend"
    COMPLETED = "completed"
    PAUSED = "paused"
    MANUAL = "manual"
    SAFE_HOLD = "safe_hold"


class Direction(str, enum.Enum):
    ASCEND = "ascend"
    DESCEND = "descend"


class SupervisorState(str, enum.Enum):
    OK = "ok"
    HOLD = "hold"


class HoldReason(str, enum.Enum):
    """Why the supervisor holds, worst first (the order is the precedence)."""

    NONE = "none"
    ABORT = "abort"
    SENSOR_NONFINITE = "sensor_nonfinite"
    SENSOR_STALE = "sensor_stale"
    ATTITUDE_LIMIT = "attitude_limit"
    HEARTBEAT_LOST = "heartbeat_lost"
    FLIPPER_TRACKING = "flipper_tracking"
    LOOP_OVERRUN = "loop_overrun"


class EventKind(str, enum.Enum):
    PHASE = "phase"
    REFUSAL = "refusal"
    HOLD = "hold"
    RESET = "reset"
    CONTROL = "control"
    INFO = "info"


class RefusalCode(str, enum.Enum):
    NONE = "none"
    MALFORMED = "malformed"
    NOT_IN_CONTROL = "not_in_control"
    CONTROL_HELD = "control_held"
    INVALID_STAIRS = "invalid_stairs"
    NO_STAIRS = "no_stairs"
    NOT_IDLE = "not_idle"
    NOT_ARMED = "not_armed"
    NOT_RUNNING = "not_running"
    NOT_PAUSED = "not_paused"
    NOT_HOLDING = "not_holding"
    SENSORS_STALE = "sensors_stale"
    NOT_LEVEL = "not_level"
    HOLD_ACTIVE = "hold_active"
    NO_DEADMAN = "no_deadman"
    UNKNOWN_COMMAND = "unknown_command"


# ---------------------------------------------------------------- hardware boundary


class SensorFrame(msgspec.Struct, frozen=True, kw_only=True):
    """Driver -> agent, at the IMU rate. Body frame: x forward, y left, z up."""

    schema: int = SCHEMA_VERSION
    seq: int
    stamp_s: float  # robot (sensor) time of the IMU sample
    accel_mps2: tuple[float, float, float]  # specific force (reads +g on z at rest)
    gyro_radps: tuple[float, float, float]  # body angular rate
    track_left_m: float  # accumulated belt travel from the encoder counts
    track_right_m: float
    flipper_front_rad: float  # measured joint angle (0 = straight out, + = up)
    flipper_rear_rad: float


class ActuatorCommand(msgspec.Struct, frozen=True, kw_only=True):
    """Agent -> driver. Belt speeds (+ = forward) and flipper position targets."""

    schema: int = SCHEMA_VERSION
    seq: int
    stamp_s: float
    track_left_mps: float
    track_right_mps: float
    flipper_front_rad: float
    flipper_rear_rad: float


# ---------------------------------------------------------------- agent -> world


class Telemetry(msgspec.Struct, frozen=True, kw_only=True):
    schema: int = SCHEMA_VERSION
    robot_id: str
    seq: int
    stamp_s: float  # robot time
    phase: Phase
    direction: Direction | None
    armed: bool
    manual: bool
    pitch_rad: float
    roll_rad: float
    heading_error_rad: float | None  # None where it is not observable (off the slope)
    flipper_front_rad: float
    flipper_rear_rad: float
    flipper_front_ref_rad: float
    flipper_rear_ref_rad: float
    track_left_mps: float
    track_right_mps: float
    distance_m: float
    steps_passed: int
    supervisor: SupervisorState
    hold_reason: HoldReason
    controller: str  # operator id holding control, "" for none
    link_age_s: float  # age of the newest sensor frame at this tick


class Event(msgspec.Struct, frozen=True, kw_only=True):
    schema: int = SCHEMA_VERSION
    robot_id: str
    seq: int
    stamp_s: float
    kind: EventKind
    phase: Phase
    text: str
    code: str = ""  # a HoldReason or RefusalCode value, where one applies


# ---------------------------------------------------------------- operator -> agent


class _Command(msgspec.Struct, frozen=True, kw_only=True, tag_field="command"):
    schema: int = SCHEMA_VERSION
    request_id: str
    operator_id: str


class SetStairs(_Command, tag="set_stairs"):
    incline_rad: float
    pitch_m: float
    steps: int


class Arm(_Command, tag="arm"):
    direction: Direction


class Start(_Command, tag="start"):
    pass


class Pause(_Command, tag="pause"):
    pass


class Resume(_Command, tag="resume"):
    pass


class Abort(_Command, tag="abort"):
    pass


class Reset(_Command, tag="reset"):
    pass


class TakeControl(_Command, tag="take_control"):
    pass


class ReleaseControl(_Command, tag="release_control"):
    pass


class ManualOverride(_Command, tag="manual_override"):
    enable: bool


Command = SetStairs | Arm | Start | Pause | Resume | Abort | Reset | TakeControl | ReleaseControl | ManualOverride


class PlanPreview(msgspec.Struct, frozen=True, kw_only=True):
    """What the agent will do with the stairs it accepted (degrees/mm are for display only)."""

    feasible: bool
    reasons: list[str]
    values: dict[str, float]  # named thresholds and angles, SI


class Ack(msgspec.Struct, frozen=True, kw_only=True):
    schema: int = SCHEMA_VERSION
    request_id: str
    command: str
    accepted: bool
    code: RefusalCode
    text: str
    plan: PlanPreview | None = None


class Heartbeat(msgspec.Struct, frozen=True, kw_only=True):
    schema: int = SCHEMA_VERSION
    operator_id: str
    seq: int
    stamp_s: float  # the client's monotonic clock; the agent judges age on arrival


class ManualSetpoint(msgspec.Struct, frozen=True, kw_only=True):
    """Manual drive, valid only while ``deadman`` is held and the setpoint is fresh."""

    schema: int = SCHEMA_VERSION
    operator_id: str
    seq: int
    deadman: bool
    speed_mps: float  # main track speed, + = forward
    yaw_rate_radps: float  # + = turn left
    flipper_front_rate_radps: float
    flipper_rear_rate_radps: float
