"""The operator client library: what the console, the monitor and scripted missions use.

One :class:`StairpilotClient` talks to one robot over a zenoh session the
caller opened (and closes). It

* keeps the newest telemetry (latest wins) with its local arrival time, so a
  UI can show the link age and STALE;
* queues every event (FIFO, nothing dropped until ``event_capacity``);
* sends operator commands as zenoh queries and reports exactly what came back
  (:class:`CommandResult`): success only for an Ack with ``accepted=True``
  carrying this request's id;
* puts heartbeats and manual setpoints when the caller's own loop says so. The
  client runs no thread of its own: a frozen console must stop beating, so the
  agent holds the robot (docs/zenoh.md, "Heartbeat").

Everything it sends is in its own operator's name, **in the key**
(``op/<name>/heartbeat``, ``op/<name>/manual``, ``cmd/<command>/<name>``: the
name the router's access control binds to this operator's certificate), and
carries this client's random ``session_id`` and the next value of one counter
(``seq``), strictly increasing over the session's commands, heartbeats and
setpoints, so the agent can refuse replays and duplicates (docs/security.md).

Zenoh callbacks only decode and enqueue. Every method is thread-safe.
"""

from __future__ import annotations

import asyncio
import math
import threading
import time
import uuid
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple

import zenoh
from msgspec.structs import replace

from shared import keys
from shared.command_result import CommandResult, Outcome, Verdict, judge_replies
from shared.discovery import RobotChange, RobotWatcher, discover, wait_for_queryable
from shared.errors import UserError
from shared.messages import (
    GroundTruthFailure,
    Abort,
    Arm,
    ArmMode,
    Direction,
    Disarm,
    Event,
    Heartbeat,
    ManualOverride,
    ManualSetpoint,
    Pause,
    ReleaseControl,
    Reset,
    Resume,
    SetStairs,
    Start,
    TakeControl,
    Telemetry,
    WireError,
)
from shared.wire import decode, encode

__all__ = [
    "StairpilotClient", "CommandResult", "Outcome", "TelemetrySample", "ClientStats",
    "HeartbeatPacer", "discover", "RobotWatcher", "RobotChange",
    "DEFAULT_COMMAND_TIMEOUT_S", "DEFAULT_HEARTBEAT_PERIOD_S",
]

DEFAULT_COMMAND_TIMEOUT_S = 1.0  # an Ack normally comes back in a few ms on loopback
DEFAULT_HEARTBEAT_PERIOD_S = 0.1  # five beats per supervisor.heartbeat_timeout_s (0.5 s)
DEFAULT_EVENT_CAPACITY = 10_000  # events kept until drained; beyond it the oldest go
# Abort is retried once on NO_REPLY: nothing was delivered, so a retry cannot
# act twice, and a queryable declaration still propagating (just after a
# connect or reconnect) is the usual cause; an access rule just answers NO_REPLY again.
ABORT_RETRY_DELAY_S = 0.02


class TelemetrySample(NamedTuple):
    telemetry: Telemetry
    received_s: float  # local clock (the client's ``clock``) at arrival


@dataclass(frozen=True)
class ClientStats:
    telemetry_received: int
    telemetry_malformed: int  # undecodable, or for another robot: dropped
    events_received: int
    events_malformed: int
    events_overflowed: int  # dropped because nobody drained events() in time
    events_missed: int  # gaps in the agent's event seq (lost before reaching us)
    failures_received: int = 0  # ground-truth failures of a simulated robot (sim/failures)


class HeartbeatPacer:
    """Says when the caller's loop should beat: at most once per ``period_s`` (s).

    A late loop beats once, not in a burst: the next beat is due a full period
    after the one just made.
    """

    def __init__(self, period_s: float = DEFAULT_HEARTBEAT_PERIOD_S) -> None:
        if not (math.isfinite(period_s) and period_s > 0):
            raise ValueError(f"heartbeat period {period_s!r} s is not allowed; use a positive number")
        self.period_s = period_s
        self._last_s: float | None = None

    def due(self, now_s: float) -> bool:
        """True (and the beat is counted as made) when one is due at ``now_s`` (s)."""
        # a loop ticking exactly once per period must beat every time despite float rounding
        if self._last_s is not None and now_s - self._last_s < self.period_s * (1 - 1e-9):
            return False
        self._last_s = now_s
        return True


