"""Fault injection on the sensor stream: dropouts, latency, one non-finite frame.

Times are sensor (simulation) time in seconds; a fault applies to the frames
*sampled* in its interval. Latency delays delivery by whole sensor periods:
``step`` then returns the frame sampled that long ago, with its own stamp.
"""

from __future__ import annotations

import math
from collections import deque

from shared.messages import SensorFrame

TIME_EPS_S = 1e-9  # sample instants are sums of dt; compare them with this slack
NAN3 = (math.nan, math.nan, math.nan)


class Faults:
    def __init__(self, dt: float) -> None:
        self.dt = dt
        self.dropouts: list[tuple[float, float]] = []  # [start, end) in s
        self.nonfinite: list[float] = []  # pending, sorted
        self.latency_steps = 0
        self._sent: deque[SensorFrame | None] = deque(maxlen=1)
        self.passthrough = True  # no fault pending: every frame is delivered as sampled, at once

    def add_dropout(self, t_start: float, duration: float) -> None:
        if not (math.isfinite(t_start) and math.isfinite(duration) and duration >= 0.0):
            raise ValueError(f"IMU dropout ({t_start!r}, {duration!r}) needs a finite start and a duration ≥ 0 s")
        self.dropouts.append((t_start, t_start + duration))
        self._update()

    def add_nonfinite(self, t: float) -> None:
        if not math.isfinite(t):
            raise ValueError(f"non-finite IMU frame time {t!r} must be a finite time in s")
        self.nonfinite.append(t)
        self.nonfinite.sort()
        self._update()

    def set_latency(self, seconds: float) -> None:
        if not (math.isfinite(seconds) and seconds >= 0.0):
            raise ValueError(f"latency {seconds!r} must be a finite time ≥ 0 s")
        self.latency_steps = round(seconds / self.dt)
        old = list(self._sent)
        self._sent = deque(old[-(self.latency_steps + 1) :], maxlen=self.latency_steps + 1)
        self._update()

    def _update(self) -> None:
        self.passthrough = not self.dropouts and not self.nonfinite and self.latency_steps == 0

    def dropped(self, t: float) -> bool:
        """Whether the frame sampled at t (s) is lost; dropouts over by t are forgotten (t only grows)."""
        if not self.dropouts:
            return False
        hit = any(a - TIME_EPS_S <= t < b - TIME_EPS_S for a, b in self.dropouts)
        ended = [d for d in self.dropouts if t >= d[1] - TIME_EPS_S]
        if ended:
            self.dropouts = [d for d in self.dropouts if d not in ended]
            self._update()
        return hit

    def corrupt(self, frame: SensorFrame) -> SensorFrame:
        """The first frame sampled at or after a pending non-finite time reads NaN (IMU)."""
        if self.nonfinite and frame.stamp_s + TIME_EPS_S >= self.nonfinite[0]:
            self.nonfinite.pop(0)
            self._update()
            return SensorFrame(
                seq=frame.seq,
                stamp_s=frame.stamp_s,
                accel_mps2=NAN3,
                gyro_radps=NAN3,
                track_left_m=frame.track_left_m,
                track_right_m=frame.track_right_m,
                flipper_front_rad=frame.flipper_front_rad,
                flipper_rear_rad=frame.flipper_rear_rad,
            )
        return frame

    def pass_through(self, frame: SensorFrame) -> SensorFrame:
        """:meth:`deliver` while :attr:`passthrough`: the frame arrives as sampled."""
        self._sent.append(frame)
        return frame

    def deliver(self, frame: SensorFrame | None) -> SensorFrame | None:
        """Push the frame sampled now; return the one that arrives now (latency), if any."""
        self._sent.append(frame)
        if len(self._sent) < self.latency_steps + 1:
            return None
        return self._sent[0]
