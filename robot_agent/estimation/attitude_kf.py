"""Pitch and roll with a filterpy Kalman filter that also learns the gyro bias.

State x = [θp, θR, bx, by, bz]: pitch and roll (rad, as in tilt.py) and the
gyro bias in body axes (rad/s). Units of P, Q follow (rad², (rad/s)²).

Predict (every frame, dt from the stamps): the tilt kinematics of tilt.py
with the bias-corrected rate ω − b,
    θ̇p = (γy (ωz − bz) − γz (ωy − by)) / cos θp
    θ̇R = (γz (ωx − bx) − γx (ωz − bz)) / cos θR,
written as x⁺ = F x + B u with u = the tilt rates of the raw gyro, B = dt·[I; 0]
and the bias columns of F evaluated at the current estimate (a linearisation
that drops terms of order rate·dt). bz enters only once the body is tilted
(a yaw rate turns pitch into roll on the slope), so it is learnt on the stairs.
Q: the gyro's white noise and bias random walk from the robot profile, plus
a small model noise for what the gyro model leaves out.

Update: z = the accelerometer's tilt (tilt_from_specific_force), H = [I 0].
R is the variance of what a climbing robot's accelerometer sees besides
gravity (body accelerations, vibration), ``accel_sigma_rad``², divided by
``accel_trust`` so impacts that change ‖f‖ are down-weighted; a measurement
whose innovation is beyond ``gate_sigma`` standard deviations is further
down-weighted (R scaled by d²/gate², a Huber-like robust update that never
rejects outright, so the filter cannot lock itself out).

Rate: the state is predicted every frame; the covariance and the update run
once per window of ``correct_every`` frames (default 4: 50 Hz at 200 Hz).
The window's transition is exact: each frame's F = I + Eₖ has Eₖ only in the
attitude rows and bias columns, so Eⱼ Eₖ = 0 and Π Fₖ = I + Σ Eₖ; its noise
is Σ Q = Q(Σ dt), leaving out only the terms Eₖ Q Eₖᵀ, of order (rate·dt)²
smaller. The update uses the information-weighted mean of the window's
innovations, e = Σ wᵢ (zᵢ − x̂ᵢ) / Σ wᵢ against the prediction x̂ᵢ at each
sample (so a fast pitch does not make the window lag) and variance σ²/Σ wᵢ
(wᵢ = accel_trust). For a gain this small that is nearly the filter with one
update per frame (within 0.2°; the gate sees the fused innovation) at a
quarter of filterpy's update cost; the state between updates lives in plain
floats, since numpy's per-call cost on a 5-vector is most of a predict.
"""

from __future__ import annotations

import math

import numpy as np
from filterpy.kalman import KalmanFilter

from shared.messages import SensorFrame
from shared.profiles import Imu
from shared.units import G_MPS2

from robot_agent.estimation.tilt import (
    Vec3,
    accel_trust,
    is_finite3,
    tilt_from_specific_force,
    tilt_rates,
    up_in_body,
)

DEFAULT_ACCEL_SIGMA_RAD = 0.03  # ≈ 0.3 m/s² of body acceleration across gravity
DEFAULT_ACCEL_TOLERANCE_MPS2 = 0.5  # |‖f‖ − g| at which R is doubled
DEFAULT_GATE_SIGMA = 3.0
DEFAULT_CORRECT_EVERY = 4  # frames per accelerometer update
MIN_INITIAL_TILT_SIGMA_RAD = 1e-3  # a noiseless profile still starts with some doubt
DEFAULT_MODEL_NOISE_RADPS = 0.002  # rad/√s of attitude random walk beyond the gyro's noise


def inv2(S: np.ndarray) -> np.ndarray:
    """Inverse of a 2x2 matrix (the innovation covariance, never singular: R > 0)."""
    a, b, c, d = S[0, 0], S[0, 1], S[1, 0], S[1, 1]
    det = a * d - b * c
    return np.array([[d / det, -b / det], [-c / det, a / det]])


