"""Textual messages that carry zenoh and worker news to the UI thread.

Zenoh callbacks and command workers only ever ``post_message`` one of these
(thread-safe, non-blocking; never ``call_from_thread``, which blocks forever
once the app has exited). The high-rate ones coalesce: a burst of telemetry
samples is one refresh.
"""

from __future__ import annotations

from textual.message import Message

from shared.command_result import CommandResult


class LinkUpdated(Message):
    """New telemetry or events are waiting in the client (``channel``: "telemetry" or "events")."""

    def __init__(self, channel: str) -> None:
        super().__init__()
        self.channel = channel

    def can_replace(self, message: Message) -> bool:
        return isinstance(message, LinkUpdated) and message.channel == self.channel


class RobotsChanged(Message):
    """A robot's agent appeared or went away (liveliness)."""

    def can_replace(self, message: Message) -> bool:
        return isinstance(message, RobotsChanged)


class CommandFinished(Message):
    """A command sent from a worker thread came back (or did not)."""

    def __init__(self, result: CommandResult, robot_id: str) -> None:
        super().__init__()
        self.result = result
        self.robot_id = robot_id
