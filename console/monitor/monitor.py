"""Headless remote monitoring: what ``stairpilot monitor`` shows and records.

The monitor only listens: it never takes control, beats or sends a command.
It subscribes to the agents' telemetry and events with its own FIFO taps
(every message is kept until the loop drains it, none is "latest wins"), so a
recording holds every telemetry tick and every event, and the status line
still shows the newest state.

* :class:`FifoTap`: a zenoh subscriber whose callback only enqueues
  ``(key, payload bytes, arrival time)``; the loop decodes.
* :class:`MonitorState`: pure bookkeeping per robot (newest telemetry and when
  it arrived, event seq gaps, counts), fed decoded messages and times.
* :class:`StateTap`: asks an agent for its state (``stairpilot/<id>/state``)
  without waiting; the replies are queued for the loop. A monitor started
  after a hold or a ``set_stairs`` learns them from it at once.
* :func:`format_status`, :func:`format_event`, :func:`format_state`: the lines
  a person reads (degrees and metres; SI inside).
* :func:`run_monitor`: the loop, polled every ``POLL_S``; sinks
  (console.monitor.record) get every message in arrival order.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple, Protocol, TextIO

import zenoh

from shared import keys
from shared.discovery import RobotWatcher
from shared.messages import (
    STALE_AFTER_S,
    Event,
    EventKind,
    GroundTruthFailure,
    HoldReason,
    Phase,
    RobotState,
    StairsInUse,
    SupervisorState,
    Telemetry,
    WireError,
)
from shared.wire import decode

STATUS_PERIOD_S = 1.0  # one status line per robot per second
POLL_S = 0.05  # the loop drains the taps this often: events are printed within 50 ms
NO_ROBOT_LINE = "no robot yet: no agent token, telemetry or event seen"
TAP_CAPACITY = 200_000  # messages a tap holds undrained (~1 h of 50 Hz telemetry); then the oldest go
STATE_TIMEOUT_S = 0.5  # a state query's bound; a live agent answers within milliseconds


class RawSample(NamedTuple):
    key: str
    payload: bytes
    received_s: float  # the monitor's clock at arrival (s)


class FifoTap:
    """Every sample on ``key_expr``, oldest first, until drained (zenoh callback -> deque)."""

    def __init__(self, session: zenoh.Session, key_expr: str, clock: Callable[[], float] = time.monotonic,
                 capacity: int = TAP_CAPACITY) -> None:
        self.key_expr = key_expr
        self._session = session
        self._clock = clock
        self._lock = threading.Lock()
        self._queue: deque[RawSample] = deque(maxlen=capacity)
        self.overflowed = 0  # dropped because the loop did not drain in time
        self._subscriber: zenoh.Subscriber | None = None

    def open(self) -> FifoTap:
        if self._subscriber is None:
            self._subscriber = self._session.declare_subscriber(self.key_expr, self._on_sample)
        return self

    def _on_sample(self, sample: zenoh.Sample) -> None:  # zenoh thread: copy and enqueue only
        raw = RawSample(str(sample.key_expr), sample.payload.to_bytes(), self._clock())
        with self._lock:
            if len(self._queue) == self._queue.maxlen:
                self.overflowed += 1
            self._queue.append(raw)

    def drain(self) -> list[RawSample]:
        with self._lock:
            out = list(self._queue)
            self._queue.clear()
        return out

    def close(self) -> None:
        sub, self._subscriber = self._subscriber, None
        if sub is not None:
            try:
                sub.undeclare()
            except zenoh.ZError:
                pass  # the session was closed first

    def __enter__(self) -> FifoTap:
        return self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()


class StateTap:
    """Asks agents for their state without blocking the loop: ``ask(key)`` sends one query whose
    replies (zenoh thread) are only queued; ``drain()`` hands them over, oldest first."""

    def __init__(self, session: zenoh.Session, clock: Callable[[], float] = time.monotonic,
                 timeout_s: float = STATE_TIMEOUT_S) -> None:
        self._session, self._clock, self._timeout_s = session, clock, timeout_s
        self._lock = threading.Lock()
        self._queue: deque[RawSample] = deque(maxlen=1000)
        self.asked = 0

    def ask(self, key_expr: str) -> None:
        self.asked += 1
        try:
            self._session.get(key_expr, self._on_reply, timeout=self._timeout_s)
        except zenoh.ZError:
            pass  # the session is closing

    def _on_reply(self, reply: zenoh.Reply) -> None:  # zenoh thread: copy and enqueue only
        if reply.ok is None:
            return  # an error reply (no tick yet) or the timeout: nothing to show
        raw = RawSample(str(reply.ok.key_expr), reply.ok.payload.to_bytes(), self._clock())
        with self._lock:
            self._queue.append(raw)

    def drain(self) -> list[RawSample]:
        with self._lock:
            out = list(self._queue)
            self._queue.clear()
        return out


def decode_for_key(raw: RawSample, type_: type) -> Any:
    """The message in ``raw``; WireError if it does not decode or names another robot than its key."""
    msg = decode(raw.payload, type_)
    if msg.robot_id != keys.robot_id_of(raw.key):
        raise WireError(f"{type_.__name__} for robot {msg.robot_id!r} on key {raw.key!r}")
    return msg


# ---------------------------------------------------------------- pure state


@dataclass
class RobotView:
    """What the monitor knows of one robot."""

    robot_id: str
    latest: Telemetry | None = None
    received_s: float | None = None  # monitor clock (s) when ``latest`` arrived
    alive: bool | None = None  # agent liveliness token; None: not reported
    telemetry: int = 0
    events: int = 0
    malformed: int = 0
    events_missed: int = 0  # gaps in the agent's event seq
    failures: int = 0  # ground-truth failures a simulator driver published (sim/failures)
    restarts: int = 0  # the event seq went down: the agent restarted
    first_event_seq: int | None = None
    last_event_seq: int | None = None
    hold_reason: HoldReason = HoldReason.NONE  # the hold whose words are known (from the state or its event)
    hold_text: str = ""
    state: RobotState | None = None  # the agent's answer to the state query, when it joined


@dataclass
class MonitorState:
    """Per-robot views, fed decoded messages; knows nothing of zenoh or the terminal."""

    robot_filter: str | None = None  # only this robot (None: every robot seen)
    robots: dict[str, RobotView] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.robot_filter is not None:
            self.view(self.robot_filter)

    def wants(self, robot_id: str | None) -> bool:
        return robot_id is not None and (self.robot_filter is None or robot_id == self.robot_filter)

    def view(self, robot_id: str) -> RobotView:
        if robot_id not in self.robots:
            self.robots[robot_id] = RobotView(robot_id)
        return self.robots[robot_id]

    def on_telemetry(self, tel: Telemetry, received_s: float) -> None:
        v = self.view(tel.robot_id)
        v.telemetry += 1
        v.latest, v.received_s = tel, received_s

    def on_event(self, ev: Event) -> str | None:
        """Count ``ev``; returns a note when its seq shows a gap or an agent restart."""
        v = self.view(ev.robot_id)
        v.events += 1
        note = None
        last = v.last_event_seq
        if v.first_event_seq is None:
            v.first_event_seq = ev.seq
        elif ev.seq > last + 1:
            v.events_missed += ev.seq - last - 1
            note = f"{ev.robot_id}: {ev.seq - last - 1} event(s) missed (seq {last + 1}..{ev.seq - 1})"
        elif ev.seq <= last:
            v.restarts += 1
            note = f"{ev.robot_id}: event seq went back from {last} to {ev.seq}: the agent restarted"
        v.last_event_seq = ev.seq
        return note

    def on_state(self, state: RobotState) -> None:
        """The agent's state as it answered when this monitor joined (or the agent appeared)."""
        v = self.view(state.robot_id)
        v.state = state
        if state.hold_reason is not HoldReason.NONE:
            v.hold_reason, v.hold_text = state.hold_reason, state.hold_text

    def on_hold_event(self, ev: Event) -> None:
        """A hold event names its reason in words: the status line shows them while it lasts."""
        if ev.kind is EventKind.HOLD and ev.code:
            v = self.view(ev.robot_id)
            v.hold_reason, v.hold_text = HoldReason(ev.code), ev.text

    def on_failure(self, failure: GroundTruthFailure) -> None:
        self.view(failure.robot_id).failures += 1

    def on_malformed(self, robot_id: str | None) -> None:
        if robot_id is not None and self.wants(robot_id):
            self.view(robot_id).malformed += 1

    def on_presence(self, robot_id: str, alive: bool) -> None:
        self.view(robot_id).alive = alive

    def status_lines(self, now_s: float, stale_after_s: float = STALE_AFTER_S) -> list[str]:
        if not self.robots:
            return [NO_ROBOT_LINE]
        return [format_status(v, now_s, stale_after_s) for _rid, v in sorted(self.robots.items())]

    def summary_lines(self) -> list[str]:
        out = []
        for rid, v in sorted(self.robots.items()):
            seqs = "" if v.first_event_seq is None else f" (seq {v.first_event_seq}..{v.last_event_seq})"
            failures = f", {v.failures} ground-truth failures" if v.failures else ""
            out.append(f"{rid}: {v.telemetry} telemetry, {v.events} events{seqs}, {v.events_missed} missed, "
                       f"{v.malformed} malformed{failures}")
        return out


