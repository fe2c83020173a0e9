"""What the footer offers in the current state (pure).

Every key stays bound: pressed when the state does not allow it, it says why
on the result line and sends nothing (console.model.local_refusal). The footer
shows only the keys that would do something now, so an operator reads from it
what they can do. Actions this module does not know are offered as declared
(a key added elsewhere shows up without a change here).
"""

from __future__ import annotations

from console import format as fmt
from console.model import ConsoleView, Link, arm_allowed, local_refusal
from shared.messages import AT_REST_PHASES, Phase

# shown in every state, on every screen
ALWAYS = frozenset({"abort", "help", "quit", "events", "log_filter", "rerun"})


def _name(action: str) -> str:
    """``app.drive('up')`` → ``drive``."""
    name = action.removeprefix("app.").removeprefix("screen.")
    return name.split("(", 1)[0]


def offered(action: str, v: ConsoleView, robots_alive: int = 1) -> bool:
    """Whether the footer shows ``action`` (a binding's action string) now."""
    name = _name(action)
    if name in ALWAYS:
        return True
    phase = v.phase
    if name == "arm":
        return arm_allowed(v) or (phase is Phase.ARMED and v.in_control and not v.observer)
    if name == "send_stairs":
        return not local_refusal("set_stairs", v)
    if name == "toggle_direction":
        return not v.observer and (phase is None or phase in AT_REST_PHASES)
    if name == "control":
        return not v.observer and v.telemetry is not None and v.link is Link.OK
    if name == "pause":
        return phase in fmt.CLIMBING and not local_refusal("pause", v)
    if name in ("resume", "reset", "disarm"):
        return not local_refusal(name, v)
    if name == "manual":
        return phase is not Phase.SAFE_HOLD and not local_refusal("manual_override", v)
    if name == "drive":
        return not local_refusal("drive", v)
    if name == "arm_recovery":  # continue / retreat: only when the robot offers it (after a hold on the flight)
        mode = action.split("(", 1)[1].strip("')\"") if "(" in action else ""
        tel = v.telemetry
        return (not v.observer and tel is not None and v.in_control
                and any(getattr(r, "value", r) == mode for r in tel.recovery))
    if name == "next_robot":
        return robots_alive > 1 and not v.in_control
    return name != "leave_form"  # Esc: the footer says it only while a field has focus


def label(action: str, description: str, v: ConsoleView, compact: bool = False) -> str:
    """The footer's word for ``action`` in this state (the binding's own description otherwise)."""
    name = _name(action)
    if name == "control":
        word = "ctl" if compact else "control"
        return f"release {word}" if v.in_control else f"take {word}"
    if name == "arm":
        return "start" if v.phase is Phase.ARMED else "arm"
    if name == "manual":
        return "manual off" if v.phase is Phase.MANUAL else "manual"
    return description
