"""The robot's state for those who join late: ``stairpilot/<id>/state``, a queryable snapshot.

A console or monitor started after a hold never saw the hold's event, and one
started after ``set_stairs`` never saw the stairs. The agent answers a query
on its ``state`` key with a :class:`shared.messages.RobotState` built from its
newest tick: the phase and why it is in it (the text of the phase event that
began it, the supervisor's words for a hold), the stairs in use, who holds
control, and the seq of the newest event, so that the joiner knows where the
event stream stood.

The tick never builds or encodes anything for this: after each step the loop
hands over references (:meth:`StateServer.offer`: the core's frozen
``AgentState``, its time, its new events) and a thread of this server answers
queries from the newest hand-over. The zenoh callback only enqueues (a FIFO
handler), as every callback of the node does.
"""

from __future__ import annotations

import threading
from collections.abc import Iterable

import zenoh

from robot_agent.core.commands import AgentState
from shared import keys
from shared.messages import Event, EventKind, RobotState, StairsInUse, SupervisorState
from shared.wire import WireError, encode

QUERY_QUEUE_LENGTH = 16  # state queries waiting for the server thread; beyond it zenoh drops them


def robot_state(robot_id: str, t_s: float, state: AgentState, phase_text: str, event_seq: int) -> RobotState:
    """The snapshot of ``state`` at agent time ``t_s`` (s); pure."""
    stairs = state.stairs
    sup = state.supervisor
    holding = sup.status is SupervisorState.HOLD
    return RobotState(
        robot_id=robot_id, stamp_s=t_s, event_seq=event_seq, phase=state.fsm.phase, direction=state.fsm.direction,
        armed=state.fsm.armed, supervisor=sup.status, hold_reason=sup.reason,
        hold_text=sup.detail if holding else "", phase_text=phase_text,
        stairs=None if stairs is None else StairsInUse(incline_rad=stairs.incline, pitch_m=stairs.pitch,
                                                       steps=stairs.steps),
        controller=state.authority.holder or "",
    )


class StateServer:
    """Serves ``keys.state(robot_id)`` on ``session`` from the newest :meth:`offer`."""

    def __init__(self, session: zenoh.Session, robot_id: str) -> None:
        self.session, self.robot_id = session, keys.check_robot_id(robot_id)
        self.key = keys.state(robot_id)
        self._latest: tuple[float, AgentState, str, int] | None = None  # swapped whole: no lock needed
        self._phase_text = ""
        self._event_seq = 0
        self._queryable: zenoh.Queryable | None = None
        self._thread: threading.Thread | None = None
        self.answered = 0
        self.failed = 0

    def offer(self, t_s: float, state: AgentState, events: Iterable[Event] = ()) -> None:
        """From the loop after a step: the core's state (frozen: shared, not copied) at agent time
        ``t_s`` and the events that step published. Costs a reference swap (and a look at each event)."""
        for ev in events:
            self._event_seq = max(self._event_seq, ev.seq)
            if ev.kind is EventKind.PHASE:
                self._phase_text = ev.text
        self._latest = (t_s, state, self._phase_text, self._event_seq)

    def snapshot(self) -> RobotState | None:
        """The newest state offered, or None before the first offer."""
        latest = self._latest
        return None if latest is None else robot_state(self.robot_id, *latest)

    def open(self) -> StateServer:
        if self._queryable is None:
            self._queryable = self.session.declare_queryable(
                self.key, zenoh.handlers.FifoChannel(QUERY_QUEUE_LENGTH), complete=True)
            self._thread = threading.Thread(target=self._serve, args=(self._queryable,), name="state-server",
                                            daemon=True)
            self._thread.start()
        return self

    def _serve(self, queryable: zenoh.Queryable) -> None:
        for query in queryable:  # ends when the queryable is undeclared
            with query:  # finalised on leaving: the asker's get() returns at once
                snap = self.snapshot()
                try:
                    if snap is None:
                        query.reply_err(b"the agent has not ticked yet")
                    else:  # on the concrete key, also for a wildcard query (stairpilot/*/state)
                        query.reply(self.key, encode(snap))
                    self.answered += 1
                except (zenoh.ZError, WireError):
                    self.failed += 1

    def close(self) -> None:
        queryable, self._queryable = self._queryable, None
        if queryable is not None:
            try:
                queryable.undeclare()
            except zenoh.ZError:
                pass
        if self._thread is not None:
            self._thread.join(timeout=1.0)
