"""The agent's independent watchdog: safe outputs when the control loop stops ticking.

The control loop (robot_agent.node.agent_node) counts its ticks; a thread of its
own, on its own timer, looks at that count every ``CHECK_PERIOD_S``. When no tick
has come for ``TIMEOUT_S`` it sends the hold's safe command to the driver itself
(tracks 0, flippers frozen at the angles measured last) and goes on sending it
every check until the loop ticks again. The loop, when it comes back, holds —
latched, ``loop_overrun`` — if the watchdog *saw* the loop stuck for longer than
the grace time (``latch_after_s``: the profile's ``supervisor.sensor_grace_s``)
while the watchdog itself kept its own period (the process ran, the loop did not:
a blocked call, a bug). A shorter silence is a transient the graded responses
pause for (docs/safety.md): the safe command covered it, and the supervisor
grades the stall by how late the loop's tick started. The watchdog's thread being
on time does not prove the loop's was runnable-but-stuck: on a loaded machine the
scheduler runs each thread on its own, and a thread that sleeps nearly always (the
watchdog) is woken sooner than one that works (the loop) — measured: a 0.122 s
silence seen by the watchdog in 1 of 10 missions under ``bench stress --busy 4``
at load 9, which a latch at the timeout itself turned into a spurious hold.
When the watchdog's own checks were late as well (the whole process was not
scheduled: SIGSTOP) it did not see the stall happen; its safe command went out
anyway, and the stall is graded by the loop's lateness alone.

:class:`LoopWatchdog` is the decision alone: tick counts and times in, a verdict
out, no clock and no thread of its own (tests count ticks); :class:`WatchdogThread`
is the thin edge that runs it.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

# Safe outputs within TIMEOUT_S + CHECK_PERIOD_S (+ the publication, < 1 ms on loopback) of
# the last tick: 0.14 s, inside the 0.2 s the issue asks; 24 periods at 200 Hz, well above
# a scheduler hiccup of the loop alone (the loop pauses for 15 ms, holds past 0.25 s).
TIMEOUT_S = 0.12
CHECK_PERIOD_S = 0.02
# A check interval longer than this many periods was not watched (the watchdog itself was
# not running): it counts for the safe command, not as seen.
WATCHED_PERIODS = 2.0
LATCH_AFTER_S = 0.25  # Kenaf's supervisor.sensor_grace_s; the node passes its profile's


@dataclass(frozen=True)
class Verdict:
    """What one check says: send the safe command now (``trip``); and whether the stall,
    as the watchdog saw it, must latch a hold when the loop comes back (``latch``, with
    ``why`` in words)."""

    trip: bool = False
    latch: bool = False
    why: str = ""


QUIET = Verdict()


class LoopWatchdog:
    """Counts the loop's ticks between checks (see the module doc)."""

    def __init__(self, timeout_s: float = TIMEOUT_S, check_period_s: float = CHECK_PERIOD_S,
                 latch_after_s: float = LATCH_AFTER_S) -> None:
        if not (0.0 < check_period_s < timeout_s):
            raise ValueError(f"check period {check_period_s!r} s must be above 0 and below the timeout "
                             f"{timeout_s!r} s")
        self.timeout_s, self.check_period_s = timeout_s, check_period_s
        self.latch_after_s = max(latch_after_s, timeout_s)  # a silence it saw longer than this latches
        self._ticks: int | None = None
        self._since_s = 0.0  # when a check first saw the current tick count
        self._watched_s = 0.0  # of the silence since then, how much checks on time saw
        self._last_check_s: float | None = None
        self.trips = 0  # stalls that made it send the safe command
        self.latches = 0  # of them, those it saw happen

    def check(self, now_s: float, ticks: int) -> Verdict:
        """One check at ``now_s`` (s) with the loop's tick count ``ticks``."""
        prev, self._last_check_s = self._last_check_s, now_s
        if ticks == 0:  # not armed before the loop's first tick: nothing sent yet to stop, and
            return QUIET  # a slow start (imports, a rerun sink opening) is no stall of a running loop
        if ticks != self._ticks:  # the loop ticked since the last check: all is well
            self._ticks, self._since_s, self._watched_s = ticks, now_s, 0.0
            return QUIET
        assert prev is not None
        gap = now_s - prev
        if gap <= WATCHED_PERIODS * self.check_period_s:
            self._watched_s += gap
        silent = now_s - self._since_s
        if silent < self.timeout_s:
            return QUIET
        first = silent - gap < self.timeout_s  # this check is the first to find it silent this long
        self.trips += first
        latch = self._watched_s > self.latch_after_s + 1e-9
        why = (f"the control loop did not tick for {silent:.3f} s while the watchdog ran, longer than "
               f"{self.latch_after_s:.3f} s; the watchdog sent the safe command after {self.timeout_s:.3f} s"
               ) if latch else ""
        return Verdict(trip=True, latch=latch, why=why)


class WatchdogThread(threading.Thread):
    """Runs :class:`LoopWatchdog` every check period on ``clock``: ``safe()`` on each trip,
    ``latch(why)`` once per stall it saw (the loop reads it at its next tick)."""

    def __init__(self, ticks: Callable[[], int], safe: Callable[[], None], latch: Callable[[str], None], *,
                 watchdog: LoopWatchdog | None = None, clock: Callable[[], float] = time.monotonic) -> None:
        super().__init__(name="agent-watchdog", daemon=True)
        self.watchdog = watchdog or LoopWatchdog()
        self._ticks, self._safe, self._latch, self._clock = ticks, safe, latch, clock
        self.halt = threading.Event()

    def run(self) -> None:
        latched_at: int | None = None  # the tick count of the stall already latched
        while not self.halt.wait(self.watchdog.check_period_s):
            ticks = self._ticks()
            verdict = self.watchdog.check(self._clock(), ticks)
            if verdict.trip:
                self._safe()
            if verdict.latch and latched_at != ticks:
                latched_at = ticks
                self.watchdog.latches += 1
                self._latch(verdict.why)

    def stop(self) -> None:
        self.halt.set()
        self.join(timeout=1.0)
