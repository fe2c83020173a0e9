"""The console's zenoh edge: which robots are alive, and one client for the selected one.

Thin: everything it learns reaches the UI through ``post`` (the app's
``post_message``) and the client's thread-safe getters. The session is the
caller's; :meth:`RobotLink.close` undeclares what this link declared.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import zenoh
from textual.message import Message

from console.ui_messages import LinkUpdated, RobotsChanged
from shared.client import StairpilotClient
from shared.discovery import RobotWatcher


class RobotLink:
    """Robot presence (liveliness) and the client of the selected robot."""

    def __init__(self, session: zenoh.Session, operator_id: str, post: Callable[[Message], object], *,
                 clock: Callable[[], float] = time.monotonic, command_timeout_s: float = 1.0) -> None:
        self.session = session
        self.operator_id = operator_id
        self._post_to_app = post
        self._clock = clock
        self._command_timeout_s = command_timeout_s
        self._watcher = RobotWatcher(session, on_change=lambda: self._post(RobotsChanged()))
        self.client: StairpilotClient | None = None

    def _post(self, message: Message) -> None:
        """From a zenoh thread: hand off, and never raise there (the app may be closing)."""
        try:
            self._post_to_app(message)
        except RuntimeError:
            pass  # the event loop is closed: the app has exited, nobody to tell

    def open(self) -> RobotLink:
        self._watcher.open()
        return self

    def robots(self) -> list[str]:
        """Ids of the robots whose agent is alive now, sorted."""
        return self._watcher.robots()

    def drain_changes(self) -> None:
        self._watcher.changes()  # the app reads robots(); the queue only needs emptying

    @property
    def robot_id(self) -> str | None:
        return None if self.client is None else self.client.robot_id

    def select(self, robot_id: str | None) -> None:
        """Talk to ``robot_id`` from now on (None: to nobody). Closes the previous client."""
        if robot_id == self.robot_id:
            return
        old, self.client = self.client, None
        if old is not None:
            old.close()
        if robot_id is not None:
            self.client = StairpilotClient(
                self.session, robot_id, self.operator_id, clock=self._clock,
                command_timeout_s=self._command_timeout_s,
                on_update=lambda channel: self._post(LinkUpdated(channel)),
            ).open()

    def close(self) -> None:
        self.select(None)
        try:
            self._watcher.close()
        except zenoh.ZError:
            pass  # the session was closed first: already gone
