"""The phase: a big banner (loud for SAFE HOLD, STALE) and the sequence of the climb with the current phase marked."""

from __future__ import annotations

from rich.text import Text

from console import format as fmt
from console.model import ConsoleView, Link
from console.widgets.panel import Panel
from shared.messages import AT_REST_PHASES, Phase

BANNER_CLASSES = ("phase-unknown", "phase-hold", "phase-caution", "phase-manual", "phase-climbing",
                  "phase-rest", "phase-stale")


class PhaseBanner(Panel):
    """The robot's phase in large type, with why it is there (who paused it, what held it:
    ``detail``, from the agent's events); when the link is stale it says so first."""

    def show(self, v: ConsoleView, detail: str = "", compact: bool = False) -> None:
        tel = v.telemetry
        label = fmt.phase_label(v.phase)
        if tel is not None and tel.direction is not None and v.phase is not None and v.phase not in AT_REST_PHASES:
            label += f"   ·   {fmt.direction_label(tel.direction)}"
        suffix = fmt.phase_suffix(tel)
        if suffix:
            label += f"   ·   {suffix}"
        if detail:
            label += f" — {detail}" if compact else f"\n{detail}"
        if compact:
            label = label.replace("   ·   ", " · ")
        if v.link is Link.STALE:
            css, text = "phase-stale", f"⚠ STALE LINK {fmt.seconds(v.age_s)} · last known: {label}"
        elif v.link is not Link.OK:
            css, text = "phase-unknown", fmt.link_text(v.robot_id, v.age_s, v.alive, v.stale_after_s)
        else:
            css, text = fmt.phase_class(v.phase), label
        for c in BANNER_CLASSES:
            self.set_class(c == css, c)
        self.put(Text(text, style="bold", justify="center"))


# the sequence's words on a narrow screen (the banner names the phase in full)
SHORT_LABELS: dict[Phase, str] = {
    Phase.IDLE: "idle", Phase.ARMED: "armed", Phase.PITCH_UP_ASCEND: "pitch-up",
    Phase.NORMAL_CLIMBING_UP: "normal", Phase.PITCH_DOWN_ASCEND: "pitch-down", Phase.DESCEND_READY: "ready",
    Phase.PITCH_UP_DESCEND: "pitch-up", Phase.NORMAL_CLIMBING_DOWN: "normal", Phase.PITCH_DOWN_DESCEND: "pitch-down",
    Phase.COMPLETED: "done", Phase.PAUSED: "PAUSED", Phase.MANUAL: "MANUAL", Phase.SAFE_HOLD: "SAFE HOLD",
}


class PhaseSequence(Panel):
    """The phases of the climb in order; the current one highlighted."""

    def show(self, v: ConsoleView, compact: bool = False) -> None:
        labels = {p: SHORT_LABELS[p].upper() for p in Phase} if compact else fmt.PHASE_LABELS
        tel = v.telemetry
        direction = tel.direction if tel is not None and tel.direction is not None else v.direction
        current = fmt.sequence_position(v.phase, direction)
        t = Text(f"{fmt.direction_label(direction)}: ", style="bold")
        for i, phase in enumerate(fmt.PHASE_SEQUENCE[direction]):
            if i:
                t.append("›" if compact else " › ", "dim")
            if i == current:
                t.append(f" {labels[phase]} ", "bold black on green")
            elif current is not None and i < current:
                t.append(labels[phase].lower(), "green")
            else:
                t.append(labels[phase].lower(), "dim" if current is None else "")
        if v.phase in fmt.OFF_SEQUENCE:
            t.append(f"{' ' if compact else '   '}▶ {fmt.PHASE_LABELS[v.phase]}",
                     "bold red" if v.phase is Phase.SAFE_HOLD else "bold yellow")
        self.put(t)
