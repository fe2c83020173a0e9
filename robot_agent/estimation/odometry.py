"""Track odometry: travelled distance and speed along body x, and yaw rate.

Distance/speed: a filterpy KalmanFilter with state x = [s, v] (m, m/s), a
constant-speed model with white acceleration of ``accel_sigma_mps2``
(Q_discrete_white_noise), measured by z = s_belt, the mean of the two belts'
accumulated travel since the first frame (m). R is the encoders' quantisation
variance (resolution²/12 per belt, halved by the mean). So s follows the belt
counters closely and v is a smoothed belt speed.

Steady state: F, Q, H, R depend only on the frame period, so P and the gain
K converge within a second. Once filterpy's P stops changing (relative change
below STEADY_TOLERANCE) the update is done as the same two scalar lines,
x = F x + K (z − H F x), with K frozen (the steady-state Kalman filter, ~1 µs
instead of filterpy's ~35 µs); a frame period other than the one it
converged for (a dropout, jitter) goes back to filterpy with the frozen P.

Yaw rate: the belt difference over a short window, (Δright − Δleft) / (tread·Δt)
in rad/s (+ = turning left), the skid-steer kinematics with no slip.

What it cannot know: belt slip. The encoders count belt travel, not ground
travel; on stairs the belts slip (the profile's encoders.track_slip, a few %)
and skid-steering slips sideways, so s overstates the distance really
travelled (by the slip fraction) and the yaw rate is that of the belts, not
the body. Nothing here observes the ground; use the attitude (pitch events at
step edges) for anything that must not drift.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np
from filterpy.common import Q_discrete_white_noise
from filterpy.kalman import KalmanFilter

DEFAULT_ACCEL_SIGMA_MPS2 = 0.2  # how fast the belt speed may change, 1σ
STEADY_TOLERANCE = 1e-9  # relative change of P per frame below which K is frozen
DEFAULT_YAW_WINDOW = 20  # frames over which the belt difference is differenced (0.1 s at 200 Hz)


DT_TOLERANCE_S = 1e-6  # a frame period within this of the last one reuses F and Q


class TrackOdometry:
    """Belt-travel distance (m), speed (m/s) and yaw rate (rad/s) from the
    accumulated left/right belt travel counters.

    ``update(t_s, left_m, right_m)`` returns (distance, speed, yaw_rate);
    non-finite input or a stamp that does not advance is ignored (the last
    values are returned). The first frame only sets the origin."""

    def __init__(
        self,
        tread_m: float,
        track_resolution_m: float,
        *,
        accel_sigma_mps2: float = DEFAULT_ACCEL_SIGMA_MPS2,
        yaw_window: int = DEFAULT_YAW_WINDOW,
        max_dt_s: float = 0.1,
    ) -> None:
        self.tread_m = tread_m
        self.track_resolution_m = track_resolution_m
        self.accel_sigma_mps2 = accel_sigma_mps2
        self.yaw_window = yaw_window
        self.max_dt_s = max_dt_s
        self.reset()

    def reset(self) -> None:
        kf = KalmanFilter(dim_x=2, dim_z=1)
        kf.H = np.array([[1.0, 0.0]])
        kf.R = np.array([[self.track_resolution_m**2 / 24.0]])  # mean of two quantised belts
        kf.P = np.diag([self.track_resolution_m**2, 0.1**2])
        kf.inv = np.reciprocal  # S is 1x1: numpy's general inverse costs more than the rest
        self.kf = kf
        self._dt: float | None = None
        self._steady_gain: tuple[float, float] | None = None  # K once P has converged for _dt
        self._s, self._v = 0.0, 0.0  # the state as floats (kf.x is kept equal on the filterpy path)
        self.origin: tuple[float, float] | None = None
        self.last_stamp_s: float | None = None
        self.yaw_rate_radps = 0.0
        # (t, right − left) pairs for the windowed yaw-rate difference
        self._diff_history: deque[tuple[float, float]] = deque(maxlen=self.yaw_window + 1)

    def distance_m(self) -> float:
        return self._s

    def speed_mps(self) -> float:
        return self._v

    def _set_dt(self, dt: float) -> None:
        self.kf.F = np.array([[1.0, dt], [0.0, 1.0]])
        self.kf.Q = Q_discrete_white_noise(dim=2, dt=dt, var=self.accel_sigma_mps2**2)
        self._dt = dt
        self._steady_gain = None

    def _filter(self, s_belt: float) -> None:
        """One predict + update of the constant-speed model against s_belt (m)."""
        if self._steady_gain is not None:
            k_s, k_v = self._steady_gain
            s = self._s + self._v * self._dt
            innovation = s_belt - s
            self._s, self._v = s + k_s * innovation, self._v + k_v * innovation
            return
        kf = self.kf
        kf.x[0, 0], kf.x[1, 0] = self._s, self._v
        p_before = kf.P.copy()
        kf.predict()
        kf.update(s_belt)
        self._s, self._v = float(kf.x[0, 0]), float(kf.x[1, 0])
        if np.all(np.abs(kf.P - p_before) <= STEADY_TOLERANCE * np.abs(kf.P)):
            self._steady_gain = (float(kf.K[0, 0]), float(kf.K[1, 0]))

    def update(self, t_s: float, left_m: float, right_m: float) -> tuple[float, float, float]:
        if not (math.isfinite(t_s) and math.isfinite(left_m) and math.isfinite(right_m)):
            return self.distance_m(), self.speed_mps(), self.yaw_rate_radps
        if self.origin is None:
            self.origin = (left_m, right_m)
            self.last_stamp_s = t_s
            self._diff_history.append((t_s, right_m - left_m))
            return 0.0, 0.0, 0.0
        dt = t_s - self.last_stamp_s
        if dt <= 0.0:
            return self.distance_m(), self.speed_mps(), self.yaw_rate_radps
        self.last_stamp_s = t_s
        dt = min(dt, self.max_dt_s)
        # stamp jitter of float rounding must not rebuild F and Q every frame
        if self._dt is None or abs(dt - self._dt) > DT_TOLERANCE_S:
            self._set_dt(dt)
        s_belt = 0.5 * ((left_m - self.origin[0]) + (right_m - self.origin[1]))
        self._filter(s_belt)
        self._diff_history.append((t_s, right_m - left_m))
        t0, d0 = self._diff_history[0]
        if t_s > t0:
            self.yaw_rate_radps = (right_m - left_m - d0) / (self.tread_m * (t_s - t0))
        return self.distance_m(), self.speed_mps(), self.yaw_rate_radps
