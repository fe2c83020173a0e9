"""The top bar: which robot, the link (loud when STALE), who holds control, this console's role."""

from __future__ import annotations

from rich.text import Text

from console import format as fmt
from console.model import ConsoleView, Link
from console.widgets.panel import Panel

LINK_STYLES = {
    Link.OK: "bold green",
    Link.STALE: "bold white on red",
    Link.WAITING: "bold yellow",
    Link.NO_ROBOT: "bold yellow",
}


class LinkBar(Panel):
    """Always visible: robot id (and how many are alive), link state and age, control, role; and,
    when the app was given one, a second line with ``note`` (where to find this robot: the zenoh
    port, the rerun viewer's URL)."""

    note = ""

    def show(self, v: ConsoleView, robots: list[str], compact: bool = False, with_note: bool = True) -> None:
        t = Text()
        robot_word = " " if compact else " ROBOT "
        if v.robot_id is None:
            t.append(robot_word, "bold").append("none", "bold yellow")
        else:
            t.append(robot_word, "bold").append(v.robot_id, "bold cyan")
            if v.robot_id in robots:
                more = ", [n] next" if len(robots) > 1 else ""
                t.append(f" ({robots.index(v.robot_id) + 1}/{len(robots)}{more})")
            else:
                t.append(" (agent not alive)", "bold red")
        bar = " │ " if compact else "  │ "
        t.append(bar)
        t.append(f" {fmt.link_text(v.robot_id, v.age_s, v.alive, v.stale_after_s)} ", LINK_STYLES[v.link])
        t.append(f"{bar}{'ctl' if compact else 'CONTROL'} ", "bold")
        tel = v.telemetry
        if tel is None:
            t.append("unknown", "yellow")
        elif v.in_control:
            t.append("you" if compact else f"you ({v.operator_id})", "bold green")
        elif tel.controller:
            t.append(tel.controller, "bold yellow")
        else:
            t.append("nobody" + ("" if v.observer else " [c] take"), "yellow")
        t.append(bar)
        if v.observer:
            t.append(f" OBSERVER {v.operator_id} ", "bold black on yellow")
        else:
            t.append(f"operator {v.operator_id}")
        if v.open_loopback:
            t.append(f"  │ {fmt.OPEN_LOOPBACK_TEXT}", "yellow")
        if self.note and with_note:  # a short screen keeps its rows for the robot (the help shows it)
            t.append("\n ").append(self.note, "dim")
        self.set_class(v.link is Link.STALE, "-stale")
        self.put(t)
