"""Shock from the IMU: the body's acceleration as the simulator's excessive_shock judge measures it.

The judge (robot_agent/drivers/sim/truth.py, ``ShockMeter``) takes the ground
truth's 20 ms mean acceleration, as a magnitude in g. On the robot the IMU
reads the specific force f = a − g (body axes); with the estimated world up γ
(``tilt.up_in_body``) the body acceleration is a = f − g·γ. Its boxcar mean
over ``SHOCK_WINDOW_S`` is :attr:`ShockMeter.value`, and the largest of those
over the last ``PEAK_HOLD_S`` is :attr:`ShockMeter.peak`: telemetry at 50 Hz,
and a console that polls it at 10 Hz, then miss no peak. The attitude filter
lags a hard landing by a few degrees (a 5° error in γ reads 0.09 g), so this
is a reading for the operator, not a judge.
"""

from __future__ import annotations

import math
from collections import deque

from robot_agent.estimation.tilt import Vec3, up_in_body
from shared.units import G_MPS2

SHOCK_WINDOW_S = 0.020  # s, the judge's window (truth.SHOCK_WINDOW_S)
PEAK_HOLD_S = 0.5  # s, how long a peak stays in the reading


class ShockMeter:
    """20 ms mean body acceleration (g) and its peak over the last 0.5 s, one IMU frame at a time."""

    def __init__(self, imu_rate_hz: float) -> None:
        self._n = max(1, round(SHOCK_WINDOW_S * imu_rate_hz))  # frames in the mean (4 at 200 Hz)
        self._window: deque[Vec3] = deque(maxlen=self._n)  # a full window drops its oldest frame
        self._peaks: deque[tuple[float, float]] = deque()  # (t, value), values decreasing: a running max
        self.value = 0.0
        self.peak = 0.0

    def update(self, t_s: float, specific_force: Vec3, pitch: float, roll: float) -> float:
        """Fold in one frame (robot time t_s, f in m/s², the attitude in rad); returns the peak (g)."""
        return self.update_up(t_s, specific_force, up_in_body(pitch, roll))

    def update_up(self, t_s: float, specific_force: Vec3, up: Vec3) -> float:
        """:meth:`update` with the world up in body axes (``tilt.up_in_body``) computed already."""
        gx, gy, gz = up
        fx, fy, fz = specific_force
        window = self._window
        window.append((fx - G_MPS2 * gx, fy - G_MPS2 * gy, fz - G_MPS2 * gz))
        mx = my = mz = 0.0
        for ax, ay, az in window:  # a few frames: summed afresh, so no rounding builds up
            mx += ax
            my += ay
            mz += az
        self.value = math.sqrt(mx * mx + my * my + mz * mz) / (len(window) * G_MPS2)
        peaks = self._peaks
        while peaks and peaks[-1][1] <= self.value:
            peaks.pop()
        peaks.append((t_s, self.value))
        while peaks[0][0] < t_s - PEAK_HOLD_S:
            peaks.popleft()
        self.peak = peaks[0][1]
        return self.peak
