"""The event log: the robot's events and every command result, with times, newest last.

It shows the session's :class:`~console.journal.Journal` through a filter
(phases and holds, or everything); changing the filter redraws it from the
journal. Scrolls with the mouse wheel here and with the keys on the log
screen ([e]); it never takes focus on the main screen, so the arrow keys stay
the manual drive's.
"""

from __future__ import annotations

from rich.text import Text
from textual.widgets import RichLog

from console.journal import Category, Entry, Journal, Shown, console_entry, next_filter, robot_entry
from shared.messages import Event, EventKind

KIND_STYLES = {
    EventKind.PHASE: "cyan",
    EventKind.REFUSAL: "yellow",
    EventKind.HOLD: "bold red",
    EventKind.PAUSE: "bold yellow",  # amber: stopped for now, goes on by itself (a hold is red)
    EventKind.RESET: "green",
    EventKind.CONTROL: "magenta",
    EventKind.INFO: "",
}
MAX_LINES = 1000  # drawn in the widget; the journal keeps more, the file everything


class EventLog(RichLog):
    """Robot events (``t=`` robot time) and console lines (``console``), each stamped with local time."""

    def __init__(self, journal: Journal | None = None, *args, shown: Shown = Shown.KEY, focusable: bool = False,
                 titled: bool = True, **kwargs) -> None:
        super().__init__(*args, max_lines=MAX_LINES, wrap=True, markup=False, **kwargs)
        self.journal = journal if journal is not None else Journal()
        self.shown = shown
        self.can_focus = focusable
        self.titled = titled  # the filter and its keys in the top border

    @property
    def lines_text(self) -> list[str]:
        """Plain text of every line of the session, whatever the filter, newest last (for tests)."""
        return [e.text for e in self.journal.entries]

    def on_mount(self) -> None:
        self._redraw()
        self.journal.listen(self._added)

    def on_unmount(self) -> None:
        self.journal.unlisten(self._added)

    def _redraw(self) -> None:
        self.clear()
        for entry in self.journal.shown(self.shown, last=MAX_LINES):
            self._draw(entry)
        if self.titled:  # a border title is markup: the brackets of the keys escaped
            self.border_title = (f"EVENTS: {self.shown.value} · \\[f] {next_filter(self.shown).value}"
                                 " · \\[e] the whole log")

    def _draw(self, entry: Entry) -> None:
        style = entry.style or (KIND_STYLES[entry.event.kind] if entry.event is not None else "")
        self.write(Text(entry.text, style=style))

    def _added(self, entry: Entry) -> None:
        if entry.shown_in(self.shown):
            self._draw(entry)

    def set_filter(self, shown: Shown) -> None:
        if shown is not self.shown:
            self.shown = shown
            self._redraw()

    # what the app writes (kept as before: the journal takes the line, every view shows it)

    def add_event(self, event: Event, received_epoch_s: float) -> None:
        self.journal.add(robot_entry(event, received_epoch_s))

    def add_console(self, text: str, epoch_s: float, style: str = "dim",
                    category: Category = Category.NOTE) -> None:
        self.journal.add(console_entry(text, epoch_s, style, category))
