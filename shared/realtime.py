"""Real-time helpers both node kinds use (the agent and any driver): one deadline
schedule, one hand-over queue, one histogram, one rate limiter, one node report.

Pure and clock-free: every method takes the time it needs, so tests count ticks.
Only :class:`HandoverQueue` holds a lock (it is filled from zenoh's threads).
"""

from __future__ import annotations

import math
import threading
from collections import deque
from dataclasses import dataclass, field
from typing import NamedTuple

HANDOVER_QUEUE_LENGTH = 64  # payloads a callback may queue between two ticks by default


class TickStart(NamedTuple):
    late_s: float  # how long after its deadline this tick started (s; ≤ 0 when it waited)
    missed: bool  # it started a whole period or more late: its own slot was lost
    skipped: int  # later slots whose deadlines had passed too, given up (not run)


class DeadlineSchedule:
    """Absolute deadlines ``base + k·period`` (s, any monotonic time base): waiting never drifts.

    ``max_catch_up_s`` says what happens to slots a late tick leaves behind. A
    tick later than that gives up every whole period it lost (``skipped``) and
    the next deadline is the first still ahead; a tick less late runs at once and
    the next keeps its own deadline, so the mean rate stays exact.

    * A driver catches up short delays (0.25 s): every sensor sample is due.
    * A controller catches up nothing (0): every stale tick would see the same
      newest frame, and the driver keeps only the last command.

    The first deadline is one period after ``start_s`` (t = 0 is the start itself).
    """

    def __init__(self, period_s: float, start_s: float, max_catch_up_s: float = 0.0) -> None:
        if not (math.isfinite(period_s) and period_s > 0):
            raise ValueError(f"period_s = {period_s!r}; expected a finite time > 0 s")
        if not (math.isfinite(max_catch_up_s) and max_catch_up_s >= 0):
            raise ValueError(f"max_catch_up_s = {max_catch_up_s!r}; expected a finite time ≥ 0 s")
        self.period_s = period_s
        self.max_catch_up_s = max_catch_up_s
        self._base_s = start_s
        self._k = 1
        self.ticks = 0
        self.missed = 0  # ticks that started a whole period or more late
        self.skipped = 0  # slots given up

    @property
    def deadline_s(self) -> float:
        """When the next tick is due (s)."""
        return self._base_s + self._k * self.period_s

    def wait_s(self, now_s: float) -> float:
        """How long (s) to wait before the next tick; 0 when it is due."""
        return max(0.0, self.deadline_s - now_s)

    def start_tick(self, now_s: float) -> TickStart:
        """Record that the next tick starts at ``now_s`` (s) and move on."""
        late = now_s - self.deadline_s
        skipped = 0
        if late > self.max_catch_up_s and late >= self.period_s:
            skipped = int(late / self.period_s + 1e-9)  # whole periods lost (1e-9: float slack)
            self._k += skipped
            self.skipped += skipped
        missed = late >= self.period_s
        self.missed += missed
        self.ticks += 1
        self._k += 1
        return TickStart(late, missed, skipped)

    def align(self, anchor_s: float, offset_s: float, now_s: float) -> None:
        """Put the deadlines at ``anchor_s + offset_s + j·period`` (s); the next one is the first
        such time after ``now_s`` (nothing is skipped or counted late by the move)."""
        base = anchor_s + offset_s
        j = math.floor((now_s - base) / self.period_s) + 1
        self._base_s, self._k = base + j * self.period_s - self.period_s, 1


class HandoverQueue:
    """Payloads handed over from zenoh's threads: a bounded deque, the oldest dropped when full.

    ``put`` is all a callback does (no decoding there); the loop drains it each tick.
    """

    def __init__(self, maxlen: int = HANDOVER_QUEUE_LENGTH) -> None:
        self._lock = threading.Lock()
        self._items: deque = deque()
        self._maxlen = maxlen
        self.dropped = 0

    def put(self, payload: object) -> None:
        with self._lock:
            if len(self._items) >= self._maxlen:
                self._items.popleft()
                self.dropped += 1
            self._items.append(payload)

    def drain(self) -> list:
        with self._lock:
            items = list(self._items)
            self._items.clear()
        return items


class Histogram:
    """Quantiles of a non-negative quantity (s) in fixed bins: O(1) per sample, bounded memory."""

    def __init__(self, bin_s: float = 10e-6, top_s: float = 0.1) -> None:
        self.bin_s = bin_s
        self._bins = [0] * (round(top_s / bin_s) + 1)  # the last bin holds everything above
        self.count = 0
        self.max_s = 0.0

    def add(self, value_s: float) -> None:
        i = min(len(self._bins) - 1, max(0, int(value_s / self.bin_s)))
        self._bins[i] += 1
        self.count += 1
        if value_s > self.max_s:
            self.max_s = value_s

    def quantile(self, q: float) -> float:
        """The upper edge (s) of the bin holding quantile ``q`` (0..1); 0 with no samples."""
        if self.count == 0:
            return 0.0
        rank = q * self.count
        seen = 0
        for i, n in enumerate(self._bins):
            seen += n
            if seen >= rank and n:
                return min((i + 1) * self.bin_s, self.max_s)
        return self.max_s


class RateLimiter:
    """At most one admitted event per ``interval_s``; counts what it held back."""

    def __init__(self, interval_s: float) -> None:
        self.interval_s = interval_s
        self._next_s = -math.inf
        self.suppressed = 0

    def admit(self, now_s: float) -> int | None:
        """None if this event is to be suppressed, else how many were suppressed before it."""
        if now_s < self._next_s:
            self.suppressed += 1
            return None
        held, self.suppressed = self.suppressed, 0
        self._next_s = now_s + self.interval_s
        return held


@dataclass
class NodeReport:
    """What one run of a real-time node did: its loop's health and what it counted (times in s).

    ``counts`` are the node's own tallies in the order they are printed (names
    with underscores; e.g. ``frames_published`` or ``heartbeats_dropped``).
    """

    node: str  # "agent", "sim", ...
    wall_time_s: float
    ticks: int
    missed_deadlines: int
    skipped_ticks: int
    tick_p50_s: float
    tick_p99_s: float
    tick_max_s: float
    late_p99_s: float
    cpu_s: float
    counts: dict[str, int | float] = field(default_factory=dict)
    where: str = ""  # e.g. "at t = 12.00 s": where the run stopped, in the node's own terms

    def line(self) -> str:
        cpu_pct = 100.0 * self.cpu_s / self.wall_time_s if self.wall_time_s > 0 else 0.0
        tallies = ", ".join(_tally(k, v) for k, v in self.counts.items())
        where = f" {self.where}" if self.where else ""
        return (f"stopped{where} after {self.wall_time_s:.2f} s wall, {self.ticks} ticks: "
                f"{self.missed_deadlines} missed deadlines, {self.skipped_ticks} skipped; tick "
                f"p50 {self.tick_p50_s * 1e3:.2f} ms, p99 {self.tick_p99_s * 1e3:.2f} ms, "
                f"max {self.tick_max_s * 1e3:.2f} ms; start late p99 {self.late_p99_s * 1e3:.2f} ms; "
                f"cpu {self.cpu_s:.2f} s ({cpu_pct:.1f} %)" + (f"; {tallies}" if tallies else ""))


def _tally(name: str, value: int | float) -> str:
    """``frames published 12`` for a count; ``frame age p99 2.10 ms`` for a time (a name ending _s)."""
    if name.endswith("_s"):
        return f"{name[:-2].replace('_', ' ')} {value * 1e3:.2f} ms"
    return f"{name.replace('_', ' ')} {value}"
