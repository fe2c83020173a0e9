"""Sensor-stream sanity the supervisor judges (docs/safety.md, "Sensor sanity").

Pure and cheap (one comparison per field per frame), no clock of its own:
:meth:`StreamSanity.observe` takes each frame the core steps with, its arrival
time on the agent's clock (s) and whether the tracks are driven, and keeps two
figures for :class:`robot_agent.core.supervisor.SupervisorInputs`:

* ``same_frames`` — how many frames in a row, up to the newest, carried
  bit-identical gyro and accelerometer readings while the tracks were driven
  (0 while they stand). A real IMU's noise spans several counts of its
  converter on every axis, so even two identical six-axis samples in a row are
  improbable; many in a row while the robot drives mean a frozen IMU or a
  driver repeating its last sample.
* ``lag_s`` — how much longer than usual the newest frame took from its
  sampling (``stamp_s``, the driver's clock) to its arrival (the agent's clock).

The driver's clock and the agent's need not share an epoch. Unless the driver
stamps on the agent's clock (``shared_clock=True``: the lockstep runner, whose
simulator time is the core's time), the offset arrival − stamp is learnt as the
least one seen — the fastest delivery — and allowed to creep up by
:data:`CLOCK_DRIFT_ALLOWANCE` (two quartz clocks drift apart by 20–50 ppm), so
a stream that starts arriving late (a driver that buffers, a queue that backs
up) shows its lag, while a latency present from the very first frame is
invisible (it is the baseline). With a shared clock the lag is arrival − stamp
itself.
"""

from __future__ import annotations

import math

from shared.messages import SensorFrame

# s of offset creep per s: how far apart two clocks may drift (100 ppm, twice a cheap quartz).
CLOCK_DRIFT_ALLOWANCE = 1e-4


class StreamSanity:
    """Stuck-IMU run length and stamp lag of the frames the core steps with."""

    __slots__ = ("shared_clock", "same_frames", "lag_s", "_base_s", "_last_t", "_accel", "_gyro")

    def __init__(self, shared_clock: bool = False) -> None:
        self.shared_clock = shared_clock
        self.same_frames = 0
        self.lag_s = 0.0
        self._base_s: float | None = 0.0 if shared_clock else None
        self._last_t: float | None = None
        self._accel: tuple[float, float, float] | None = None
        self._gyro: tuple[float, float, float] | None = None

    def observe(self, frame: SensorFrame, arrival_s: float, driving: bool) -> None:
        """Fold in one finite frame that arrived at ``arrival_s`` (agent clock, s);
        ``driving``: the tracks were commanded to move when it was sampled."""
        accel, gyro = frame.accel_mps2, frame.gyro_radps
        if driving and accel == self._accel and gyro == self._gyro:
            self.same_frames = max(self.same_frames, 1) + 1
        else:
            self.same_frames = 1 if driving else 0
        self._accel, self._gyro = accel, gyro
        offset = arrival_s - frame.stamp_s
        if not math.isfinite(offset):
            return
        base = self._base_s
        if not self.shared_clock:
            if base is None:
                base = offset
            else:
                crept = base + CLOCK_DRIFT_ALLOWANCE * max(0.0, arrival_s - (self._last_t or arrival_s))
                base = offset if offset < crept else crept
            self._base_s = base
        self._last_t = arrival_s
        self.lag_s = max(0.0, offset - (base or 0.0))
