"""The estimation filters as filterpy formulates them: the reference model.

robot_agent/estimation writes its two Kalman filters out in floats (no
filterpy, no numpy, no scipy on the agent's start path). These are the same
filters built the textbook way on filterpy's KalmanFilter and
Q_discrete_white_noise, with numpy matrices, one frame at a time, each with
its own dt. tests/test_estimation_reference.py runs both on recorded sensor
streams and holds them equal. Slow (tens of µs per frame) and only for tests.

* ReferenceOdometry: TrackOdometry's x = [s, v] filter. F = [[1, dt], [0, 1]],
  Q = Q_discrete_white_noise(2, dt, σ²), H = [1 0], R = resolution²/24,
  P0 = diag(resolution², 0.1²); filterpy's predict() and update() every frame.
  (The yaw rate is a windowed difference, no filter: not modelled here.)
* ReferenceAttitude: KalmanAttitude's x = [θp, θR, bx, by, bz] filter. Every
  frame filterpy's predict(u, B, F) with that frame's Fₖ = I + Eₖ (the bias
  columns at the current estimate), Bₖ = dt·[I; 0], u = the raw gyro's tilt
  rates and no Q, so P becomes Π Fₖ P Π Fₖᵀ over the window by matrix
  products (the float code uses I + Σ Eₖ: the same matrix, as its docstring
  argues); at the window's end Q(Σ dt) is added and filterpy's update(z, R)
  runs with z = H x + the window's trust-weighted innovation and the same
  Huber-like gate. The measurement model (tilt from the specific force, the
  trust weight) is the shared helpers of robot_agent.estimation.tilt: the
  reference checks the Kalman arithmetic, not those.
"""

from __future__ import annotations

import math

import numpy as np
from filterpy.common import Q_discrete_white_noise
from filterpy.kalman import KalmanFilter

from shared.messages import SensorFrame
from shared.profiles import Imu
from shared.units import G_MPS2

from robot_agent.estimation.attitude_kf import (
    DEFAULT_ACCEL_SIGMA_RAD,
    DEFAULT_ACCEL_TOLERANCE_MPS2,
    DEFAULT_CORRECT_EVERY,
    DEFAULT_GATE_SIGMA,
    DEFAULT_MODEL_NOISE_RADPS,
    MIN_INITIAL_TILT_SIGMA_RAD,
)
from robot_agent.estimation.odometry import DEFAULT_ACCEL_SIGMA_MPS2, INITIAL_SPEED_SIGMA_MPS
from robot_agent.estimation.tilt import accel_trust, is_finite3, tilt_from_specific_force, tilt_rates, up_in_body


class ReferenceOdometry:
    """TrackOdometry's distance/speed filter on filterpy (module docstring). ``nominal_dt_s``
    replaces every frame period by a constant (to show that the stamps' jitter matters)."""

    def __init__(self, tread_m: float, track_resolution_m: float, *,
                 accel_sigma_mps2: float = DEFAULT_ACCEL_SIGMA_MPS2, max_dt_s: float = 0.1,
                 nominal_dt_s: float | None = None) -> None:
        kf = KalmanFilter(dim_x=2, dim_z=1)
        kf.H = np.array([[1.0, 0.0]])
        kf.R = np.array([[track_resolution_m**2 / 24.0]])
        kf.P = np.diag([track_resolution_m**2, INITIAL_SPEED_SIGMA_MPS**2])
        self.kf = kf
        self.accel_var = accel_sigma_mps2**2
        self.max_dt_s = max_dt_s
        self.nominal_dt_s = nominal_dt_s
        self.origin: tuple[float, float] | None = None
        self.last_stamp_s: float | None = None

    def update(self, t_s: float, left_m: float, right_m: float) -> None:
        if not (math.isfinite(t_s) and math.isfinite(left_m) and math.isfinite(right_m)):
            return
        if self.origin is None:
            self.origin, self.last_stamp_s = (left_m, right_m), t_s
            return
        dt = t_s - self.last_stamp_s
        if dt <= 0.0:
            return
        self.last_stamp_s = t_s
        dt = self.nominal_dt_s if self.nominal_dt_s is not None else min(dt, self.max_dt_s)
        kf = self.kf
        kf.F = np.array([[1.0, dt], [0.0, 1.0]])
        kf.Q = Q_discrete_white_noise(dim=2, dt=dt, var=self.accel_var)
        kf.predict()
        kf.update(0.5 * ((left_m - self.origin[0]) + (right_m - self.origin[1])))

    def state(self) -> np.ndarray:
        return self.kf.x[:, 0].copy()

    def covariance(self) -> np.ndarray:
        return self.kf.P.copy()


