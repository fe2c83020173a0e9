"""The agent's control-tick schedule: absolute deadlines, missed slots skipped (pure, no clock).

Deadlines are ``base + k·period`` (integer k), so waiting never drifts. A tick
that starts a whole period or more after its deadline is *late*: it runs at
once for the newest slot and the slots whose deadlines also passed are
*skipped* — a controller gains nothing from a burst of stale ticks (every one
would see the same newest sensor frame) and the driver only keeps the last.

:meth:`ControlSchedule.align` moves the phase so that ticks fall a fixed offset
after the sensor frames arrive (the node aligns them half a period after the
first frame): the core records a frame's arrival at the tick that takes it, so
a tick just before each frame would make every frame look a period older than
it is, and the 3-period stale-sensor limit would trip on ordinary jitter.
"""

from __future__ import annotations

import math
from typing import NamedTuple


class TickStart(NamedTuple):
    late_s: float  # how long after its deadline this tick started (s; ≤ 0 when it waited)
    missed: bool  # it started a whole period or more late
    skipped: int  # later slots whose deadlines had passed too: not run


class ControlSchedule:
    """Deadlines ``base_s + k·period_s`` (s, any monotonic time base); the first is one period after ``start_s``."""

    def __init__(self, period_s: float, start_s: float) -> None:
        if not (math.isfinite(period_s) and period_s > 0):
            raise ValueError(f"period_s = {period_s!r}; expected a finite time > 0 s")
        self.period_s = period_s
        self._base_s = start_s
        self._k = 1
        self.ticks = 0
        self.late = 0  # ticks that started a period or more late
        self.skipped = 0  # slots given up

    @property
    def deadline_s(self) -> float:
        """When the next tick is due (s)."""
        return self._base_s + self._k * self.period_s

    def wait_s(self, now_s: float) -> float:
        """How long (s) to wait before the next tick; 0 when it is due."""
        return max(0.0, self.deadline_s - now_s)

    def start_tick(self, now_s: float) -> TickStart:
        """Record that the next tick starts at ``now_s`` (s) and move to the next slot still ahead."""
        late = now_s - self.deadline_s
        missed = late >= self.period_s
        skipped = int(late // self.period_s) if missed else 0
        self._k += skipped + 1
        self.ticks += 1
        self.late += missed
        self.skipped += skipped
        return TickStart(late, missed, skipped)

    def align(self, anchor_s: float, offset_s: float, now_s: float) -> None:
        """Put the deadlines at ``anchor_s + offset_s + j·period`` (s); the next one is the first
        such time after ``now_s`` (nothing is skipped or counted late by the move)."""
        base = anchor_s + offset_s
        j = math.floor((now_s - base) / self.period_s) + 1
        self._base_s, self._k = base + j * self.period_s - self.period_s, 1
