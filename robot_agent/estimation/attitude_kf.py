"""Pitch and roll with a Kalman filter that also learns the gyro bias.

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
a small model noise for what the gyro model leaves out (random walks, so
Q = diag(q_angle, q_angle, q_bias, q_bias, q_bias)·dt exactly).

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
update per frame (within 0.2°; the gate sees the fused innovation).

Arithmetic: plain floats, every frame's own dt, no numpy or filterpy (a
5-state filter is a few dozen multiplications; numpy's per-call cost on 5x5
arrays was most of the time, and importing filterpy costs seconds of CPU for
scipy). P is kept as its 15 upper-triangle entries. The window's propagation
P⁺ = F_w P F_wᵀ + Q_w is written out for F_w's four off-diagonal entries
(_propagate_covariance); the update is filterpy's KalmanFilter.update with
S = H P Hᵀ + R (2x2, inverted in closed form), K = P Hᵀ S⁻¹, x⁺ = x + K e and
P⁺ = P − K H P (equal to filterpy's Joseph form for this optimal K; kept
symmetric by computing the upper triangle only). tests/estimation_reference.py
is the same filter built on filterpy's KalmanFilter; the tests hold the two
equal to 1e-9 on recorded missions with exact and jittered stamps.
"""

from __future__ import annotations

import math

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


