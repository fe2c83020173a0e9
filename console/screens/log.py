"""The whole event log of the session on one screen: scroll it with the keys, filter it, see where it is kept."""

from __future__ import annotations

from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding
from textual.screen import Screen
from textual.widgets import Footer

from console.journal import Journal, Shown, next_filter
from console.keys import abort_binding
from console.model import ConsoleView
from console.widgets.event_log import EventLog
from console.widgets.panel import Panel
from console.widgets.phase import PhaseBanner


class LogScreen(Screen):
    """The log, focused (↑↓, PgUp/PgDn, Home/End scroll it); [f] filters; Esc goes back. The phase
    stays on show at the top, and abort works here as everywhere."""

    BINDINGS = [
        abort_binding(),
        Binding("f", "filter", "filter"),
        Binding("escape,e,q", "close", "back"),
        Binding("question_mark", "app.help", "help", key_display="?"),
    ]

    def __init__(self, journal: Journal, shown: Shown = Shown.ALL) -> None:
        super().__init__()
        self.journal = journal
        self.initial_shown = shown

    def compose(self) -> ComposeResult:
        yield PhaseBanner(id="log-banner")
        yield Panel("", id="log-header")
        yield EventLog(self.journal, shown=self.initial_shown, focusable=True, titled=False, id="full-log")
        yield Footer(compact=True)

    def on_mount(self) -> None:
        self.query_one(EventLog).focus()
        self._header()

    def _header(self) -> None:
        log = self.query_one(EventLog)
        where = str(self.journal.path) if self.journal.path is not None else (self.journal.write_error or "not kept")
        other = next_filter(log.shown)
        self.query_one("#log-header", Panel).put(Text.assemble(
            ("EVENT LOG ", "bold"), (f"showing {log.shown.value}", "bold cyan"), (f" · [f] {other.value}", "dim"),
            ("\nkept in ", "dim"), (where, ""),
        ))

    def show(self, v: ConsoleView, note: str = "") -> None:
        """The phase, as on the main screen (the app's refresh calls this while the log is up)."""
        self.query_one(PhaseBanner).show(v, note, compact=True)

    def action_filter(self) -> None:
        log = self.query_one(EventLog)
        log.set_filter(next_filter(log.shown))
        self._header()

    def action_close(self) -> None:
        self.dismiss(None)
