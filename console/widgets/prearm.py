"""The pre-arm checks and the ARM button: enabled only when every check passes."""

from __future__ import annotations

from rich.text import Text
from textual.app import ComposeResult
from textual.containers import Vertical
from textual.widgets import Button

from console.model import Check
from console.widgets.panel import Panel


class PreArm(Vertical):
    """What must hold before arming, each ✔ or ✘ with its detail; then the ARM button."""

    def compose(self) -> ComposeResult:
        yield Panel("", id="checks")
        yield Button(Text("ARM [a]"), id="arm", variant="warning", disabled=True, compact=True)

    def show(self, checks: list[Check], allowed: bool, armed: bool) -> None:
        t = Text("PRE-ARM CHECKS", style="bold")
        for c in checks:
            t.append("\n ")
            t.append("✔ " if c.ok else "✘ ", "bold green" if c.ok else "bold red")
            t.append(f"{c.name:<11}", "bold")
            t.append(c.detail, "" if c.ok else "red")
        self.query_one("#checks", Panel).put(t)
        button = self.query_one("#arm", Button)
        disabled, label = not (allowed or armed), "START… [a]" if armed else "ARM [a]"
        if button.disabled != disabled:
            button.disabled = disabled
        if str(button.label) != label:
            button.label = Text(label)
