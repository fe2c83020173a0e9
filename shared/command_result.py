"""What came back for one operator command: the reply judge of the client library.

Success is claimed only for an Ack that decodes, carries this request's id and
command tag, and says ``accepted=True``. Everything else is named for what it
is, so an operator never reads "done" for a command that did nothing.
"""

from __future__ import annotations

import enum
from collections.abc import Iterable
from dataclasses import dataclass

from shared.messages import Ack, RefusalCode, WireError
from shared.wire import decode

# zenoh's own error reply when a query times out. It can come twice (from this
# session and from the replier's), with encoding zenoh/string or zenoh/bytes, so
# the payload alone decides; an agent's reply_err(b"Timeout") would read the same.
TIMEOUT_ERROR_PAYLOAD = b"Timeout"
MAX_REPLY_TEXT = 200  # characters of a foreign error reply worth showing


class Outcome(str, enum.Enum):
    ACCEPTED = "accepted"  # an Ack for this request with accepted=True
    REFUSED = "refused"  # the agent said no: see code and text
    TIMEOUT = "timeout"  # a queryable matched but no Ack came in time
    NO_REPLY = "no_reply"  # nothing answered at all, at once (no agent, or an access rule)
    BAD_REPLY = "bad_reply"  # undecodable, for another request, or an error reply
    NOT_SENT = "not_sent"  # refused locally: would not encode, or the session is closed


@dataclass(frozen=True)
class Verdict:
    outcome: Outcome
    code: RefusalCode = RefusalCode.NONE
    text: str = ""
    ack: Ack | None = None

    @property
    def decisive(self) -> bool:
        """The agent answered this request (yes or no): later replies cannot change it."""
        return self.outcome in (Outcome.ACCEPTED, Outcome.REFUSED)


@dataclass(frozen=True)
class CommandResult:
    """What happened to one command. ``elapsed_s`` (s) covers every attempt."""

    command: str  # the command tag, e.g. "arm"
    request_id: str
    outcome: Outcome
    code: RefusalCode = RefusalCode.NONE  # the agent's code (REFUSED, or an accepting Ack's)
    text: str = ""  # the agent's text, or what went wrong
    ack: Ack | None = None
    elapsed_s: float = 0.0
    attempts: int = 1  # queries sent (0: not sent; 2: an abort retried after NO_REPLY)
    payload: bytes = b""  # the last query's payload as sent (stamped with the session and seq)

    @property
    def accepted(self) -> bool:
        return self.outcome is Outcome.ACCEPTED

    def describe(self) -> str:
        """One line for a status bar or a log."""
        head = f"{self.command}: {self.outcome.value}"
        if self.outcome is Outcome.REFUSED:
            head += f" ({self.code.value})"
        return f"{head}: {self.text}" if self.text else head


def _one_line(data: bytes) -> str:
    text = " ".join(data.decode("utf-8", errors="replace").split())
    return text if len(text) <= MAX_REPLY_TEXT else text[: MAX_REPLY_TEXT - 3] + "..."


def judge_ack(payload: bytes, request_id: str, command: str) -> Verdict:
    """The verdict of one successful reply's payload for request ``request_id`` of ``command``."""
    try:
        ack = decode(payload, Ack)
    except WireError as exc:
        return Verdict(Outcome.BAD_REPLY, text=f"undecodable Ack: {exc}")
    if ack.request_id == "" and not ack.accepted:
        # the agent could not read the request it was sent (code MALFORMED): a refusal of ours
        return Verdict(Outcome.REFUSED, ack.code, ack.text, ack)
    if ack.request_id != request_id:
        return Verdict(Outcome.BAD_REPLY, text=f"Ack for request {ack.request_id!r}, not {request_id!r}")
    if ack.command != command:
        return Verdict(Outcome.BAD_REPLY, text=f"Ack for command {ack.command!r}, not {command!r}")
    return Verdict(Outcome.ACCEPTED if ack.accepted else Outcome.REFUSED, ack.code, ack.text, ack)


def judge_error(payload: bytes) -> Verdict:
    """The verdict of one error reply: zenoh's own timeout, or someone's error."""
    if payload == TIMEOUT_ERROR_PAYLOAD:
        return Verdict(Outcome.TIMEOUT, text="no Ack before the timeout")
    return Verdict(Outcome.BAD_REPLY, text=f"error reply: {_one_line(payload)}")


def judge_replies(replies: Iterable, request_id: str, command: str) -> Verdict:
    """Read zenoh replies until one answers this request; else say why none did.

    Stops at the first decisive Ack (the agent does not wait for stragglers).
    With none: TIMEOUT if zenoh timed the query out, else BAD_REPLY if
    something unusable came, else NO_REPLY (nothing matched the key).
    """
    timed_out: Verdict | None = None
    bad: Verdict | None = None
    for reply in replies:
        if reply.ok is not None:
            verdict = judge_ack(reply.ok.payload.to_bytes(), request_id, command)
        else:
            verdict = judge_error(reply.err.payload.to_bytes())
        if verdict.decisive:
            return verdict
        if verdict.outcome is Outcome.TIMEOUT:
            timed_out = timed_out or verdict
        else:
            bad = bad or verdict
    if timed_out is not None:
        return timed_out if bad is None else Verdict(Outcome.TIMEOUT, text=f"{timed_out.text}; also {bad.text}")
    return bad or Verdict(Outcome.NO_REPLY, text="nothing answered: no agent for this robot, or access denied")