# ---------------------------------------------------------------- formatting


def _deg(rad: float) -> str:
    return f"{math.degrees(rad):+.1f}°"


def format_status(view: RobotView, now_s: float, stale_after_s: float = STALE_AFTER_S) -> str:
    """One status line: id, link age or STALE, phase, supervisor, attitude, flippers, progress, controller.

    ``now_s`` is the monitor's clock (s), the one ``view.received_s`` was taken on.
    """
    gone = " (agent gone)" if view.alive is False else ""
    tel = view.latest
    if tel is None or view.received_s is None:
        return f"{view.robot_id}  no telemetry yet{gone}"
    age = max(0.0, now_s - view.received_s)
    link = f"STALE {age:.1f} s" if age > stale_after_s else f"link {age:.2f} s"
    sup = "ok" if tel.supervisor is SupervisorState.OK and tel.hold_reason is HoldReason.NONE \
        else f"HOLD {tel.hold_reason.value}"
    if tel.hold_reason is not HoldReason.NONE and tel.hold_reason is view.hold_reason and view.hold_text:
        sup += f" ({view.hold_text})"
    heading = "" if tel.heading_error_rad is None else f" heading {_deg(tel.heading_error_rad)}"
    direction = "" if tel.direction is None else f" ({tel.direction.value})"
    return (f"{view.robot_id}  {link}{gone} | t {tel.stamp_s:.1f} s | {tel.phase.value}{direction}"
            f"{' MANUAL' if tel.manual and tel.phase is not Phase.MANUAL else ''} | sup {sup}"
            f" | pitch {_deg(tel.pitch_rad)} roll {_deg(tel.roll_rad)}{heading}"
            f" | flippers F {_deg(tel.flipper_front_rad)} R {_deg(tel.flipper_rear_rad)}"
            f" | dist {tel.distance_m:.2f} m | steps {tel.steps_passed}"
            f" | ctl {tel.controller or '-'}")


