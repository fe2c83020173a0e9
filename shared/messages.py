"""Every message that crosses zenoh, as msgspec Structs (msgpack on the wire).

SI units in every field (m, rad, s, m/s, rad/s); the unit is in the name.
``schema`` is the wire schema version; a message of another version is refused.
Decoding is strict (see :mod:`shared.wire`, re-exported here): a wrong type, a
missing or unknown field, a non-finite number, an unknown enum value, another
schema version, a malformed id or an oversized payload is refused with
:class:`WireError`, never a crash. The refusal rules are in docs/messages.md.

Constructing a Struct in code checks nothing (msgspec does not validate on
``__init__``): the pure core may hold a NaN sensor reading and let the
supervisor judge it. Only the wire refuses, both ways: :func:`encode` refuses
what :func:`decode` would refuse.
"""

from __future__ import annotations

import enum
import re
from typing import Annotated, Any, Literal

import msgspec

__all__ = [
    "SCHEMA_VERSION",
    "MAX_PAYLOAD_BYTES",
    "MAX_JSON_BYTES",
    "ID_PATTERN",
    "ID_RULE",
    "WireError",
    "Phase",
    "AT_REST_PHASES",
    "STALE_AFTER_S",
    "Direction",
    "SupervisorState",
    "HoldReason",
    "PauseReason",
    "ArmMode",
    "EventKind",
    "RefusalCode",
    "EVENT_CODES",
    "SensorFrame",
    "ActuatorCommand",
    "Telemetry",
    "Event",
    "FAILURE_MODES",
    "FailureMode",
    "GroundTruthFailure",
    "StairsInUse",
    "RobotState",
    "SetStairs",
    "Arm",
    "Start",
    "Pause",
    "Resume",
    "Abort",
    "Reset",
    "TakeControl",
    "ReleaseControl",
    "ManualOverride",
    "Disarm",
    "Command",
    "COMMANDS",
    "AscendPreview",
    "DescendPreview",
    "PlanPreview",
    "Ack",
    "Heartbeat",
    "ManualSetpoint",
    "MESSAGE_TYPES",
]  # and encode, decode, ... from shared.wire, loaded on first use (__getattr__ at the end)

SCHEMA_VERSION = 2  # 2: typed PlanPreview, GroundTruthFailure, RobotState, Telemetry.pause_reason/recovery/hint, Arm.mode,
# HoldReason imu_stuck and untrusted_sensor_stream, session_id and seq on commands, session_id on heartbeats and setpoints
MAX_PAYLOAD_BYTES = 8192  # msgpack on zenoh; the largest real message (an Ack with a plan) is < 4 kB
MAX_JSON_BYTES = 4 * MAX_PAYLOAD_BYTES  # one JSON line in a file: floats and escapes grow in text

# robot_id, operator_id, request_id: safe in logs, file names and zenoh key chunks.
ID_PATTERN = re.compile(r"[A-Za-z0-9_.@-]{1,64}")  # use with fullmatch
ID_RULE = "1-64 letters, digits, '_', '-', '.' or '@'"

# Wire integers stay within msgpack's signed 64-bit range, so JSON and msgpack agree.
_INT64_MAX = 2**63 - 1
Seq = Annotated[int, msgspec.Meta(ge=0, le=_INT64_MAX)]  # per-sender counter, from 0
Count = Annotated[int, msgspec.Meta(ge=0, le=_INT64_MAX)]
Int64 = Annotated[int, msgspec.Meta(ge=-_INT64_MAX - 1, le=_INT64_MAX)]