class KalmanAttitude:
    """Gravity-referenced pitch and roll (rad) and gyro bias (rad/s) from a
    filterpy KalmanFilter; see the module docstring for the model.

    The first usable frame sets the tilt from its accelerometer, with the
    variance of one sample's white noise; the bias starts at zero with the
    profile's 1σ. Non-finite IMU samples and stamps
    that do not advance are ignored (the previous attitude is returned)."""

    def __init__(
        self,
        imu: Imu,
        *,
        accel_sigma_rad: float = DEFAULT_ACCEL_SIGMA_RAD,
        accel_tolerance_mps2: float = DEFAULT_ACCEL_TOLERANCE_MPS2,
        gate_sigma: float = DEFAULT_GATE_SIGMA,
        model_noise_radps: float = DEFAULT_MODEL_NOISE_RADPS,
        correct_every: int = DEFAULT_CORRECT_EVERY,
        gravity_mps2: float = G_MPS2,
        max_dt_s: float = 0.1,
    ) -> None:
        self.imu = imu
        self.accel_sigma_rad = accel_sigma_rad
        self.accel_tolerance_mps2 = accel_tolerance_mps2
        self.gate_sigma = gate_sigma
        self.model_noise_radps = model_noise_radps
        self.correct_every = max(1, int(correct_every))
        self.gravity_mps2 = gravity_mps2
        self.max_dt_s = max_dt_s
        self.reset()

    def reset(self) -> None:
        kf = KalmanFilter(dim_x=5, dim_z=2, dim_u=2)
        kf.H = np.hstack([np.eye(2), np.zeros((2, 3))])
        # The first sample's tilt is as good as a settled estimate (its bias no
        # filter can see), so start at the accelerometer's white noise: a larger
        # P0 would let the first second of driving (belts accelerating at
        # 0.5 m/s² = 3° of false tilt) pull the estimate.
        tilt_white = self.imu.accel_noise_density * math.sqrt(self.imu.rate) / self.gravity_mps2
        p0 = max(tilt_white, MIN_INITIAL_TILT_SIGMA_RAD) ** 2
        kf.P = np.diag([p0, p0] + [max(self.imu.gyro_bias, 1e-6) ** 2] * 3)
        kf.inv = inv2  # numpy's general inverse costs more than the rest of the update
        kf.F, kf.Q = np.eye(5), np.zeros((5, 5))  # set per window by _propagate_covariance
        self.kf = kf
        # Q per second of prediction (rad²/s, (rad/s)²/s): the window's Q is this times its length
        self._angle_var_rate = self.imu.gyro_noise_density**2 + self.model_noise_radps**2
        self._bias_var_rate = self.imu.gyro_bias_walk**2
        self._z = np.zeros((2, 1))
        self._R = np.eye(2)
        self.last_stamp_s: float | None = None
        # the state x = [θp, θR, bx, by, bz] as floats; kf.x holds it at each update
        self._pitch = self._roll = self._bx = self._by = self._bz = 0.0
        # this window: Σ Eₖ (F entries [0,3], [0,4], [1,2], [1,4]), Σ dt, frames
        self._e03 = self._e04 = self._e12 = self._e14 = self._window_dt = 0.0
        self._frames = 0
        # innovation window: Σw, Σw·e_pitch, Σw·e_roll, samples
        self._sum_w = self._sum_we0 = self._sum_we1 = 0.0
        self._n = 0

    @property
    def initialised(self) -> bool:
        return self.last_stamp_s is not None

    def attitude(self) -> tuple[float, float]:
        """Current (pitch, roll), rad."""
        return self._pitch, self._roll

    def set_level(self) -> None:
        """The robot is known to be level now (Estimator.calibrate_level)."""
        self._pitch = self._roll = 0.0

    def gyro_bias(self) -> Vec3:
        """Estimated gyro bias (rad/s, body axes)."""
        return self._bx, self._by, self._bz

    def update(self, frame: SensorFrame) -> tuple[float, float]:
        """Fold in one frame; return (pitch, roll) in rad."""
        accel, gyro, t = frame.accel_mps2, frame.gyro_radps, frame.stamp_s
        if not (is_finite3(accel) and is_finite3(gyro) and math.isfinite(t)):
            return self.attitude()
        if self.last_stamp_s is None:
            tilt = tilt_from_specific_force(accel)
            if tilt is None:
                return self.attitude()
            self._pitch, self._roll = tilt
            self.last_stamp_s = t
            return tilt
        dt = t - self.last_stamp_s
        if dt <= 0.0:
            return self.attitude()
        self.last_stamp_s = t
        self._predict(gyro, min(dt, self.max_dt_s))
        self._correct(accel)
        return self._pitch, self._roll

    def _predict(self, gyro: Vec3, dt: float) -> None:
        """x⁺ = F x + B u for one frame; F's entries join the window's Σ Eₖ."""
        gx, gy, gz = up = up_in_body(self._pitch, self._roll)
        cos_p = math.sqrt(max(1e-12, 1.0 - gx * gx))
        cos_r = math.sqrt(max(1e-12, 1.0 - gy * gy))
        f03, f04 = gz * dt / cos_p, -gy * dt / cos_p
        f12, f14 = -gz * dt / cos_r, gx * dt / cos_r
        rate_p, rate_r = tilt_rates(gyro, up)
        self._pitch += f03 * self._by + f04 * self._bz + dt * rate_p
        self._roll += f12 * self._bx + f14 * self._bz + dt * rate_r
        self._e03 += f03
        self._e04 += f04
        self._e12 += f12
        self._e14 += f14
        self._window_dt += dt
        self._frames += 1

    def _propagate_covariance(self) -> None:
        """P⁺ = F_w P F_wᵀ + Q_w over the window so far (module docstring), then a new window."""
        kf = self.kf
        F, Q = kf.F, kf.Q  # kf's own arrays, rewritten in place (the off-model entries stay 0)
        F[0, 3], F[0, 4], F[1, 2], F[1, 4] = self._e03, self._e04, self._e12, self._e14
        Q[0, 0] = Q[1, 1] = self._angle_var_rate * self._window_dt
        Q[2, 2] = Q[3, 3] = Q[4, 4] = self._bias_var_rate * self._window_dt
        kf.P = np.dot(np.dot(F, kf.P), F.T) + Q
        self._e03 = self._e04 = self._e12 = self._e14 = self._window_dt = 0.0
        self._frames = 0

    def _correct(self, accel: Vec3) -> None:
        tilt = tilt_from_specific_force(accel)
        if tilt is not None:
            w = accel_trust(accel, self.gravity_mps2, self.accel_tolerance_mps2)
            self._sum_w += w
            self._sum_we0 += w * (tilt[0] - self._pitch)
            self._sum_we1 += w * (tilt[1] - self._roll)
            self._n += 1
        due = self._n >= self.correct_every and self._sum_w > 0.0
        if not due:
            if self._frames >= self.correct_every:  # no usable tilt (free fall): P still grows
                self._propagate_covariance()
            return
        self._propagate_covariance()
        kf = self.kf
        e0, e1 = self._sum_we0 / self._sum_w, self._sum_we1 / self._sum_w
        var = self.accel_sigma_rad**2 / self._sum_w
        self._sum_w = self._sum_we0 = self._sum_we1 = 0.0
        self._n = 0
        # Robust step: the squared innovation, normalised per axis by its
        # predicted variance P_ii + R, beyond gate² inflates R in proportion.
        P = kf.P
        d2 = max(e0 * e0 / (P[0, 0] + var), e1 * e1 / (P[1, 1] + var))
        gate2 = self.gate_sigma**2
        if d2 > gate2:
            var *= d2 / gate2
        x = kf.x
        x[0, 0], x[1, 0], x[2, 0], x[3, 0], x[4, 0] = self._pitch, self._roll, self._bx, self._by, self._bz
        self._z[0, 0], self._z[1, 0] = self._pitch + e0, self._roll + e1
        R = self._R
        R[0, 0] = R[1, 1] = var
        kf.update(self._z, R=R)
        self._pitch, self._roll, self._bx, self._by, self._bz = (float(v) for v in kf.x[:, 0])
