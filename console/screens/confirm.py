"""The second step of arming: confirm the start, or cancel it (the robot stays armed until it auto-disarms)."""

from __future__ import annotations

from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Vertical
from textual.screen import ModalScreen
from textual.widgets import Footer, Static

from console.keys import abort_binding


class StartConfirm(ModalScreen[bool]):
    """``Start ASCENT of 4 steps, 30°, 200 mm? [Enter] start / [Esc] cancel``: dismisses True to start."""

    BINDINGS = [
        abort_binding(),
        Binding("enter", "confirm", "start"),
        Binding("escape", "cancel", "cancel"),
    ]

    def __init__(self, question: str, detail: str) -> None:
        super().__init__()
        self.question = question
        self.detail = detail

    def compose(self) -> ComposeResult:
        with Vertical(id="confirm-box"):
            yield Static(self.question, id="confirm-question", markup=False)
            yield Static(self.detail, id="confirm-detail", markup=False)
            yield Static("[Enter] start  /  [Esc] cancel      abort: F9 or ctrl+x", id="confirm-keys", markup=False)
        yield Footer()

    def action_confirm(self) -> None:
        self.dismiss(True)

    def action_cancel(self) -> None:
        self.dismiss(False)
