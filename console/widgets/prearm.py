"""The pre-arm checks and the ARM button: enabled only when every check passes."""

from __future__ import annotations

from rich.text import Text
from textual.app import ComposeResult
from textual.containers import Horizontal, Vertical
from textual.widgets import Button

from console.model import Check
from console.widgets.panel import Panel


class PreArm(Vertical):
    """What must hold before arming, each ✔ or ✘ with its detail; the ARM button beside the title.

    One line per check, always: on a narrow screen each check's short text, cut with … if
    even that is too long (the result line gives the whole text when ``a`` is refused)."""

    def compose(self) -> ComposeResult:
        with Horizontal(id="prearm-head"):
            yield Panel(Text("PRE-ARM CHECKS", style="bold"), id="prearm-title")
            yield Button(Text("ARM [a]"), id="arm", variant="warning", disabled=True, compact=True)
        yield Panel("", id="checks")

    def show(self, checks: list[Check], allowed: bool, armed: bool, compact: bool = False) -> None:
        t = Text()
        for i, c in enumerate(checks):
            if i:
                t.append("\n")
            t.append(" ✔ " if c.ok else " ✘ ", "bold green" if c.ok else "bold red")
            t.append(f"{c.name:<11}", "bold")
            t.append(c.brief if compact else c.detail, "" if c.ok else "red")
        self.query_one("#checks", Panel).put(t)
        button = self.query_one("#arm", Button)
        disabled, label = not (allowed or armed), "START… [a]" if armed else "ARM [a]"
        if button.disabled != disabled:
            button.disabled = disabled
        if str(button.label) != label:
            button.label = Text(label)