class WireError(ValueError):
    """A payload that is not a valid message; the text says what was wrong.

    ``kind`` sorts the refusal for the receiver: ``"empty"``, ``"too_large"``,
    ``"malformed"`` (not msgpack / JSON at all), ``"invalid"`` (types, fields,
    enums, ranges, tuple lengths), ``"nonfinite"`` (a NaN or infinite number),
    ``"version"`` (another ``schema``), ``"id"`` (a bad robot/operator/request id)
    or ``"unencodable"`` (encode was given something that is not a message).
    """

    MAX_TEXT = 400  # characters; a hostile payload must not flood a log line

    def __init__(self, text: str, kind: str = "invalid") -> None:
        # one line, whatever the payload put into the text (field names, values)
        line = "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)
        if len(line) > self.MAX_TEXT:
            line = line[: self.MAX_TEXT - 3] + "..."
        super().__init__(line)
        self.kind = kind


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


# Phases in which the robot neither moves nor is armed: the only ones in which the stairs may
# change and an arm may begin, and in which the supervisor's ``armed_or_moving`` is False. One
# set for the FSM, the agent's commands, the console's pre-arm checks and the demo's settle.
AT_REST_PHASES = frozenset({Phase.IDLE, Phase.COMPLETED})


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
    UNTRUSTED_SENSOR_STREAM = "untrusted_sensor_stream"  # frames whose stamps go back or run ahead
    SENSOR_NONFINITE = "sensor_nonfinite"
    IMU_STUCK = "imu_stuck"  # bit-identical IMU readings for N frames while the tracks move
    SENSOR_STALE = "sensor_stale"
    ATTITUDE_LIMIT = "attitude_limit"
    HEARTBEAT_LOST = "heartbeat_lost"
    FLIPPER_TRACKING = "flipper_tracking"
    SLIPPING = "slipping"  # belts ran on the flight with no progress signature (a slipping pause that lasted)
    LOOP_OVERRUN = "loop_overrun"


class PauseReason(str, enum.Enum):
    """Why motion is paused without a hold (docs/safety.md, "Graded responses").

    ``operator``: an operator's pause; only the holder's resume goes on.
    ``sensor_gap`` and ``loop_overrun``: a short, harmless interruption the
    supervisor judged; the climb goes on by itself once it is over, and it
    becomes a latched hold (``sensor_stale``, ``loop_overrun``) past the grace time.
    ``slipping``: the belts ran on the flight with no progress signature for the
    slip travel; it never ends by itself and latches ``slipping`` past the grace time.
    ``stairs_mismatch``: the online stair check measured another inclination than
    the one entered; waits for the operator (set_stairs then resume, resume, or abort).
    """

    NONE = "none"
    OPERATOR = "operator"
    SENSOR_GAP = "sensor_gap"
    LOOP_OVERRUN = "loop_overrun"
    SLIPPING = "slipping"
    STAIRS_MISMATCH = "stairs_mismatch"


class ArmMode(str, enum.Enum):
    """What an ``Arm`` arms: a climb from a landing, or a recovery after a hold on the flight
    (docs/autonomy.md, "Continue or retreat")."""

    START = "start"  # a climb from the landing, level (the usual two steps)
    CONTINUE = "continue"  # finish the climb that was held, from where the robot is
    RETREAT = "retreat"  # go back to the landing the held climb started from


class EventKind(str, enum.Enum):
    PHASE = "phase"
    REFUSAL = "refusal"
    HOLD = "hold"
    RESET = "reset"
    CONTROL = "control"
    INFO = "info"
    PAUSE = "pause"  # an automatic pause began or ended (code: its PauseReason)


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
    NO_RECOVERY = "no_recovery"  # arm continue/retreat: no held climb to recover, or its place is unknown
    REPLAYED = "replayed"  # this session's seq did not advance, or the request id was seen before
    IDENTITY_MISMATCH = "identity_mismatch"  # the body's operator_id is not the name in the key


# Event.code: a HoldReason, PauseReason or RefusalCode value where one applies, else "".
EVENT_CODES = frozenset({""} | {h.value for h in HoldReason} | {p.value for p in PauseReason}
                        | {r.value for r in RefusalCode})
MAX_HINT = 200  # characters of Telemetry.hint


