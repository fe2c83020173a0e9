"""The pure core of the simulator driver node: command judging, the motor watchdog,
deadline scheduling and tick statistics. No zenoh, no clock, no I/O: every
function takes the time or the tick it needs, so tests count ticks.
"""

from __future__ import annotations

import math
import threading
from collections import deque
from dataclasses import dataclass
from typing import NamedTuple

from shared.messages import ActuatorCommand
from shared.profiles import RobotProfile
from shared.wire import WireError, decode

# A real motor driver stops when its controller goes quiet; so does this one.
# 0.5 s = 100 IMU periods at 200 Hz: far above the agent's tick (5 ms), short
# enough that a dead agent cannot drive the robot a stair edge further (0.8 m/s
# at most, 0.05 m/s when climbing: 25 mm).
COMMAND_TIMEOUT_S = 0.5
# Payloads the zenoh callback may queue between two ticks before the oldest are
# dropped (and counted): bounds the judging work one tick can be given by a flood.
COMMAND_QUEUE_LENGTH = 64
# A stall longer than this (a suspended process, a swapped machine) is not
# caught up tick by tick: the backlog is dropped and the schedule moves on.
MAX_CATCH_UP_S = 0.25
REFUSAL_LOG_INTERVAL_S = 1.0  # at most one refusal line on stderr per this much time
LIMIT_TOLERANCE = 1e-9  # floating-point slack on the profile's limits (m/s, rad)


@dataclass(frozen=True)
class CommandLimits:
    """What the driver accepts: |track speed| ≤ max_track_mps (m/s), flipper targets in
    [flipper_min_rad, flipper_max_rad] (rad)."""

    max_track_mps: float
    flipper_min_rad: float
    flipper_max_rad: float

    @classmethod
    def of(cls, robot: RobotProfile) -> CommandLimits:
        return cls(robot.tracks.max_speed, robot.flippers.angle_min, robot.flippers.angle_max)


def check_command(payload: bytes, limits: CommandLimits) -> ActuatorCommand | str:
    """The command in ``payload``, or one line saying why it is refused.

    Refused: anything shared.wire refuses (not msgpack, wrong fields or types,
    a non-finite number, another schema version), a track speed beyond the
    profile's limit, a flipper target outside the flipper range.
    """
    try:
        cmd: ActuatorCommand = decode(payload, ActuatorCommand)
    except WireError as exc:
        return str(exc)
    v = limits.max_track_mps + LIMIT_TOLERANCE
    for side, speed in (("left", cmd.track_left_mps), ("right", cmd.track_right_mps)):
        if abs(speed) > v:
            return (f"track_{side}_mps = {speed:g} m/s is out of range; "
                    f"allowed ±{limits.max_track_mps:g} m/s")
    lo, hi = limits.flipper_min_rad - LIMIT_TOLERANCE, limits.flipper_max_rad + LIMIT_TOLERANCE
    for name, angle in (("front", cmd.flipper_front_rad), ("rear", cmd.flipper_rear_rad)):
        if not lo <= angle <= hi:
            return (f"flipper_{name}_rad = {angle:g} rad ({math.degrees(angle):.1f}°) is out of range; "
                    f"allowed {limits.flipper_min_rad:.4g} to {limits.flipper_max_rad:.4g} rad "
                    f"({math.degrees(limits.flipper_min_rad):.0f}° to {math.degrees(limits.flipper_max_rad):.0f}°)")
    return cmd


