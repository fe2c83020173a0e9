"""The event log: the robot's events and every command result, with times, newest last."""

from __future__ import annotations

from rich.text import Text
from textual.widgets import RichLog

from console import format as fmt
from shared.messages import Event, EventKind

KIND_STYLES = {
    EventKind.PHASE: "cyan",
    EventKind.REFUSAL: "yellow",
    EventKind.HOLD: "bold red",
    EventKind.RESET: "green",
    EventKind.CONTROL: "magenta",
    EventKind.INFO: "",
}
MAX_LINES = 1000


class EventLog(RichLog):
    """Robot events (``t=`` robot time) and console lines (``console``), each stamped with local time."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, max_lines=MAX_LINES, wrap=True, markup=False, **kwargs)
        self.lines_text: list[str] = []  # plain text of what was written, newest last (for tests)

    def _add(self, line: str, style: str) -> None:
        self.lines_text.append(line)
        del self.lines_text[:-MAX_LINES]
        self.write(Text(line, style=style))

    def add_event(self, event: Event, received_epoch_s: float) -> None:
        self._add(fmt.event_line(event, received_epoch_s), KIND_STYLES[event.kind])

    def add_console(self, text: str, epoch_s: float, style: str = "dim") -> None:
        self._add(f"{fmt.clock_time(epoch_s)} console    {text}", style)
