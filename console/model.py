"""What the console knows at one moment, and what it allows: pure, no Textual, no zenoh.

:class:`ConsoleView` is an immutable snapshot the app builds on every refresh.
:func:`prearm_checks` lists what must hold before arming (the ARM button is
enabled only when all pass); :func:`local_refusal` says why a key is refused
here without asking the robot. The agent re-checks everything: these checks
only keep the operator from sending what cannot work, and say why.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping
from dataclasses import dataclass, field

from console import format as fmt
from console.validate import StairsForm
from shared.messages import AT_REST_PHASES, STALE_AFTER_S, ArmMode, Direction, Phase, PlanPreview, SupervisorState, Telemetry


class Link(str, enum.Enum):
    NO_ROBOT = "no_robot"  # nothing selected (none discovered yet)
    WAITING = "waiting"  # selected, no telemetry yet
    OK = "ok"
    STALE = "stale"  # newest telemetry older than the limit


@dataclass(frozen=True)
class SentStairs:
    """The stairs this console last sent, and the agent's answer (SI)."""

    incline_rad: float
    pitch_m: float
    steps: int
    accepted: bool
    preview: PlanPreview | None
    text: str


# Commands that move the robot or change what it will do: never from an observer,
# never over a stale link. Abort and pause only take motion away: always allowed.
MOVING_COMMANDS = frozenset({"set_stairs", "arm", "start", "resume", "reset", "manual_override", "drive",
                             "arm_continue", "arm_retreat", "disarm"})
CONTROL_COMMANDS = frozenset({"take_control", "release_control"})
SAFETY_COMMANDS = frozenset({"abort", "pause"})


@dataclass(frozen=True)
class ConsoleView:
    robot_id: str | None
    alive: bool
    telemetry: Telemetry | None
    age_s: float | None  # s since the newest telemetry arrived, None: never
    operator_id: str
    observer: bool
    form: StairsForm | None  # None while a field is invalid
    form_errors: Mapping[str, str] = field(default_factory=dict)
    sent: SentStairs | None = None
    level_tolerance_rad: float = math.radians(5.0)
    stale_after_s: float = STALE_AFTER_S
    just_armed: bool = False  # this console's Arm was accepted and telemetry has not caught up yet
    open_loopback: bool = False  # loopback without mutual TLS: anyone on this machine may command

    @property
    def link(self) -> Link:
        if self.robot_id is None:
            return Link.NO_ROBOT
        if self.age_s is None or self.telemetry is None:
            return Link.WAITING
        return Link.STALE if self.age_s > self.stale_after_s else Link.OK

    @property
    def phase(self) -> Phase | None:
        return None if self.telemetry is None else self.telemetry.phase

    @property
    def in_control(self) -> bool:
        return self.telemetry is not None and self.telemetry.controller == self.operator_id

    @property
    def direction(self) -> Direction:
        """The direction chosen in the form (ascend while the form is invalid)."""
        return self.form.direction if self.form is not None else Direction.ASCEND

    def sent_matches_form(self) -> bool:
        s, f = self.sent, self.form
        return s is not None and f is not None and f.same_stairs(s.incline_rad, s.pitch_m, s.steps)


@dataclass(frozen=True)
class Check:
    name: str
    ok: bool
    detail: str
    short: str = ""  # the detail in a few words, for a narrow screen ("" = the detail itself)

    @property
    def brief(self) -> str:
        return self.short or self.detail


def _link_check(v: ConsoleView) -> Check:
    link = v.link
    if link is Link.OK:
        return Check("link", True, f"telemetry fresh (under {fmt.seconds(v.stale_after_s)} old)", "fresh")
    if link is Link.NO_ROBOT:
        return Check("link", False, "no robot selected")
    if link is Link.WAITING:
        return Check("link", False, "no telemetry from the robot yet", "no telemetry yet")
    return Check("link", False, f"telemetry STALE: {fmt.seconds(v.age_s)} old (limit {fmt.seconds(v.stale_after_s)})",
                 f"STALE {fmt.seconds(v.age_s)} (> {fmt.seconds(v.stale_after_s)})")


def _control_check(v: ConsoleView) -> Check:
    if v.observer:
        return Check("control", False, "observer console (--observer): it never takes control", "observer: never")
    t = v.telemetry
    if t is None:
        return Check("control", False, "unknown: no telemetry")
    if t.controller == v.operator_id:
        return Check("control", True, f"you ({v.operator_id}) hold control", "you hold it")
    if not t.controller:
        return Check("control", False, "nobody holds control: take it [c]", "nobody: take it [c]")
    return Check("control", False, f"'{t.controller}' holds control", f"held by {t.controller}")


def _robot_checks(v: ConsoleView) -> list[Check]:
    t = v.telemetry
    if t is None:
        return [Check("phase", False, "unknown: no telemetry"), Check("supervisor", False, "unknown: no telemetry"),
                Check("level", False, "unknown: no telemetry")]
    if t.phase in AT_REST_PHASES:
        phase = Check("phase", True, f"robot {fmt.phase_label(t.phase)}")
    elif t.phase is Phase.SAFE_HOLD:
        phase = Check("phase", False, "robot in SAFE HOLD: reset first [R]", "SAFE HOLD: reset [R]")
    else:
        phase = Check("phase", False, f"robot in {fmt.phase_label(t.phase)}, not idle", fmt.phase_label(t.phase))
    if t.supervisor is SupervisorState.OK:
        sup = Check("supervisor", True, "no hold")
    else:
        sup = Check("supervisor", False, f"holding: {fmt.hold_text(t.hold_reason)}")
    tol = v.level_tolerance_rad
    tilted = [f"{name} {fmt.deg(a)}" for name, a in (("pitch", t.pitch_rad), ("roll", t.roll_rad)) if abs(a) > tol]
    limit = f"±{fmt.deg(tol, signed=False)}"
    level = Check("level", not tilted, ("not level: " + ", ".join(tilted) + f" (limit {limit})")
                  if tilted else f"level within {limit}", ", ".join(tilted) + f" ({limit})" if tilted else f"within {limit}")
    return [phase, sup, level]