class ReferenceAttitude:
    """KalmanAttitude on filterpy (module docstring). ``update`` returns True when this frame
    closed a window (P propagated, and updated if a tilt was usable): the moments at which
    KalmanAttitude.covariance() is defined. Counts what was exercised: ``updates``,
    ``gated`` (R inflated by the gate), ``windows_without_update`` (no usable tilt: free fall)."""

    def __init__(self, imu: Imu, *, accel_sigma_rad: float = DEFAULT_ACCEL_SIGMA_RAD,
                 accel_tolerance_mps2: float = DEFAULT_ACCEL_TOLERANCE_MPS2,
                 gate_sigma: float = DEFAULT_GATE_SIGMA, model_noise_radps: float = DEFAULT_MODEL_NOISE_RADPS,
                 correct_every: int = DEFAULT_CORRECT_EVERY, gravity_mps2: float = G_MPS2,
                 max_dt_s: float = 0.1, nominal_dt_s: float | None = None) -> None:
        kf = KalmanFilter(dim_x=5, dim_z=2, dim_u=2)
        kf.H = np.hstack([np.eye(2), np.zeros((2, 3))])
        tilt_white = imu.accel_noise_density * math.sqrt(imu.rate) / gravity_mps2
        p0 = max(tilt_white, MIN_INITIAL_TILT_SIGMA_RAD) ** 2
        kf.P = np.diag([p0, p0] + [max(imu.gyro_bias, 1e-6) ** 2] * 3)
        self.kf = kf
        self.q_rate = np.diag([imu.gyro_noise_density**2 + model_noise_radps**2] * 2 + [imu.gyro_bias_walk**2] * 3)
        self.accel_sigma_rad, self.accel_tolerance_mps2 = accel_sigma_rad, accel_tolerance_mps2
        self.gate_sigma, self.correct_every = gate_sigma, max(1, int(correct_every))
        self.gravity_mps2, self.max_dt_s, self.nominal_dt_s = gravity_mps2, max_dt_s, nominal_dt_s
        self.last_stamp_s: float | None = None
        self.window_dt, self.frames = 0.0, 0
        self.sum_w, self.sum_we = 0.0, np.zeros(2)
        self.samples = 0
        self.updates = self.gated = self.windows_without_update = 0

    def update(self, frame: SensorFrame) -> bool:
        accel, gyro, t = frame.accel_mps2, frame.gyro_radps, frame.stamp_s
        if not (is_finite3(accel) and is_finite3(gyro) and math.isfinite(t)):
            return False
        kf = self.kf
        if self.last_stamp_s is None:
            tilt = tilt_from_specific_force(accel)
            if tilt is None:
                return False
            kf.x[0, 0], kf.x[1, 0] = tilt
            self.last_stamp_s = t
            return False
        dt = t - self.last_stamp_s
        if dt <= 0.0:
            return False
        self.last_stamp_s = t
        dt = self.nominal_dt_s if self.nominal_dt_s is not None else min(dt, self.max_dt_s)
        self._predict(gyro, dt)
        return self._correct(accel)

    def _predict(self, gyro, dt: float) -> None:
        kf = self.kf
        up = gx, gy, gz = up_in_body(kf.x[0, 0], kf.x[1, 0])
        cos_p, cos_r = math.sqrt(max(1e-12, 1.0 - gx * gx)), math.sqrt(max(1e-12, 1.0 - gy * gy))
        F = np.eye(5)
        # −dt ∂(θ̇p, θ̇R)/∂b of tilt.tilt_rates with ω − b
        F[0, 3], F[0, 4] = gz * dt / cos_p, -gy * dt / cos_p
        F[1, 2], F[1, 4] = -gz * dt / cos_r, gx * dt / cos_r
        B = np.vstack([dt * np.eye(2), np.zeros((3, 2))])
        kf.predict(u=np.array([[v] for v in tilt_rates(gyro, up)]), B=B, F=F, Q=np.zeros((5, 5)))
        self.window_dt += dt
        self.frames += 1

    def _close_window(self) -> None:
        self.kf.P = self.kf.P + self.q_rate * self.window_dt
        self.window_dt, self.frames = 0.0, 0

    def _correct(self, accel) -> bool:
        kf = self.kf
        tilt = tilt_from_specific_force(accel)
        if tilt is not None:
            w = accel_trust(accel, self.gravity_mps2, self.accel_tolerance_mps2)
            self.sum_w += w
            self.sum_we += w * (np.array(tilt) - kf.x[:2, 0])
            self.samples += 1
        if not (self.samples >= self.correct_every and self.sum_w > 0.0):
            if self.frames >= self.correct_every:
                self._close_window()
                self.windows_without_update += 1
                return True
            return False
        self._close_window()
        e = self.sum_we / self.sum_w
        var = self.accel_sigma_rad**2 / self.sum_w
        self.sum_w, self.sum_we, self.samples = 0.0, np.zeros(2), 0
        d2 = max(e[0] ** 2 / (kf.P[0, 0] + var), e[1] ** 2 / (kf.P[1, 1] + var))
        if d2 > self.gate_sigma**2:
            var *= d2 / self.gate_sigma**2
            self.gated += 1
        kf.update((kf.x[:2, 0] + e).reshape(2, 1), R=var * np.eye(2))
        self.updates += 1
        return True

    def state(self) -> np.ndarray:
        return self.kf.x[:, 0].copy()

    def covariance(self) -> np.ndarray:
        return self.kf.P.copy()
