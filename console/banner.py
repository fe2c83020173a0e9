"""Why the robot is in its phase, from the agent's events: who paused it, what held it (pure).

The agent says why in its events: a phase event ``"normal_climbing_up →
paused: paused by op-b"`` (the text after the first ": "), a hold event
``"safe hold: abort (operator abort by op-b)"``. :class:`PhaseNotes` keeps the
newest reason of the phase the robot entered last; the banner shows it beside
the phase while the robot stays there. This console's own accepted abort is
named too ("by you"), whatever the agent's text says.
"""

from __future__ import annotations

from shared.messages import Event, EventKind, HoldReason, Phase

HOLD_PREFIX = "safe hold: "


def hold_note(text: str, reason: str = "") -> str:
    """A hold event's text without what the banner says already: ``"operator abort by op-b"``
    from ``"safe hold: abort (operator abort by op-b)"``."""
    note = text.removeprefix(HOLD_PREFIX)
    head = f"{reason} (" if reason else ""
    if head and note.startswith(head) and note.endswith(")"):
        return note[len(head):-1]
    return note


def phase_why(text: str) -> str:
    """The reason part of a phase event: ``"paused by op-b"`` from ``"normal_climbing_up → paused: paused by op-b"``."""
    return text.split(": ", 1)[1] if ": " in text else ""


class PhaseNotes:
    """The newest reason for the phase the robot entered, and whether this console aborted."""

    def __init__(self, operator_id: str) -> None:
        self.operator_id = operator_id
        self.phase: Phase | None = None
        self.text = ""
        self.own_abort = False  # our abort was accepted and the hold it caused is not over
        self._held_since_own_abort = False

    def on_event(self, event: Event) -> None:
        if event.kind is EventKind.HOLD:
            self.phase, self.text = Phase.SAFE_HOLD, hold_note(event.text, event.code)
        elif event.kind is EventKind.PHASE:
            if event.phase is Phase.SAFE_HOLD and self.phase is Phase.SAFE_HOLD and self.text:
                return  # the hold event said more than "→ safe_hold: abort"
            self.phase, self.text = event.phase, phase_why(event.text)

    def on_own_abort(self) -> None:
        self.own_abort = True

    def saw(self, phase: Phase | None) -> None:
        """Telemetry's phase: our abort's note ends once the robot has left the hold it caused."""
        if phase is Phase.SAFE_HOLD:
            self._held_since_own_abort = self._held_since_own_abort or self.own_abort
        elif self._held_since_own_abort:
            self.own_abort = self._held_since_own_abort = False

    def for_phase(self, phase: Phase | None, reason: HoldReason = HoldReason.NONE) -> str:
        """What to show beside ``phase``: "" when the newest reason is of another phase."""
        text = self.text if phase is not None and phase is self.phase else ""
        if phase is Phase.SAFE_HOLD and self.own_abort and reason is HoldReason.ABORT:
            mine = f"by you ({self.operator_id})"
            if self.operator_id not in text:
                text = f"{text} · {mine}" if text else mine
        return text
