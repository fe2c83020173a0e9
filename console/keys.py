"""The abort key, declared once: every screen lists it first so the footer always shows it."""

from __future__ import annotations

from textual.binding import Binding

# F9: one key, rarely taken by terminals, tmux or SSH; ctrl+x: the same for keyboards whose
# F-keys need Fn (laptops). Non-printable, so a focused text field cannot swallow them.
ABORT_KEYS = "f9,ctrl+x"


def abort_binding() -> Binding:
    """The app's action; priority, so it runs before any screen, modal or widget sees the key."""
    return Binding(ABORT_KEYS, "app.abort", "ABORT", priority=True, key_display="F9/^X")
