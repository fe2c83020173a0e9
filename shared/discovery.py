"""Which robots are alive (the agents' liveliness tokens on ``keys.ALL_ALIVE``) and what state
they are in (each agent's ``state`` queryable, :func:`fetch_states`).

A token vanishes within milliseconds when its process dies (the socket
closes), but only after the session lease when a process freezes or the
network partitions: presence here says nothing about the control link, which
the application heartbeat judges.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import zenoh

from shared import keys
from shared.messages import RobotState, WireError
from shared.wire import decode


MESH_SETTLE_S = 0.1  # the set of connected peers unchanged this long: the gossip mesh has formed
MESH_POLL_S = 0.01


def wait_for_mesh(session: zenoh.Session, timeout_s: float, settle_s: float = MESH_SETTLE_S) -> None:
    """Wait until this session's connected peers stopped changing for ``settle_s`` (s), at most ``timeout_s``.

    A peer that just joined through the rendezvous port is connected to the hub
    only; gossip brings the links to the other peers some milliseconds later
    (5-50 ms measured on loopback), and peers do not forward for one another: a
    query sent before then never reaches them (an agent that is not the hub,
    e.g. the demo's, looked absent to ``stairpilot discover``).
    """
    deadline = time.monotonic() + timeout_s
    peers = set(session.info.peers_zid())
    stable_since = time.monotonic()
    while (now := time.monotonic()) < deadline and now - stable_since < settle_s:
        time.sleep(MESH_POLL_S)
        current = set(session.info.peers_zid())
        if current != peers:
            peers, stable_since = current, time.monotonic()


def discover(session: zenoh.Session, timeout_s: float = 0.5) -> list[str]:
    """The ids of the robots whose agent token is alive now, sorted.

    A liveliness subscriber hears tokens as links come up while the mesh forms
    (:func:`wait_for_mesh`, bounded by ``timeout_s``); then one liveliness query
    asks everyone connected, returning as soon as all have answered, at the
    latest after the rest of ``timeout_s`` (s).
    """
    deadline = time.monotonic() + timeout_s
    with RobotWatcher(session) as watcher:
        wait_for_mesh(session, timeout_s)
        found: set[str] = set(watcher.robots())
        remaining = max(deadline - time.monotonic(), MESH_POLL_S)
        for reply in session.liveliness().get(keys.ALL_ALIVE, timeout=remaining):
            if reply.ok is not None and (rid := keys.robot_id_of(str(reply.ok.key_expr))) is not None:
                found.add(rid)
    return sorted(found)


STATE_TIMEOUT_S = 0.5  # for a state query: a live agent answers within milliseconds


def fetch_states(session: zenoh.Session, robot_id: str | None = None,
                 timeout_s: float = STATE_TIMEOUT_S) -> dict[str, RobotState]:
    """Robot id -> its state now (:class:`RobotState`, the agent's ``state`` queryable), for one robot
    or (``robot_id`` None) every robot whose agent answers. One query; it returns as soon as every
    agent answered, at once when none serves the key, at the latest after ``timeout_s`` (s). A reply
    that does not decode, or names another robot than its key, is left out."""
    key = keys.ALL_STATES if robot_id is None else keys.state(robot_id)
    out: dict[str, RobotState] = {}
    for reply in session.get(key, timeout=timeout_s):
        if reply.ok is None:
            continue
        try:
            state = decode(reply.ok.payload, RobotState)
        except WireError:
            continue
        if state.robot_id == keys.robot_id_of(str(reply.ok.key_expr)):
            out[state.robot_id] = state
    return out


def fetch_state(session: zenoh.Session, robot_id: str, timeout_s: float = STATE_TIMEOUT_S) -> RobotState | None:
    """``robot_id``'s state now, or None when no agent of that id answers (see :func:`fetch_states`)."""
    return fetch_states(session, robot_id, timeout_s).get(robot_id)


@dataclass(frozen=True)
class RobotChange:
    """A robot's agent token appeared (``alive``) or went away."""

    robot_id: str
    alive: bool


class RobotWatcher:
    """Live robot presence: a liveliness subscriber with history, callback -> queue.

    ``open()`` declares the subscriber (tokens already alive arrive first as
    appearances); :meth:`robots` is the current set, :meth:`changes` drains what
    happened since the last call. ``on_change()`` (optional) is called from a
    zenoh thread after each change is queued: it must only hand off (e.g. a
    Textual ``app.post_message``), never block or call zenoh.
    """

    def __init__(self, session: zenoh.Session, on_change: Callable[[], None] | None = None) -> None:
        self._session = session
        self._on_change = on_change
        self._lock = threading.Lock()
        self._alive: set[str] = set()
        self._changes: deque[RobotChange] = deque()
        self._subscriber: zenoh.Subscriber | None = None

    def open(self) -> RobotWatcher:
        if self._subscriber is None:
            self._subscriber = self._session.liveliness().declare_subscriber(
                keys.ALL_ALIVE, self._on_sample, history=True
            )
        return self

    def _on_sample(self, sample: zenoh.Sample) -> None:  # zenoh thread: enqueue only
        rid = keys.robot_id_of(str(sample.key_expr))
        if rid is None:
            return
        alive = sample.kind == zenoh.SampleKind.PUT
        with self._lock:
            if alive == (rid in self._alive):
                return  # a repeated report changes nothing
            (self._alive.add if alive else self._alive.discard)(rid)
            self._changes.append(RobotChange(rid, alive))
        if self._on_change is not None:
            self._on_change()

    def robots(self) -> list[str]:
        """Ids of the robots alive now, sorted."""
        with self._lock:
            return sorted(self._alive)

    def changes(self) -> list[RobotChange]:
        """Every appearance and disappearance since the last call, oldest first."""
        with self._lock:
            out = list(self._changes)
            self._changes.clear()
        return out

    def close(self) -> None:
        sub, self._subscriber = self._subscriber, None
        if sub is not None:
            sub.undeclare()

    def __enter__(self) -> RobotWatcher:
        return self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()



TOKEN_POLL_S = 0.01  # between liveliness queries while waiting for a token


def wait_for_token(session: zenoh.Session, key_expr: str, timeout_s: float, *, alive: bool = True) -> bool:
    """Wait at most ``timeout_s`` (s) until a liveliness token on ``key_expr`` is (``alive``) or is no
    longer (``alive=False``) present. True when that happened in time.

    Polls with liveliness queries, so it is exact about tokens that were there
    before the call. For readiness checks of child processes and tests.
    """
    deadline = time.monotonic() + timeout_s
    while True:
        remaining = deadline - time.monotonic()
        replies = session.liveliness().get(key_expr, timeout=max(remaining, TOKEN_POLL_S))
        present = any(r.ok is not None for r in replies)
        if present == alive:
            return True
        if time.monotonic() >= deadline:
            return False
        time.sleep(min(TOKEN_POLL_S, max(deadline - time.monotonic(), 0.0)))


def _wait_matching(entity: zenoh.Publisher | zenoh.Querier, timeout_s: float) -> bool:
    matched = threading.Event()

    def on_status(status: zenoh.MatchingStatus) -> None:  # zenoh thread: set a flag only
        if status.matching:
            matched.set()

    listener = entity.declare_matching_listener(on_status)
    try:
        return entity.matching_status.matching or matched.wait(timeout_s)
    finally:
        listener.undeclare()
        entity.undeclare()


def wait_for_queryable(session: zenoh.Session, key_expr: str, timeout_s: float) -> bool:
    """Wait at most ``timeout_s`` (s) until a complete queryable serves ``key_expr`` (e.g. an
    agent's command key), so a query now would not come back NO_REPLY. True if it does."""
    return _wait_matching(session.declare_querier(key_expr), timeout_s)


def wait_for_subscriber(session: zenoh.Session, key_expr: str, timeout_s: float) -> bool:
    """Wait at most ``timeout_s`` (s) until someone subscribes to ``key_expr``. True if someone does."""
    return _wait_matching(session.declare_publisher(key_expr), timeout_s)