class CommandGate:
    """Judges every actuator payload and says what the motors do at each tick.

    The newest valid command drives the motors until ``timeout_ticks`` ticks pass
    without another; then the motors stop: tracks 0, flippers held at the angles
    measured when the timeout began (a real driver holds its encoder position).
    Before the first valid command the motors are stopped the same way.
    """

    def __init__(self, limits: CommandLimits, timeout_ticks: int) -> None:
        if timeout_ticks < 1:
            raise ValueError(f"timeout_ticks = {timeout_ticks} must be ≥ 1")
        self.limits = limits
        self.timeout_ticks = timeout_ticks
        self.valid = 0
        self.refused = 0
        self.last_refusal = ""
        self._last: ActuatorCommand | None = None
        self._last_tick = 0
        self._held: tuple[float, float] | None = None

    def offer(self, payload: bytes, tick: int) -> str | None:
        """Judge one payload received before ``tick``; None if accepted, else the reason."""
        result = check_command(payload, self.limits)
        if isinstance(result, str):
            self.refused += 1
            self.last_refusal = result
            return result
        self.valid += 1
        self._last, self._last_tick, self._held = result, tick, None
        return None

    def stopped(self, tick: int) -> bool:
        """True when no valid command is fresh at ``tick`` (the motors are stopped)."""
        return self._last is None or tick - self._last_tick >= self.timeout_ticks

    def command_for(self, tick: int, stamp_s: float, measured_flippers_rad: tuple[float, float]) -> ActuatorCommand:
        """What the motors get at ``tick``: the newest valid command, or the stop command."""
        if not self.stopped(tick):
            assert self._last is not None
            return self._last
        if self._held is None:
            self._held = measured_flippers_rad
        return ActuatorCommand(
            seq=0, stamp_s=stamp_s, track_left_mps=0.0, track_right_mps=0.0,
            flipper_front_rad=self._held[0], flipper_rear_rad=self._held[1],
        )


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


class TickStart(NamedTuple):
    late_s: float  # how late this tick started against its deadline (≥ 0 when it waited)
    missed: bool  # it started a whole period or more late: its slot was lost
    skipped: int  # periods given up before it (after a long stall)


class TickSchedule:
    """Absolute deadlines ``start + k·period``: waiting for the next never drifts.

    A late tick runs at once and the next keeps its own deadline (catch-up), so
    the mean rate stays exact; after a stall longer than ``max_catch_up_s`` the
    backlog is dropped (counted in ``skipped``) instead of bursting it out.
    """

    def __init__(self, period_s: float, start_s: float, max_catch_up_s: float = MAX_CATCH_UP_S) -> None:
        if not (period_s > 0 and math.isfinite(period_s)):
            raise ValueError(f"period_s = {period_s!r} must be a finite time > 0 s")
        self.period_s = period_s
        self.max_catch_up_s = max_catch_up_s
        self._start_s = start_s
        self._k = 1  # the first tick is one period after the start (t = 0 is the reset frame)
        self.missed = 0
        self.skipped = 0

    @property
    def deadline_s(self) -> float:
        """When the next tick is due (the clock's time base, s)."""
        return self._start_s + self._k * self.period_s

    def wait_s(self, now_s: float) -> float:
        """How long to wait (s) before the next tick; 0 if it is due."""
        return max(0.0, self.deadline_s - now_s)

    def start_tick(self, now_s: float) -> TickStart:
        """Record that the next tick starts at ``now_s`` and move on to the one after."""
        late = now_s - self.deadline_s
        skipped = 0
        if late > self.max_catch_up_s:
            skipped = int(late / self.period_s + 1e-9)  # whole periods lost (1e-9: float slack)
            self._k += skipped
            self.skipped += skipped
            late = now_s - self.deadline_s
        missed = late >= self.period_s or skipped > 0
        if missed:
            self.missed += 1
        self._k += 1
        return TickStart(late, missed, skipped)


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


class CommandQueue:
    """Payloads handed over from the zenoh thread: a bounded deque, oldest dropped when full.

    ``put`` is all the callback does (no decoding there); the loop drains it each tick.
    """

    def __init__(self, maxlen: int = COMMAND_QUEUE_LENGTH) -> None:
        self._lock = threading.Lock()
        self._items: deque[bytes] = deque()
        self._maxlen = maxlen
        self.dropped = 0

    def put(self, payload: bytes) -> None:
        with self._lock:
            if len(self._items) >= self._maxlen:
                self._items.popleft()
                self.dropped += 1
            self._items.append(payload)

    def drain(self) -> list[bytes]:
        with self._lock:
            items = list(self._items)
            self._items.clear()
        return items
