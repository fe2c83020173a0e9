"""Pure text for the console: SI in, degrees / millimetres / labels out.

Nothing here knows Textual or zenoh; every function is a plain value-to-text
map, tested in tests/test_console_format.py.
"""

from __future__ import annotations

import math
import time

from shared.messages import (
    STALE_AFTER_S,
    ArmMode,
    AscendPreview,
    DescendPreview,
    Direction,
    Event,
    HoldReason,
    PauseReason,
    Phase,
    PlanPreview,
    Telemetry,
)

# ---------------------------------------------------------------- numbers


def deg(rad: float | None, *, signed: bool = True, digits: int = 1) -> str:
    """An angle (rad) in degrees, e.g. ``+29.8°``; ``—`` for None or a non-finite value."""
    if rad is None or not math.isfinite(rad):
        return "—"
    value = math.degrees(rad)
    if round(value, digits) == 0:
        value = 0.0  # no "-0.0°"
    return f"{value:{'+' if signed else ''}.{digits}f}°"


def mm(m: float | None, *, signed: bool = False) -> str:
    """A length (m) in whole millimetres, e.g. ``200 mm``."""
    if m is None or not math.isfinite(m):
        return "—"
    value = round(m * 1000.0)
    return f"{value:{'+' if signed else ''}d} mm"


def mm_per_s(mps: float | None) -> str:
    """A speed (m/s) in whole mm/s with its sign, e.g. ``+50 mm/s``."""
    if mps is None or not math.isfinite(mps):
        return "—"
    return f"{round(mps * 1000.0):+d} mm/s"


def metres(m: float | None) -> str:
    """A travelled distance (m) with two decimals, e.g. ``0.52 m``."""
    if m is None or not math.isfinite(m):
        return "—"
    return f"{m:.2f} m"


def seconds(s: float | None) -> str:
    """An age or duration (s): ``0.03 s``; ``—`` for None."""
    if s is None or not math.isfinite(s):
        return "—"
    return f"{s:.2f} s" if s < 10 else f"{s:.0f} s"


def clock_time(epoch_s: float) -> str:
    """Local wall-clock time of day, ``HH:MM:SS``, for log lines."""
    return time.strftime("%H:%M:%S", time.localtime(epoch_s))


# ---------------------------------------------------------------- phases

PHASE_LABELS: dict[Phase, str] = {
    Phase.IDLE: "IDLE",
    Phase.ARMED: "ARMED",
    Phase.PITCH_UP_ASCEND: "PITCH-UP ASCEND",
    Phase.NORMAL_CLIMBING_UP: "NORMAL CLIMBING-UP",
    Phase.PITCH_DOWN_ASCEND: "PITCH-DOWN ASCEND",
    Phase.DESCEND_READY: "DESCEND-READY",
    Phase.PITCH_UP_DESCEND: "PITCH-UP DESCEND",
    Phase.NORMAL_CLIMBING_DOWN: "NORMAL CLIMBING-DOWN",
    Phase.PITCH_DOWN_DESCEND: "PITCH-DOWN DESCEND",
    Phase.COMPLETED: "COMPLETED",
    Phase.PAUSED: "PAUSED",
    Phase.MANUAL: "MANUAL",
    Phase.SAFE_HOLD: "SAFE HOLD",
}

# The phases of one climb in the order the robot passes them (docs/console.md).
PHASE_SEQUENCE: dict[Direction, tuple[Phase, ...]] = {
    Direction.ASCEND: (Phase.IDLE, Phase.ARMED, Phase.PITCH_UP_ASCEND, Phase.NORMAL_CLIMBING_UP,
                       Phase.PITCH_DOWN_ASCEND, Phase.COMPLETED),
    Direction.DESCEND: (Phase.IDLE, Phase.ARMED, Phase.DESCEND_READY, Phase.PITCH_UP_DESCEND,
                        Phase.NORMAL_CLIMBING_DOWN, Phase.PITCH_DOWN_DESCEND, Phase.COMPLETED),
}

# Phases outside the sequence: shown as a banner over it.
OFF_SEQUENCE = frozenset({Phase.PAUSED, Phase.MANUAL, Phase.SAFE_HOLD})

CLIMBING = frozenset(PHASE_SEQUENCE[Direction.ASCEND][2:-1] + PHASE_SEQUENCE[Direction.DESCEND][2:-1])