_BLOCK = zenoh.CongestionControl.BLOCK
_DROP = zenoh.CongestionControl.DROP
# (priority, express) per command; abort overtakes everything queued.
_ABORT_QOS = (zenoh.Priority.REAL_TIME, True)
_COMMAND_QOS = (zenoh.Priority.INTERACTIVE_HIGH, False)


class StairpilotClient:
    """One operator's link to one robot (see the module doc). Use as a context manager.

    ``operator_id`` is this operator's name: it goes into every key the client
    sends on, so it is one plain key chunk (``keys.check_name``: 1-64 letters,
    digits, ``_``, ``-``) and, on a secured network, the certificate's name.
    ``clock`` (s, monotonic) stamps arrivals and heartbeats; ``on_update(channel)``
    ("telemetry" or "events"), if given, is called from a zenoh thread after a
    message is stored: it must only hand off (Textual: ``app.post_message``).
    ``request_ids`` makes request ids (default: random, unique); ``session_id``
    names this client's session (default: random, 128 bits).
    """

    def __init__(
        self,
        session: zenoh.Session,
        robot_id: str,
        operator_id: str,
        *,
        command_timeout_s: float = DEFAULT_COMMAND_TIMEOUT_S,
        event_capacity: int = DEFAULT_EVENT_CAPACITY,
        clock: Callable[[], float] = time.monotonic,
        on_update: Callable[[str], None] | None = None,
        request_ids: Callable[[], str] | None = None,
        session_id: str | None = None,
    ) -> None:
        try:
            keys.check_robot_id(robot_id)
            keys.check_name(operator_id, "operator id")
        except (keys.BadRobotId, keys.BadName) as exc:
            raise UserError(str(exc)) from None
        if not (math.isfinite(command_timeout_s) and command_timeout_s > 0):
            raise ValueError(f"command timeout {command_timeout_s!r} s is not allowed; use a positive number")
        if event_capacity < 1:
            raise ValueError(f"event capacity {event_capacity!r} is not allowed; use at least 1")
        self.session = session
        self.robot_id = robot_id
        self.operator_id = operator_id
        self.command_timeout_s = command_timeout_s
        self._clock = clock
        self._on_update = on_update
        self._request_ids = request_ids or (lambda: uuid.uuid4().hex)
        self.session_id = session_id or uuid.uuid4().hex
        self._lock = threading.Lock()  # guards the state the zenoh callbacks write
        # held while a seq is taken and its message sent: within one zenoh priority the
        # agent sees this session's seqs in the order they were taken
        self._send_lock = threading.Lock()
        self._seq = 0  # the next seq of this session (commands, heartbeats, setpoints)
        self._life_lock = threading.Lock()  # serialises open() and close()
        self._latest: TelemetrySample | None = None
        self._events: deque[Event] = deque(maxlen=event_capacity)
        self._failures: deque[GroundTruthFailure] = deque(maxlen=event_capacity)
        self._counts = dict.fromkeys(ClientStats.__dataclass_fields__, 0)
        self._last_event_seq: int | None = None
        self._declared: list[Any] = []
        self._heartbeat_pub: zenoh.Publisher | None = None
        self._manual_pub: zenoh.Publisher | None = None

    # ------------------------------------------------------------ lifecycle

    def open(self) -> StairpilotClient:
        """Declare the subscriptions and publishers (idempotent)."""
        with self._life_lock:
            if self._declared:
                return self
            s, rid, me = self.session, self.robot_id, self.operator_id
            # heartbeats and setpoints: the next one supersedes a late one, so never block the caller
            pub = dict(congestion_control=_DROP, priority=zenoh.Priority.INTERACTIVE_HIGH, express=True)
            self._heartbeat_pub = s.declare_publisher(keys.operator_heartbeat(rid, me), **pub)
            self._manual_pub = s.declare_publisher(keys.operator_manual(rid, me), **pub)
            self._declared = [
                s.declare_subscriber(keys.telemetry(rid), self._on_telemetry),
                s.declare_subscriber(keys.events(rid), self._on_event),
                s.declare_subscriber(keys.sim_failures(rid), self._on_failure),
                self._heartbeat_pub,
                self._manual_pub,
            ]
        return self

    def close(self) -> None:
        """Undeclare everything this client declared; the session stays open (idempotent)."""
        with self._life_lock:
            declared, self._declared = self._declared, []
            self._heartbeat_pub = self._manual_pub = None
        for entity in declared:
            try:
                entity.undeclare()
            except zenoh.ZError:
                pass  # the session was closed first: already gone

    def __enter__(self) -> StairpilotClient:
        return self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------ zenoh callbacks: decode, enqueue

    def _decode_ours(self, payload: Any, type_: type) -> Any:
        msg = decode(payload, type_)
        if msg.robot_id != self.robot_id:
            raise WireError(f"{type_.__name__} for robot {msg.robot_id!r} on {self.robot_id!r}'s key")
        return msg

    def _on_telemetry(self, sample: zenoh.Sample) -> None:
        now = self._clock()
        try:
            msg = self._decode_ours(sample.payload, Telemetry)
        except Exception:  # a callback must never raise: count and drop
            with self._lock:
                self._counts["telemetry_malformed"] += 1
            return
        with self._lock:
            self._counts["telemetry_received"] += 1
            self._latest = TelemetrySample(msg, now)
        if self._on_update is not None:
            self._on_update("telemetry")

    def _on_event(self, sample: zenoh.Sample) -> None:
        try:
            msg = self._decode_ours(sample.payload, Event)
        except Exception:
            with self._lock:
                self._counts["events_malformed"] += 1
            return
        with self._lock:
            c = self._counts
            c["events_received"] += 1
            last = self._last_event_seq
            if last is not None and msg.seq > last + 1:
                c["events_missed"] += msg.seq - last - 1
            self._last_event_seq = msg.seq  # a lower seq: the agent restarted
            if len(self._events) == self._events.maxlen:
                c["events_overflowed"] += 1
            self._events.append(msg)
        if self._on_update is not None:
            self._on_update("events")

    def _on_failure(self, sample: zenoh.Sample) -> None:
        """A simulated robot's ground-truth failure (its driver judged it; the agent never sees it)."""
        try:
            msg = self._decode_ours(sample.payload, GroundTruthFailure)
        except Exception:
            return  # a callback must never raise; a forged or broken failure is simply not shown
        with self._lock:
            self._counts["failures_received"] += 1
            self._failures.append(msg)
        if self._on_update is not None:
            self._on_update("events")

    # ------------------------------------------------------------ reading

    def latest_telemetry(self) -> TelemetrySample | None:
        """The newest telemetry and when it arrived, or None before the first."""
        with self._lock:
            return self._latest

    def telemetry_age_s(self, now_s: float | None = None) -> float | None:
        """Seconds since the newest telemetry arrived (None: never); compare with a STALE limit."""
        latest = self.latest_telemetry()
        if latest is None:
            return None
        return (self._clock() if now_s is None else now_s) - latest.received_s

    def events(self) -> list[Event]:
        """Every event received since the last call, oldest first."""
        with self._lock:
            out = list(self._events)
            self._events.clear()
        return out

    def failures(self) -> list[GroundTruthFailure]:
        """Every ground-truth failure received since the last call, oldest first."""
        with self._lock:
            out = list(self._failures)
            self._failures.clear()
        return out

    def stats(self) -> ClientStats:
        with self._lock:
            return ClientStats(**self._counts)

    # ------------------------------------------------------------ commands

    def _take_seq(self) -> int:
        """The next seq of this session (call with ``_send_lock`` held)."""
        seq, self._seq = self._seq, self._seq + 1
        return seq

    def command_key(self, tag: str) -> str:
        """``stairpilot/<robot>/cmd/<tag>/<this operator>``: where this client's commands go."""
        return keys.operator_command(self.robot_id, tag, self.operator_id)

    def wait_until_served(self, timeout_s: float) -> bool:
        """True once an agent serves this client's abort key (a query now would reach it), within
        ``timeout_s`` (s). Sends nothing: it watches the queryable declarations."""
        return wait_for_queryable(self.session, self.command_key("abort"), timeout_s)

    def send(self, command: Any, *, timeout_s: float | None = None) -> CommandResult:
        """Send one command as a zenoh query and wait (at most ``timeout_s``, s) for its Ack.

        The command goes on this operator's key, stamped with this client's
        ``session_id`` and the session's next ``seq`` (whatever it carried); its
        ``operator_id`` is sent as given (the agent refuses one that is not the
        name in the key). Blocks the calling thread (use :meth:`send_async` from
        asyncio). Abort goes at REAL_TIME priority, express, and is retried once on
        NO_REPLY, as a new request (a fresh request id and seq: the agent refuses a
        repeated one as ``replayed``; NO_REPLY means nothing was delivered).
        """
        tag = type(command).__struct_config__.tag
        timeout_s = self.command_timeout_s if timeout_s is None else timeout_s
        is_abort = isinstance(command, Abort)
        priority, express = _ABORT_QOS if is_abort else _COMMAND_QOS
        key = self.command_key(tag)
        t0 = self._clock()
        attempts = 0
        payload = b""
        while True:
            attempts += 1
            if attempts > 1:
                command = replace(command, request_id=self._request_ids())
            try:
                with self._send_lock:  # seq order = send order
                    stamped = replace(command, session_id=self.session_id, seq=self._take_seq())
                    payload = encode(stamped)
                    replies = self.session.get(
                        key,
                        payload=payload,
                        timeout=timeout_s,
                        congestion_control=_BLOCK,
                        priority=priority,
                        express=express,
                        consolidation=zenoh.ConsolidationMode.NONE,
                    )
                verdict = judge_replies(replies, command.request_id, tag)
            except WireError as exc:  # would not encode: nothing sent (the seq taken is skipped)
                attempts -= 1
                verdict = Verdict(Outcome.NOT_SENT, text=str(exc))
                break
            except zenoh.ZError as exc:
                verdict = Verdict(Outcome.NOT_SENT, text=f"zenoh: {exc}")
            if not (is_abort and attempts == 1 and verdict.outcome is Outcome.NO_REPLY):
                break
            time.sleep(ABORT_RETRY_DELAY_S)
        return CommandResult(
            tag, command.request_id, verdict.outcome, verdict.code, verdict.text,
            verdict.ack, self._clock() - t0, attempts, payload,
        )

    async def send_async(self, command: Any, *, timeout_s: float | None = None) -> CommandResult:
        """:meth:`send` in a worker thread, for asyncio and Textual code."""
        return await asyncio.to_thread(self.send, command, timeout_s=timeout_s)

    def _new(self, cls: type, **fields: Any) -> Any:
        """A command in this operator's name; :meth:`send` stamps its session and seq."""
        return cls(request_id=self._request_ids(), operator_id=self.operator_id, session_id=self.session_id,
                   seq=0, **fields)

    def set_stairs(self, incline_rad: float, pitch_m: float, steps: int, **kw: Any) -> CommandResult:
        """The stairs to climb: inclination θs (rad), step pitch p (m), number of steps n."""
        return self.send(self._new(SetStairs, incline_rad=incline_rad, pitch_m=pitch_m, steps=steps), **kw)

    def arm(self, direction: Direction | None, mode: ArmMode = ArmMode.START, **kw: Any) -> CommandResult:
        """Arm a climb from this landing (``mode`` start, ``direction`` needed), or a recovery after
        a hold on the flight (continue / retreat; ``direction`` None: the held climb decides)."""
        way = Direction(direction) if direction is not None else None
        return self.send(self._new(Arm, direction=way, mode=ArmMode(mode)), **kw)

    def arm_continue(self, **kw: Any) -> CommandResult:
        """After a hold on the flight, reset: arm to finish the held climb from where the robot is."""
        return self.arm(None, ArmMode.CONTINUE, **kw)

    def arm_retreat(self, **kw: Any) -> CommandResult:
        """After a hold on the flight, reset: arm to go back to the landing the held climb started from."""
        return self.arm(None, ArmMode.RETREAT, **kw)

    def start(self, **kw: Any) -> CommandResult:
        return self.send(self._new(Start), **kw)

    def disarm(self, **kw: Any) -> CommandResult:
        """Armed, not started: back to idle (the agent disarms by itself after its auto-disarm time)."""
        return self.send(self._new(Disarm), **kw)

    def pause(self, **kw: Any) -> CommandResult:
        return self.send(self._new(Pause), **kw)

    def resume(self, **kw: Any) -> CommandResult:
        return self.send(self._new(Resume), **kw)

    def abort(self, **kw: Any) -> CommandResult:
        """Stop now: REAL_TIME priority, express, retried once on NO_REPLY."""
        return self.send(self._new(Abort), **kw)

    def reset(self, **kw: Any) -> CommandResult:
        return self.send(self._new(Reset), **kw)

    def take_control(self, **kw: Any) -> CommandResult:
        return self.send(self._new(TakeControl), **kw)

    def release_control(self, **kw: Any) -> CommandResult:
        return self.send(self._new(ReleaseControl), **kw)

    def manual_override(self, enable: bool, **kw: Any) -> CommandResult:
        return self.send(self._new(ManualOverride, enable=bool(enable)), **kw)

    # ------------------------------------------------------------ puts from the caller's loop

    def _put(self, pub: zenoh.Publisher | None, msg: Any) -> None:
        if pub is None:
            raise RuntimeError("StairpilotClient is not open: call open() or use it as a context manager")
        pub.put(encode(msg))

    def beat(self) -> Heartbeat:
        """Put one heartbeat now. Call it from the loop that must stay alive (HeartbeatPacer)."""
        pub = self._heartbeat_pub
        if pub is None:
            raise RuntimeError("StairpilotClient is not open: call open() or use it as a context manager")
        with self._send_lock:
            hb = Heartbeat(operator_id=self.operator_id, session_id=self.session_id, seq=self._take_seq(),
                           stamp_s=self._clock())
            self._put(pub, hb)
        return hb

    def send_manual(self, setpoint: ManualSetpoint) -> None:
        """Put a manual setpoint as given (its session, seq and operator id are the caller's),
        on this operator's key."""
        self._put(self._manual_pub, setpoint)

    def drive(
        self,
        *,
        deadman: bool,
        speed_mps: float = 0.0,
        yaw_rate_radps: float = 0.0,
        flipper_front_rate_radps: float = 0.0,
        flipper_rear_rate_radps: float = 0.0,
    ) -> ManualSetpoint:
        """Build a manual setpoint with this operator's id, session and next seq, and put it."""
        pub = self._manual_pub
        if pub is None:
            raise RuntimeError("StairpilotClient is not open: call open() or use it as a context manager")
        with self._send_lock:
            sp = ManualSetpoint(
                operator_id=self.operator_id, session_id=self.session_id, seq=self._take_seq(),
                deadman=bool(deadman), speed_mps=speed_mps, yaw_rate_radps=yaw_rate_radps,
                flipper_front_rate_radps=flipper_front_rate_radps, flipper_rear_rate_radps=flipper_rear_rate_radps,
            )
            self._put(pub, sp)
        return sp