def _stairs_checks(v: ConsoleView) -> list[Check]:
    if v.form is None:
        bad = "; ".join(f"{k}: {e}" for k, e in v.form_errors.items()) or "invalid"
        return [Check("stairs", False, f"form has errors ({bad})", "form has errors"),
                Check("plan", False, "no valid stairs")]
    s = v.sent
    if s is None:
        stairs = Check("stairs", False, "not sent to the robot yet [s]", "not sent yet [s]")
    elif not s.accepted:
        stairs = Check("stairs", False, "the robot refused the stairs sent", "refused by the robot")
    elif not v.sent_matches_form():
        stairs = Check("stairs", False, "the form changed since the robot accepted the stairs: send again [s]",
                       "form changed: send [s]")
    else:
        what = fmt.stairs_summary(s.incline_rad, s.pitch_m, s.steps)
        stairs = Check("stairs", True, f"robot has {what}", what)
    if s is None or s.preview is None or not v.sent_matches_form():
        plan = Check("plan", False, "the robot's plan comes with its answer to [s]", "comes with [s]")
    elif fmt.feasible_for(s.preview, v.direction):
        plan = Check("plan", True, f"robot's plan feasible to {v.direction.value}", f"feasible to {v.direction.value}")
    else:
        why = fmt.reasons_for(s.preview, v.direction) or ["refused"]
        plan = Check("plan", False, f"{v.direction.value} refused: {why[0]}")
    return [stairs, plan]


def prearm_checks(v: ConsoleView) -> list[Check]:
    """Everything the console checks before it sends Arm, in the order shown."""
    return [_link_check(v), _control_check(v), *_robot_checks(v), *_stairs_checks(v)]


def arm_allowed(v: ConsoleView) -> bool:
    return all(c.ok for c in prearm_checks(v))


def local_refusal(command: str, v: ConsoleView) -> str:
    """Why ``command`` (a wire tag, or "drive") is refused here, or "" to send it.

    Abort is never refused while a robot is selected: any console may abort,
    whatever the link looks like (it may still get through).
    """
    if v.robot_id is None:
        return f"{command}: no robot selected; nothing to send to"
    if command in SAFETY_COMMANDS:
        if command == "pause" and v.phase is not None and v.phase not in fmt.CLIMBING:
            return f"pause: the robot is {fmt.phase_label(v.phase)}, not climbing"
        return ""
    if v.observer and (command in MOVING_COMMANDS or command in CONTROL_COMMANDS):
        return (f"{command}: refused here: this is an observer console (--observer); "
                "only abort [F9] and pause [p] are allowed")
    if command in CONTROL_COMMANDS:
        return ""
    if v.link is not Link.OK:
        return f"{command}: refused here: {_link_check(v).detail}; moving commands need a fresh link"
    phase = v.phase
    if command == "set_stairs":
        if v.form is None:
            return "send stairs: the form has errors: " + "; ".join(v.form_errors.values())
        if phase not in AT_REST_PHASES:
            return f"send stairs: the stairs can change only at rest, the robot is {fmt.phase_label(phase)}"
    elif command == "arm":
        failed = [c.detail for c in prearm_checks(v) if not c.ok]
        if failed:
            return "arm: not ready: " + "; ".join(failed)
    elif command == "start" and phase is not Phase.ARMED and not v.just_armed:
        return f"start: the robot is {fmt.phase_label(phase)}, not ARMED"
    elif command == "disarm" and phase is not Phase.ARMED and not v.just_armed:
        return f"disarm: the robot is {fmt.phase_label(phase)}, not ARMED; nothing to disarm"
    elif command == "resume" and phase is not Phase.PAUSED:
        return f"resume: the robot is {fmt.phase_label(phase)}, not PAUSED"
    elif command in ("arm_continue", "arm_retreat"):
        why = recovery_refusal(ArmMode(command.removeprefix("arm_")), v)
        if why:
            return why
    elif command == "reset" and phase is not Phase.SAFE_HOLD:
        return f"reset: the robot is {fmt.phase_label(phase)}, not in SAFE HOLD; nothing to reset"
    elif command == "drive" and phase is not Phase.MANUAL:
        return f"manual drive: manual override is off (robot {fmt.phase_label(phase)}); turn it on with [m]"
    if not v.in_control:
        return f"{command}: you do not hold control: {_control_check(v).detail}"
    return ""


def recovery_refusal(mode: ArmMode, v: ConsoleView) -> str:
    """Why arming ``mode`` (continue / retreat) is refused here, "" to send it: the robot must be
    idle after the reset of a hold on the flight, and offer that recovery."""
    t = v.telemetry
    what = f"{mode.value}"
    if t is None:
        return f"{what}: no telemetry"
    if t.phase is Phase.SAFE_HOLD:
        return f"{what}: the robot is in SAFE HOLD: reset first [R], then {fmt.recovery_text([mode])}"
    if t.phase is not Phase.IDLE:
        return f"{what}: the robot is {fmt.phase_label(t.phase)}, not IDLE after a reset"
    if mode not in t.recovery:
        return f"{what}: the robot offers no {mode.value}: no climb was held on the flight (on a landing, arm [a])"
    return ""
