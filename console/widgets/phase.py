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
    """The robot's phase in large type; when the link is stale it says so first."""

    def show(self, v: ConsoleView) -> None:
        tel = v.telemetry
        label = fmt.phase_label(v.phase)
        if tel is not None and tel.direction is not None and v.phase is not None and v.phase not in AT_REST_PHASES:
            label += f"   ·   {fmt.direction_label(tel.direction)}"
        suffix = fmt.phase_suffix(tel)
        if suffix:
            label += f"   ·   {suffix}"
        if v.link is Link.STALE:
            css, text = "phase-stale", f"⚠ STALE LINK {fmt.seconds(v.age_s)} · last known: {label}"
        elif v.link is not Link.OK:
            css, text = "phase-unknown", fmt.link_text(v.robot_id, v.age_s, v.alive, v.stale_after_s)
        else:
            css, text = fmt.phase_class(v.phase), label
        for c in BANNER_CLASSES:
            self.set_class(c == css, c)
        self.put(Text(text, style="bold", justify="center"))


class PhaseSequence(Panel):
    """The phases of the climb in order; the current one highlighted."""

    def show(self, v: ConsoleView) -> None:
        tel = v.telemetry
        direction = tel.direction if tel is not None and tel.direction is not None else v.direction
        current = fmt.sequence_position(v.phase, direction)
        t = Text(f"{fmt.direction_label(direction)}: ", style="bold")
        for i, phase in enumerate(fmt.PHASE_SEQUENCE[direction]):
            if i:
                t.append(" › ", "dim")
            if i == current:
                t.append(f" {fmt.PHASE_LABELS[phase]} ", "bold black on green")
            elif current is not None and i < current:
                t.append(fmt.PHASE_LABELS[phase].lower(), "green")
            else:
                t.append(fmt.PHASE_LABELS[phase].lower(), "dim" if current is None else "")
        if v.phase in fmt.OFF_SEQUENCE:
            t.append(f"   ▶ {fmt.PHASE_LABELS[v.phase]}", "bold red" if v.phase is Phase.SAFE_HOLD else "bold yellow")
        self.put(t)
