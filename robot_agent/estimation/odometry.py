"""Track odometry: travelled distance and speed along body x, and yaw rate.

Distance/speed: a Kalman filter with state x = [s, v] (m, m/s): constant
speed, F = [[1, dt], [0, 1]], driven by a white acceleration of
``accel_sigma_mps2`` (σ) held constant over each frame; measured by
z = s_belt, the mean of the two belts' accumulated travel since the first
frame (m), so H = [1 0]. R is the encoders' quantisation variance
(resolution²/12 per belt, halved by the mean). So s follows the belt counters
closely and v is a smoothed belt speed.

It is filterpy's KalmanFilter with Q = Q_discrete_white_noise(dim=2, dt,
var=σ²), written out in floats for this 2-state, 1-measurement case, with
each frame's own dt from its stamps (a clock's jitter costs nothing: there is
no cached F, Q or gain to rebuild). tests/estimation_reference.py is that
filterpy formulation; the tests hold the two equal to 1e-9 on recorded
missions with exact and jittered stamps. With P = [[a, b], [b, c]]:

    predict  s⁻ = s + v dt,  v⁻ = v
             P⁻ = F P Fᵀ + Q,  Q = σ² G Gᵀ,  G = [dt²/2, dt]ᵀ
                a⁻ = a + 2 b dt + c dt² + σ² dt⁴/4
                b⁻ = b + c dt + σ² dt³/2,   c⁻ = c + σ² dt²
    update   S = a⁻ + R,  K = [a⁻, b⁻]ᵀ / S,  x⁺ = x⁻ + K (z − s⁻)
             P⁺ = (I − K H) P⁻ (I − K H)ᵀ + K R Kᵀ  (filterpy's Joseph form), which
             for this K is  a⁺ = a⁻ R/S,  b⁺ = b⁻ R/S,  c⁺ = c⁻ − b⁻²/S.

Q is exact for that noise model (the acceleration constant over a frame,
independent between frames: Bar-Shalom's discrete white noise acceleration,
what Q_discrete_white_noise builds), not the continuous-time one.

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

DEFAULT_ACCEL_SIGMA_MPS2 = 0.2  # how fast the belt speed may change, 1σ
DEFAULT_YAW_WINDOW = 20  # frames over which the belt difference is differenced (0.1 s at 200 Hz)
INITIAL_SPEED_SIGMA_MPS = 0.1  # P0 of the speed: the first frame says nothing about it


class TrackOdometry:
    """Belt-travel distance (m), speed (m/s) and yaw rate (rad/s) from the
    accumulated left/right belt travel counters.

    ``update(t_s, left_m, right_m)`` returns (distance, speed, yaw_rate);
    non-finite input or a stamp that does not advance is ignored (the last
    values are returned). The first frame only sets the origin. The frame
    period is the stamps' difference, capped at ``max_dt_s``."""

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
        self._r = self.track_resolution_m**2 / 24.0  # R (m²): the mean of two quantised belts
        self._q = self.accel_sigma_mps2**2  # σ² (m²/s⁴) of Q
        self._s, self._v = 0.0, 0.0  # x = [s, v] (m, m/s)
        # P = [[a, b], [b, c]] (m², m²/s, m²/s²)
        self._a, self._b, self._c = self.track_resolution_m**2, 0.0, INITIAL_SPEED_SIGMA_MPS**2
        self.origin: tuple[float, float] | None = None
        self.last_stamp_s: float | None = None
        self.yaw_rate_radps = 0.0
        # (t, right − left) pairs for the windowed yaw-rate difference
        self._diff_history: deque[tuple[float, float]] = deque(maxlen=self.yaw_window + 1)

    def distance_m(self) -> float:
        return self._s

    def speed_mps(self) -> float:
        return self._v

    def state(self) -> tuple[float, float]:
        """x = (s, v): belt distance since the first frame (m) and speed (m/s)."""
        return self._s, self._v

    def covariance(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """P of (s, v) after the last frame (m², m²/s; m²/s, m²/s²)."""
        return (self._a, self._b), (self._b, self._c)

    def _filter(self, s_belt: float, dt: float) -> None:
        """One predict + update of the constant-speed model against s_belt (m) after dt (s)."""
        q, r = self._q, self._r
        a, b, c = self._a, self._b, self._c
        dt2 = dt * dt
        # predict: x⁻ = F x, P⁻ = F P Fᵀ + Q (module docstring)
        s = self._s + self._v * dt
        cdt = c * dt
        a = a + 2.0 * b * dt + cdt * dt + 0.25 * q * dt2 * dt2
        b = b + cdt + 0.5 * q * dt2 * dt
        c = c + q * dt2
        # update against z = s_belt
        inv_s = 1.0 / (a + r)
        innovation = s_belt - s
        k_s, k_v = a * inv_s, b * inv_s
        self._s, self._v = s + k_s * innovation, self._v + k_v * innovation
        r_over_s = r * inv_s
        self._a, self._b, self._c = a * r_over_s, b * r_over_s, c - b * k_v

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
        s_belt = 0.5 * ((left_m - self.origin[0]) + (right_m - self.origin[1]))
        self._filter(s_belt, min(dt, self.max_dt_s))
        self._diff_history.append((t_s, right_m - left_m))
        t0, d0 = self._diff_history[0]
        if t_s > t0:
            self.yaw_rate_radps = (right_m - left_m - d0) / (self.tread_m * (t_s - t0))
        return self.distance_m(), self.speed_mps(), self.yaw_rate_radps
