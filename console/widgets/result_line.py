"""The line under the phase: what became of the operator's last command, where they look."""

from __future__ import annotations

from rich.text import Text

from console.widgets.panel import Panel

# kind -> (mark, style)
KINDS = {
    "accepted": ("✔", "bold green"),
    "refused": ("✘", "bold red"),
    "local": ("✘", "bold yellow"),  # refused here, nothing sent
    "pending": ("…", "bold cyan"),
    "failed": ("✘", "bold white on red"),  # timeout, no reply, bad reply, not sent
    "warning": ("⚠", "bold white on red"),  # allowed, but dangerous now (a turn on the slope)
    "info": ("•", ""),
}


class ResultLine(Panel):
    """One line: mark, local time, the command's outcome in words."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.kind = "info"
        self.text = ""

    def show(self, kind: str, text: str, time_text: str) -> None:
        mark, style = KINDS[kind]
        self.kind, self.text = kind, text
        self.put(Text.assemble((f" {mark} ", style), (f"{time_text}  ", "dim"), (text, style)))
