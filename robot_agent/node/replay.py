"""No replays, no duplicates: what a client session already sent is refused (pure, no I/O).

Every command, heartbeat and manual setpoint carries its client's random
``session_id`` and ``seq``, one counter per session, strictly increasing
(shared.client). The agent keeps, per operator and session, the newest seq of
each *stream* and refuses anything that does not advance it:

* ``heartbeat``, ``manual``: puts, each on its own key; a beat that does not
  advance is dropped, so it does not refresh the link timer (a replayed
  heartbeat cannot keep an absent operator in control);
* ``command`` and ``abort``: queries. Abort travels at a higher zenoh priority
  than the other commands, so it may overtake one sent just before it: it has a
  stream of its own (within one priority zenoh keeps a session's order, and the
  client takes a seq and sends under one lock).

A command whose ``request_id`` was already seen from that operator is refused
too, whatever its seq. Both refusals are :attr:`RefusalCode.REPLAYED`; the node
answers them itself, so the core never sees them and its state is unchanged.

Memory is bounded: the newest :data:`MAX_SESSIONS` sessions and
:data:`MAX_REQUEST_IDS` request ids are kept, the least recently used go first.
A session forgotten that way, or any session once the agent restarts, starts
afresh; docs/security.md says what that leaves open.
"""

from __future__ import annotations

import enum
from collections import OrderedDict

from shared import messages as m
from shared.messages import RefusalCode

MAX_SESSIONS = 1024  # client sessions remembered (least recently used forgotten first)
MAX_REQUEST_IDS = 4096  # (operator, request id) pairs remembered, likewise


class Stream(str, enum.Enum):
    HEARTBEAT = "heartbeat"
    MANUAL = "manual"
    COMMAND = "command"
    ABORT = "abort"


def stream_of(cmd: m.Command) -> Stream:
    return Stream.ABORT if isinstance(cmd, m.Abort) else Stream.COMMAND


class ReplayGuard:
    """Remembers, per (operator, session), the newest seq of each stream, and the request ids seen."""

    def __init__(self, *, max_sessions: int = MAX_SESSIONS, max_request_ids: int = MAX_REQUEST_IDS) -> None:
        if max_sessions < 1 or max_request_ids < 1:
            raise ValueError("ReplayGuard needs room for at least one session and one request id")
        self.max_sessions, self.max_request_ids = max_sessions, max_request_ids
        self._sessions: OrderedDict[tuple[str, str], dict[Stream, int]] = OrderedDict()
        self._requests: OrderedDict[tuple[str, str], None] = OrderedDict()
        self.refused = dict.fromkeys(Stream, 0)

    def _last(self, operator_id: str, session_id: str) -> dict[Stream, int]:
        key = (operator_id, session_id)
        streams = self._sessions.get(key)
        if streams is None:
            streams = self._sessions[key] = {}
            while len(self._sessions) > self.max_sessions:
                self._sessions.popitem(last=False)
        else:
            self._sessions.move_to_end(key)
        return streams

    def admit(self, operator_id: str, session_id: str, stream: Stream, seq: int) -> str | None:
        """None (and ``seq`` recorded) when it advances the session's stream, else why not."""
        streams = self._last(operator_id, session_id)
        last = streams.get(stream)
        if last is not None and seq <= last:
            self.refused[stream] += 1
            return (f"seq {seq} of session {session_id[:12]} does not advance its {stream.value} "
                    f"stream (newest {last}): a replay or a duplicate")
        streams[stream] = seq
        return None

    def admit_beat(self, hb: m.Heartbeat) -> str | None:
        return self.admit(hb.operator_id, hb.session_id, Stream.HEARTBEAT, hb.seq)

    def admit_manual(self, sp: m.ManualSetpoint) -> str | None:
        return self.admit(sp.operator_id, sp.session_id, Stream.MANUAL, sp.seq)

    def admit_command(self, cmd: m.Command) -> tuple[RefusalCode, str] | None:
        """None when ``cmd`` is new (its seq and request id are recorded), else (REPLAYED, why)."""
        tag = type(cmd).__struct_config__.tag  # type: ignore[attr-defined]
        request = (cmd.operator_id, cmd.request_id)
        stream = stream_of(cmd)
        if request in self._requests:
            self._requests.move_to_end(request)
            self.refused[stream] += 1
            return RefusalCode.REPLAYED, (f"{tag} refused: request id {cmd.request_id!r} of "
                                          f"'{cmd.operator_id}' was seen before (a replay or a duplicate)")
        why = self.admit(cmd.operator_id, cmd.session_id, stream, cmd.seq)
        if why is not None:
            return RefusalCode.REPLAYED, f"{tag} refused: {why}"
        self._requests[request] = None
        while len(self._requests) > self.max_request_ids:
            self._requests.popitem(last=False)
        return None

    @property
    def refused_total(self) -> int:
        return sum(self.refused.values())


__all__ = ["MAX_REQUEST_IDS", "MAX_SESSIONS", "ReplayGuard", "Stream", "stream_of"]