def phase_label(phase: Phase | None) -> str:
    return "NO TELEMETRY" if phase is None else PHASE_LABELS[phase]


def phase_class(phase: Phase | None) -> str:
    """The CSS class of the phase banner: how loud the phase is."""
    if phase is None:
        return "phase-unknown"
    if phase is Phase.SAFE_HOLD:
        return "phase-hold"
    if phase in (Phase.PAUSED, Phase.ARMED):
        return "phase-caution"
    if phase is Phase.MANUAL:
        return "phase-manual"
    if phase in CLIMBING:
        return "phase-climbing"
    return "phase-rest"


def sequence_position(phase: Phase | None, direction: Direction) -> int | None:
    """Index of ``phase`` in the direction's sequence, None when it is not in it."""
    seq = PHASE_SEQUENCE[direction]
    return seq.index(phase) if phase in seq else None


def direction_label(direction: Direction | None) -> str:
    return {Direction.ASCEND: "ASCENT", Direction.DESCEND: "DESCENT", None: "—"}[direction]


def hold_text(reason: HoldReason) -> str:
    """A hold reason for people: ``heartbeat lost`` from ``heartbeat_lost``."""
    return reason.value.replace("_", " ")


# ---------------------------------------------------------------- pause vs hold, continue / retreat

# Automatic pauses: the climb goes on by itself (an operator's pause waits for resume).
PAUSES_BY_ITSELF = frozenset({PauseReason.SENSOR_GAP, PauseReason.LOOP_OVERRUN})
# The keys that arm a recovery after a hold on the flight (console/screens/main.py binds them).
RECOVERY_KEYS = {ArmMode.CONTINUE: "g", ArmMode.RETREAT: "b"}


def pause_text(reason: PauseReason) -> str:
    """Why motion is paused, and whether it goes on by itself: ``sensor gap: goes on by itself``."""
    if reason is PauseReason.NONE:
        return ""
    if reason is PauseReason.OPERATOR:
        return "paused by an operator: [r] resume"
    if reason is PauseReason.SLIPPING:
        return "slipping: holds, then reset and retreat"
    if reason is PauseReason.STAIRS_MISMATCH:
        return "stairs mismatch: set the stairs and [r] resume, or abort"
    return f"{reason.value.replace('_', ' ')}: goes on by itself"


def phase_suffix(tel: Telemetry | None) -> str:
    """What the phase banner adds to the phase: the hold reason, or the pause's."""
    if tel is None:
        return ""
    if tel.phase is Phase.SAFE_HOLD:
        return hold_text(tel.hold_reason).upper()
    if tel.pause_reason is PauseReason.OPERATOR:
        return "BY AN OPERATOR: [r] resume"  # (the key stays lower case: R is reset)
    if tel.pause_reason is PauseReason.STAIRS_MISMATCH:
        return "STAIRS MISMATCH: set the stairs and [r] resume, or abort"
    if tel.pause_reason is not PauseReason.NONE:
        return pause_text(tel.pause_reason).upper()
    return ""


def recovery_text(modes: list[ArmMode] | tuple[ArmMode, ...]) -> str:
    """The recovery keys on offer: ``[g] continue · [b] retreat`` ("" for none)."""
    return " · ".join(f"[{RECOVERY_KEYS[mode]}] {mode.value}" for mode in modes if mode in RECOVERY_KEYS)


def next_step(tel: Telemetry | None) -> str:
    """What the operator can do next: the robot's hint, with the console's recovery keys."""
    if tel is None or not tel.hint:
        return ""
    keys = recovery_text(tel.recovery) if tel.phase is Phase.IDLE else ""
    return f"{tel.hint} ({keys})" if keys else tel.hint


# ---------------------------------------------------------------- link

def link_text(robot_id: str | None, age_s: float | None, alive: bool, stale_after_s: float = STALE_AFTER_S) -> str:
    """The link state in words: NO ROBOT, WAITING, LINK OK, or STALE (with the age)."""
    if robot_id is None:
        return "NO ROBOT: waiting for an agent on zenoh"
    gone = "" if alive else "; agent gone"
    if age_s is None:
        return f"WAITING for telemetry{gone}"
    if age_s > stale_after_s:
        return f"STALE {seconds(age_s)}{gone}"
    # to 0.1 s: a fresh link's age jitters by tens of ms every refresh, which would only flicker
    return "LINK OK <0.1 s" if age_s < 0.1 else f"LINK OK {age_s:.1f} s"