def format_event(ev: Event) -> str:
    """One event line: robot, robot time (s), kind, phase, text and code."""
    code = f" [{ev.code}]" if ev.code else ""
    return f"{ev.robot_id}  t {ev.stamp_s:.3f} s  {ev.kind.value.upper():<8} {ev.phase.value:<22} {ev.text}{code}"


def format_stairs(stairs: StairsInUse | None) -> str:
    if stairs is None:
        return "none set"
    return f"θs {math.degrees(stairs.incline_rad):.1f}° p {stairs.pitch_m * 1000.0:.0f} mm n {stairs.steps}"


def describe_state(state: RobotState) -> str:
    """A robot's state as its agent answered it, in one line without the id: phase and why,
    supervisor (a hold's reason in words), stairs in use, controller."""
    direction = "" if state.direction is None else f" ({state.direction.value})"
    why = f": {state.phase_text}" if state.phase_text and state.phase in (Phase.PAUSED, Phase.SAFE_HOLD) else ""
    if state.supervisor is SupervisorState.OK and state.hold_reason is HoldReason.NONE:
        sup = "ok"
    else:
        sup = f"HOLD {state.hold_reason.value}" + (f" ({state.hold_text})" if state.hold_text else "")
    return (f"{state.phase.value}{direction}{why} | sup {sup} | stairs {format_stairs(state.stairs)}"
            f" | ctl {state.controller or '-'}")


def format_state(state: RobotState) -> str:
    """The line the monitor prints when it learns a robot's state: robot time and the state."""
    return f"{state.robot_id}  t {state.stamp_s:.3f} s  STATE    {describe_state(state)} (events up to seq {state.event_seq})"


def format_failure(f: GroundTruthFailure) -> str:
    """One line per ground-truth failure (the simulator's judges, never the agent's view)."""
    return f"{f.robot_id}  t {f.t_s:.3f} s  FAILURE  (ground truth) {f.mode}: {f.detail}"


# ---------------------------------------------------------------- the loop


class Sink(Protocol):
    """Where every message goes, in arrival order (console.monitor.record)."""

    def telemetry(self, tel: Telemetry, received_s: float | None = None) -> None: ...
    def event(self, ev: Event, received_s: float | None = None) -> None: ...
    def flush(self) -> None: ...
    def close(self) -> None: ...


@dataclass
class MonitorResult:
    state: MonitorState
    tap_overflows: int