class KalmanAttitude:
    """Gravity-referenced pitch and roll (rad) and gyro bias (rad/s) from a
    Kalman filter; see the module docstring for the model.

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
        # The first sample's tilt is as good as a settled estimate (its bias no
        # filter can see), so start at the accelerometer's white noise: a larger
        # P0 would let the first second of driving (belts accelerating at
        # 0.5 m/s² = 3° of false tilt) pull the estimate.
        tilt_white = self.imu.accel_noise_density * math.sqrt(self.imu.rate) / self.gravity_mps2
        p0 = max(tilt_white, MIN_INITIAL_TILT_SIGMA_RAD) ** 2
        b0 = max(self.imu.gyro_bias, 1e-6) ** 2
        # P's upper triangle, row by row: p00 p01 p02 p03 p04 p11 p12 p13 p14 p22 p23 p24 p33 p34 p44
        self._P: tuple[float, ...] = (p0, 0.0, 0.0, 0.0, 0.0, p0, 0.0, 0.0, 0.0, b0, 0.0, 0.0, b0, 0.0, b0)
        # Q per second of prediction (rad²/s, (rad/s)²/s): the window's Q is this times its length
        self._angle_var_rate = self.imu.gyro_noise_density**2 + self.model_noise_radps**2
        self._bias_var_rate = self.imu.gyro_bias_walk**2
        self.last_stamp_s: float | None = None
        # the state x = [θp, θR, bx, by, bz]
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

    def state(self) -> tuple[float, float, float, float, float]:
        """x = (θp, θR, bx, by, bz) now (rad, rad/s)."""
        return self._pitch, self._roll, self._bx, self._by, self._bz

    def covariance(self) -> tuple[tuple[float, ...], ...]:
        """P (5x5, rows of floats) as of the last window's end: propagated and, if the window
        had a usable tilt, updated (rad², rad²/s, (rad/s)²)."""
        p00, p01, p02, p03, p04, p11, p12, p13, p14, p22, p23, p24, p33, p34, p44 = self._P
        return (
            (p00, p01, p02, p03, p04),
            (p01, p11, p12, p13, p14),
            (p02, p12, p22, p23, p24),
            (p03, p13, p23, p33, p34),
            (p04, p14, p24, p34, p44),
        )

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
        """P⁺ = F_w P F_wᵀ + Q_w over the window so far (module docstring), then a new window.

        F_w = I + E with E's entries e03, e04 (row 0) and e12, e14 (row 1), so
        (F P)_0j = P_0j + e03 P_3j + e04 P_4j, (F P)_1j = P_1j + e12 P_2j + e14 P_4j,
        the bias rows unchanged; then (F P Fᵀ)_i0 = (F P)_i0 + e03 (F P)_i3 + e04 (F P)_i4
        and likewise for column 1 (numpy's order of operations for F P Fᵀ)."""
        e03, e04, e12, e14 = self._e03, self._e04, self._e12, self._e14
        qa = self._angle_var_rate * self._window_dt
        qb = self._bias_var_rate * self._window_dt
        p00, p01, p02, p03, p04, p11, p12, p13, p14, p22, p23, p24, p33, p34, p44 = self._P
        # rows 0 and 1 of F P
        a00 = p00 + e03 * p03 + e04 * p04
        a01 = p01 + e03 * p13 + e04 * p14
        a02 = p02 + e03 * p23 + e04 * p24
        a03 = p03 + e03 * p33 + e04 * p34
        a04 = p04 + e03 * p34 + e04 * p44
        a11 = p11 + e12 * p12 + e14 * p14
        a12 = p12 + e12 * p22 + e14 * p24
        a13 = p13 + e12 * p23 + e14 * p34
        a14 = p14 + e12 * p24 + e14 * p44
        self._P = (
            a00 + e03 * a03 + e04 * a04 + qa, a01 + e12 * a02 + e14 * a04, a02, a03, a04,
            a11 + e12 * a12 + e14 * a14 + qa, a12, a13, a14,
            p22 + qb, p23, p24,
            p33 + qb, p34,
            p44 + qb,
        )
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
        e0, e1 = self._sum_we0 / self._sum_w, self._sum_we1 / self._sum_w
        var = self.accel_sigma_rad**2 / self._sum_w
        self._sum_w = self._sum_we0 = self._sum_we1 = 0.0
        self._n = 0
        P = self._P
        # Robust step: the squared innovation, normalised per axis by its
        # predicted variance P_ii + R, beyond gate² inflates R in proportion.
        d2 = max(e0 * e0 / (P[0] + var), e1 * e1 / (P[5] + var))
        gate2 = self.gate_sigma**2
        if d2 > gate2:
            var *= d2 / gate2
        self._update(e0, e1, var)

    def _update(self, e0: float, e1: float, var: float) -> None:
        """The measurement update for innovation (e0, e1) = z − H x (rad) with R = var·I (rad²)."""
        p00, p01, p02, p03, p04, p11, p12, p13, p14, p22, p23, p24, p33, p34, p44 = self._P
        # S = H P Hᵀ + R and its inverse (2x2, det > 0 since R > 0)
        s00, s11 = p00 + var, p11 + var
        det = s00 * s11 - p01 * p01
        i00, i01, i11 = s11 / det, -p01 / det, s00 / det
        # K = P Hᵀ S⁻¹: row i is (P_i0, P_i1) S⁻¹
        k00, k01 = p00 * i00 + p01 * i01, p00 * i01 + p01 * i11
        k10, k11 = p01 * i00 + p11 * i01, p01 * i01 + p11 * i11
        k20, k21 = p02 * i00 + p12 * i01, p02 * i01 + p12 * i11
        k30, k31 = p03 * i00 + p13 * i01, p03 * i01 + p13 * i11
        k40, k41 = p04 * i00 + p14 * i01, p04 * i01 + p14 * i11
        self._pitch += k00 * e0 + k01 * e1
        self._roll += k10 * e0 + k11 * e1
        self._bx += k20 * e0 + k21 * e1
        self._by += k30 * e0 + k31 * e1
        self._bz += k40 * e0 + k41 * e1
        # P⁺ = P − K H P: (K H P)_ij = K_i0 P_0j + K_i1 P_1j
        self._P = (
            p00 - (k00 * p00 + k01 * p01), p01 - (k00 * p01 + k01 * p11), p02 - (k00 * p02 + k01 * p12),
            p03 - (k00 * p03 + k01 * p13), p04 - (k00 * p04 + k01 * p14),
            p11 - (k10 * p01 + k11 * p11), p12 - (k10 * p02 + k11 * p12), p13 - (k10 * p03 + k11 * p13),
            p14 - (k10 * p04 + k11 * p14),
            p22 - (k20 * p02 + k21 * p12), p23 - (k20 * p03 + k21 * p13), p24 - (k20 * p04 + k21 * p14),
            p33 - (k30 * p03 + k31 * p13), p34 - (k30 * p04 + k31 * p14),
            p44 - (k40 * p04 + k41 * p14),
        )