# An open loopback set-up (the demo: no mutual TLS, no access control) binds no operator to
# a certificate: any process on the machine may send in any operator's name.
OPEN_LOOPBACK_TEXT = "open loopback: anyone on this machine may command"


# ---------------------------------------------------------------- events


def event_line(event: Event, received_epoch_s: float) -> str:
    """One event-log line: local time, robot time, kind, text (and code)."""
    code = f" [{event.code}]" if event.code and event.code not in event.text else ""
    return f"{clock_time(received_epoch_s)} t={event.stamp_s:8.2f}s {event.kind.value:<8} {event.text}{code}"


# ---------------------------------------------------------------- plan preview

# The rows of each direction's preview, in display order: (field of its part, label with the
# equation). Each name is a field of that direction's Struct (AscendPreview, DescendPreview:
# SI, the unit in the suffix); tests/test_console_format.py fails if one is renamed.
_NORMAL_ROWS = (  # both directions' normal climbing references
    ("normal_front_rad", "normal front flipper (eq. 5)"),
    ("normal_rear_rad", "normal rear flipper (eq. 5)"),
)
PREVIEW_ROWS: dict[Direction, tuple[tuple[str, str], ...]] = {
    Direction.ASCEND: _NORMAL_ROWS + (
        ("pitch_up_exit_pitch_rad", "pitch-up → normal at (eq. 9)"),
        ("h_m", "free-fall margin h (eq. 10)"),
        ("pitch_down_front_rad", "pitch-down front flipper (eq. 10)"),
        ("pitch_down_rear_rad", "pitch-down rear flipper (eq. 12)"),
        ("switch_distance_m", "pitch-down at travel (eq. 14)"),
    ),
    Direction.DESCEND: _NORMAL_ROWS + (
        ("ready_rear_rad", "descend-ready rear flipper (eq. 17)"),
        ("ready_level_pitch_rad", "ready → pitch-up at (eq. 20)"),
        ("normal_entry_pitch_rad", "pitch-up → normal at (eq. 26)"),
        ("critical_pitch_rad", "critical pitch (eq. 28)"),
        ("pitch_down_pitch_rad", "normal → pitch-down below (eq. 29)"),
    ),
}


def preview_value(name: str, value: float) -> str:
    """A preview value by its unit suffix: ``_rad`` → degrees, ``_m`` → mm, ``_mps`` → mm/s, ``_s`` → s."""
    if name.endswith("_rad"):
        return deg(value)
    if name.endswith("_mps"):
        return mm_per_s(value)
    if name.endswith("_m"):
        return mm(value)
    if name.endswith("_s"):
        return seconds(value)
    return f"{value:g}"


def preview_part(preview: PlanPreview, direction: Direction) -> AscendPreview | DescendPreview | None:
    """The preview's plan of ``direction``; None when that direction was not planned."""
    return preview.ascend if direction is Direction.ASCEND else preview.descend


def preview_rows(preview: PlanPreview, direction: Direction) -> list[tuple[str, str]]:
    """(label, value) rows of a preview for one direction, in display order; a value the
    plan has not got (a refused direction's thresholds) has no row."""
    part = preview_part(preview, direction)
    if part is None:
        return []
    rows = [(name, label, getattr(part, name)) for name, label in PREVIEW_ROWS[direction]]
    return [(label, preview_value(name, value)) for name, label, value in rows if value is not None]


def reasons_for(preview: PlanPreview, direction: Direction) -> list[str]:
    """The refusal reasons that concern ``direction``: its plan's own; the preview's
    reasons when that direction was not planned at all (the values are not stairs)."""
    part = preview_part(preview, direction)
    return list(preview.reasons if part is None else part.reasons)


def stairs_summary(incline_rad: float, pitch_m: float, steps: int) -> str:
    """``4 steps, 30°, 200 mm`` for the confirm dialog and the result line."""
    angle = f"{math.degrees(incline_rad):.1f}".removesuffix(".0")
    return f"{steps} step{'s' if steps != 1 else ''}, {angle}°, {mm(pitch_m)}"


def feasible_for(preview: PlanPreview, direction: Direction) -> bool:
    """Whether the preview allows climbing in ``direction``: its plan is there and feasible."""
    part = preview_part(preview, direction)
    return part is not None and part.feasible