def topic_keys(robot_id: str | None) -> tuple[str, str, str]:
    """(telemetry, events, ground-truth failures) key expressions of one robot, or of every robot."""
    if robot_id is None:
        return keys.ALL_TELEMETRY, keys.ALL_EVENTS, keys.ALL_SIM_FAILURES
    return keys.telemetry(robot_id), keys.events(robot_id), keys.sim_failures(robot_id)


def run_monitor(
    session: zenoh.Session,
    *,
    robot_id: str | None,
    stop: threading.Event,
    out: TextIO,
    sinks: Sequence[Sink] = (),
    duration_s: float | None = None,
    on_ready: Callable[[], None] | None = None,
    clock: Callable[[], float] = time.monotonic,
) -> MonitorResult:
    """Monitor until ``stop`` is set or ``duration_s`` (s) has passed; sinks are flushed, not closed.

    Prints a status line per robot every STATUS_PERIOD_S and every event as it is drained.
    """
    state = MonitorState(robot_filter=robot_id)
    tel_key, ev_key, fail_key = topic_keys(robot_id)
    states = StateTap(session, clock)
    with FifoTap(session, tel_key, clock) as tel_tap, FifoTap(session, ev_key, clock) as ev_tap, \
            FifoTap(session, fail_key, clock) as fail_tap, RobotWatcher(session) as watcher:
        if on_ready is not None:
            on_ready()
        t0 = clock()
        next_status = t0 + STATUS_PERIOD_S
        while True:
            now = clock()
            finished = stop.is_set() or (duration_s is not None and now - t0 >= duration_s)
            lines = _drain_once(state, watcher, tel_tap, ev_tap, sinks, fail_tap, states)
            if now >= next_status:
                lines += state.status_lines(now)
                next_status = max(next_status + STATUS_PERIOD_S, now)  # a late loop does not burst
            if lines:
                out.write("".join(line + "\n" for line in lines))
                out.flush()
            for sink in sinks:
                sink.flush()
            if finished:
                break
            stop.wait(POLL_S)
        overflows = tel_tap.overflowed + ev_tap.overflowed + fail_tap.overflowed
    return MonitorResult(state, overflows)


def _drain_once(state: MonitorState, watcher: RobotWatcher, tel_tap: FifoTap, ev_tap: FifoTap,
                sinks: Iterable[Sink], fail_tap: FifoTap | None = None,
                states: StateTap | None = None) -> list[str]:
    lines: list[str] = []
    for change in watcher.changes():
        if state.wants(change.robot_id):
            state.on_presence(change.robot_id, change.alive)
            lines.append(f"{'+' if change.alive else '-'} {change.robot_id}: agent "
                         f"{'alive' if change.alive else 'gone'}")
            if change.alive and states is not None:
                # already there when the monitor started (the token's history), or just (re)started:
                # where does it stand now? (a hold, the stairs: events before now were never seen here)
                states.ask(keys.state(change.robot_id))
    for raw in states.drain() if states is not None else ():
        snap = _decoded(state, raw, RobotState, "robot state", lines)
        if snap is not None and state.wants(snap.robot_id):
            state.on_state(snap)
            lines.append(format_state(snap))
    for raw in tel_tap.drain():
        try:
            tel = decode_for_key(raw, Telemetry)
        except WireError:
            state.on_malformed(keys.robot_id_of(raw.key))
            continue
        state.on_telemetry(tel, raw.received_s)
        for sink in sinks:
            sink.telemetry(tel, raw.received_s)
    for raw in ev_tap.drain():
        if (ev := _decoded(state, raw, Event, "event", lines)) is None:
            continue
        if note := state.on_event(ev):
            lines.append(f"! {note}")
        state.on_hold_event(ev)
        lines.append(format_event(ev))
        for sink in sinks:
            sink.event(ev, raw.received_s)
    for raw in fail_tap.drain() if fail_tap is not None else ():
        failure = _decoded(state, raw, GroundTruthFailure, "ground-truth failure", lines)
        if failure is not None and state.wants(failure.robot_id):
            state.on_failure(failure)
            lines.append(format_failure(failure))
    return lines


def _decoded(state: MonitorState, raw: RawSample, type_: type, what: str, lines: list[str]) -> Any:
    """The message in ``raw``, or None after counting it malformed and noting it in ``lines``."""
    try:
        return decode_for_key(raw, type_)
    except WireError as exc:
        state.on_malformed(keys.robot_id_of(raw.key))
        lines.append(f"! malformed {what} on {raw.key}: {exc}")
        return None