class _Wire(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """Every wire Struct: immutable, keyword-only, unknown fields refused on decode."""


# ---------------------------------------------------------------- hardware boundary


class SensorFrame(_Wire, kw_only=True):
    """Driver -> agent, at the IMU rate. Body frame: x forward, y left, z up."""

    schema: int = SCHEMA_VERSION
    seq: Seq
    stamp_s: float  # robot (sensor) time of the IMU sample
    accel_mps2: tuple[float, float, float]  # specific force (reads +g on z at rest)
    gyro_radps: tuple[float, float, float]  # body angular rate
    track_left_m: float  # accumulated belt travel from the encoder counts
    track_right_m: float
    flipper_front_rad: float  # measured joint angle (0 = straight out, + = up)
    flipper_rear_rad: float


class ActuatorCommand(_Wire, kw_only=True):
    """Agent -> driver. Belt speeds (+ = forward) and flipper position targets."""

    schema: int = SCHEMA_VERSION
    seq: Seq
    stamp_s: float
    track_left_mps: float
    track_right_mps: float
    flipper_front_rad: float
    flipper_rear_rad: float


# ---------------------------------------------------------------- agent -> world


# Telemetry older than this (s since it arrived, on the receiver's clock) is STALE: the console
# disables arming and every moving command, the monitor and the demo's settle say so. One limit
# for every receiver; several telemetry periods, well within supervisor.heartbeat_timeout_s.
STALE_AFTER_S = 0.5


class Telemetry(_Wire, kw_only=True):
    """Agent -> consoles and monitors: the robot's state at one control tick."""

    schema: int = SCHEMA_VERSION
    robot_id: str
    seq: Seq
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
    steps_passed: Count
    supervisor: SupervisorState
    hold_reason: HoldReason
    controller: str  # operator id holding control, "" for none (an id or "", see ID_RULE)
    link_age_s: float  # age of the newest sensor frame at this tick
    pause_reason: PauseReason = PauseReason.NONE  # why motion is paused without a hold; none when not
    recovery: list[ArmMode] = msgspec.field(default_factory=list)  # continue/retreat offered after a hold on the flight
    hint: Annotated[str, msgspec.Meta(max_length=MAX_HINT)] = ""  # what the operator can do next, for people
    # the largest 20 ms mean body acceleration (g) of the last 0.5 s, from the IMU and the attitude
    # estimate (the simulator's excessive_shock judge measures the same on ground truth); None: not measured
    shock_g: float | None = None


class Event(_Wire, kw_only=True):
    """Agent -> consoles and monitors: a phase change, refusal, hold, reset or note."""

    schema: int = SCHEMA_VERSION
    robot_id: str
    seq: Seq
    stamp_s: float
    kind: EventKind
    phase: Phase
    text: str
    code: str = ""  # a HoldReason or RefusalCode value, where one applies (EVENT_CODES)


class StairsInUse(_Wire, kw_only=True):
    """The stairs the agent accepted (the last set_stairs it took), SI."""

    incline_rad: float  # θs
    pitch_m: float  # p
    steps: Int64  # n


class RobotState(_Wire, kw_only=True):
    """Agent -> whoever asks (the ``state`` queryable): the robot's state now, for those who join late.

    What a console or monitor that was there all along knows from telemetry and
    the events: the phase and, in words, why the robot is in it (a hold's or a
    pause's reason), the stairs in use and who holds control. Taken from the
    agent's newest tick.
    """

    schema: int = SCHEMA_VERSION
    robot_id: str
    stamp_s: float  # robot time (the agent's clock) of the tick this state is from
    event_seq: Seq  # seq of the newest event the agent had published by then; 0 before any
    phase: Phase
    direction: Direction | None
    armed: bool
    supervisor: SupervisorState
    hold_reason: HoldReason
    hold_text: str  # the supervisor's reason in words while it holds, else ""
    phase_text: str  # the text of the event that began this phase, e.g. "normal_climbing_up → paused: paused by op-a"
    stairs: StairsInUse | None  # None until the agent accepted stairs
    controller: str  # operator id holding control, "" for none


# ---------------------------------------------------------------- simulator ground truth -> tests, monitors

# The paper's four failure modes (§3.3), as the simulator's ground-truth judges name them.
FailureMode = Literal["slipping", "falling_backward", "direction_error", "excessive_shock"]
FAILURE_MODES: tuple[str, ...] = ("slipping", "falling_backward", "direction_error", "excessive_shock")
MAX_FAILURE_DETAIL = 200  # characters of a failure's description


class GroundTruthFailure(_Wire, kw_only=True):
    """Simulator driver -> missions, monitors, consoles: one failure its ground-truth judges saw.

    Never read by the agent (it runs on internal sensors only). ``t_s`` is the
    simulation time (s) the failure began; ``seq`` counts this driver's failures from 0.
    """

    schema: int = SCHEMA_VERSION
    robot_id: str
    seq: Seq
    mode: FailureMode
    t_s: float
    detail: Annotated[str, msgspec.Meta(max_length=MAX_FAILURE_DETAIL)]


# ---------------------------------------------------------------- operator -> agent


class _Command(_Wire, kw_only=True, tag_field="command"):
    """Operator -> agent, as the payload of a zenoh query; the ``command`` field is the tag.

    ``operator_id`` must be the name in the query's key (``cmd/<command>/<name>``, the
    name the router's access control binds to a certificate); ``session_id`` and ``seq``
    are the sending client's session and its counter, strictly increasing within the
    session: the agent refuses a command that does not advance it, or whose
    ``request_id`` it has seen, as ``replayed`` (docs/security.md).
    """

    schema: int = SCHEMA_VERSION
    request_id: str
    operator_id: str
    session_id: str  # the client session's random id
    seq: Seq  # the session's counter: strictly increasing over its commands, heartbeats, setpoints


class SetStairs(_Command, tag="set_stairs"):
    """The stairs to climb; range-checked by the agent against the robot profile."""

    incline_rad: float
    pitch_m: float
    steps: Int64


class Arm(_Command, tag="arm"):
    """Arm a climb. ``mode`` start: ``direction`` is required (the climb from this landing).
    continue / retreat: ``direction`` may be null (the held climb decides: continue keeps its
    direction, retreat reverses it); if given it must be the direction the robot will drive."""

    direction: Direction | None
    mode: ArmMode = ArmMode.START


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


class Disarm(_Command, tag="disarm"):
    """Armed but not started: back to idle now, rather than at the auto-disarm."""


Command = (SetStairs | Arm | Start | Pause | Resume | Abort | Reset | TakeControl | ReleaseControl | ManualOverride
           | Disarm)

# command tag (the ``command`` field and the last key chunk, keys.command) -> its Struct
COMMANDS: dict[str, type[_Command]] = {
    c.__struct_config__.tag: c  # type: ignore[misc]
    for c in (SetStairs, Arm, Start, Pause, Resume, Abort, Reset, TakeControl, ReleaseControl, ManualOverride,
              Disarm)
}


class _DirectionPreview(_Wire, kw_only=True):
    """One direction's plan of the stairs: feasible or why not, and what it will use (SI).

    The normal climbing references exist for any stairs the plan could look at; a
    value that needs the direction's laws is None when that direction is refused.
    """

    feasible: bool
    reasons: list[str]  # why this direction is refused, each a sentence with its figures; [] when feasible
    speed_mps: float  # main track speed, + = forward (ascend), - = backward (descend)
    normal_front_rad: float  # front flipper in normal climbing, Δf, eq. (5)
    normal_rear_rad: float  # rear flipper in normal climbing, Δr, eq. (5)


class AscendPreview(_DirectionPreview, kw_only=True):
    """Climbing up: thresholds and references of eqs. (9)-(14)."""

    pitch_up_exit_pitch_rad: float | None  # pitch-up → normal climbing at pitch θs − e_p, eq. (9)
    h_m: float | None  # free-fall margin h, eq. (10)
    pitch_down_front_rad: float | None  # pitch-down front flipper, eq. (10)
    pitch_down_rear_rad: float | None  # pitch-down rear flipper, eq. (12)
    switch_distance_m: float | None  # normal → pitch-down at this travel, eq. (14)


class DescendPreview(_DirectionPreview, kw_only=True):
    """Climbing down: thresholds and references of eqs. (17)-(29)."""

    ready_rear_rad: float | None  # descend-ready rear flipper θde, eq. (17)
    ready_level_pitch_rad: float | None  # descend-ready → pitch-up at pitch −e_p, eq. (20)
    normal_entry_pitch_rad: float | None  # pitch-up → normal climbing-down at pitch θs − e_p, eq. (26)
    critical_pitch_rad: float | None  # eq. (28)
    pitch_down_pitch_rad: float | None  # normal → pitch-down below this pitch, eq. (29)


class PlanPreview(_Wire, kw_only=True):
    """What the agent will do with the stairs (SI; degrees/mm are for display only).

    ``ascend`` and ``descend`` are each direction's plan, None for a direction not
    planned (the console's local preview plans one; stairs that are not even stairs,
    none). ``feasible`` is either direction's; ``reasons`` is every reason of a
    refused direction, prefixed with it (``"descend: ..."``) unless both share it:
    the list the Ack's text gives. Read a direction's own from its part.
    """

    feasible: bool
    reasons: list[str]
    incline_rad: float  # θs
    pitch_m: float  # p
    steps: Int64  # n
    ascend: AscendPreview | None
    descend: DescendPreview | None


class Ack(_Wire, kw_only=True):
    """The agent's reply to a command query. ``request_id`` is the command's, or ""
    when the command could not be read (code MALFORMED); ``command`` is its tag."""

    schema: int = SCHEMA_VERSION
    request_id: str
    command: Annotated[str, msgspec.Meta(max_length=64)]
    accepted: bool
    code: RefusalCode
    text: str
    plan: PlanPreview | None = None


class Heartbeat(_Wire, kw_only=True):
    """Operator -> agent: this console is alive (its loss holds the robot)."""

    schema: int = SCHEMA_VERSION
    operator_id: str  # must be the name in the key (op/<name>/heartbeat)
    session_id: str  # the client session's random id
    seq: Seq  # strictly increasing within the session; a beat that does not advance is ignored
    stamp_s: float  # the client's monotonic clock; the agent judges age on arrival


class ManualSetpoint(_Wire, kw_only=True):
    """Manual drive, valid only while ``deadman`` is held and the setpoint is fresh."""

    schema: int = SCHEMA_VERSION
    operator_id: str  # must be the name in the key (op/<name>/manual)
    session_id: str  # the client session's random id
    seq: Seq  # strictly increasing within the session
    deadman: bool
    speed_mps: float  # main track speed, + = forward
    yaw_rate_radps: float  # + = turn left
    flipper_front_rate_radps: float
    flipper_rear_rate_radps: float


# every top-level message type (what decode accepts; Command is the tagged union)
MESSAGE_TYPES: tuple[Any, ...] = (
    SensorFrame,
    ActuatorCommand,
    Telemetry,
    Event,
    GroundTruthFailure,
    RobotState,
    *COMMANDS.values(),
    Command,
    Ack,
    Heartbeat,
    ManualSetpoint,
)

_WIRE_API = frozenset({"encode", "decode", "decode_command", "encode_json", "decode_json"})


def __getattr__(name: str) -> Any:
    """The codec lives in shared.wire (it imports this module); reach it from here too."""
    if name in _WIRE_API:
        from shared import wire

        return getattr(wire, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
