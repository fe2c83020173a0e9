"""Madgwick's IMU (6-axis) gradient-descent attitude filter, as the paper uses.

S. O. H. Madgwick, A. J. L. Harrison, R. Vaidyanathan, "Estimation of IMU and
MARG orientation using a gradient descent algorithm", ICORR 2011 (the paper's
ref. [19]). Pure-Python scalar maths: for 4-vectors at 200 Hz it is several
times faster than numpy.

The quaternion q = (w, x, y, z) turns body vectors into world vectors
(world z up). Each step integrates the gyro, q̇ = ½ q ⊗ (0, ω), and walks
down the gradient of f(q) = γ(q) − f̂, the mismatch between the predicted up
direction γ and the measured, normalised specific force f̂:
q̇ −= β ∇f/‖∇f‖, ∇f = Jᵀ f (Madgwick's objective function and Jacobian
for the earth-frame direction d = world up).

β (rad/s, in quaternion-rate units) bounds how fast the accelerometer may
pull the attitude: the correction turns the body by at most 2β rad/s whatever
the accelerometer claims, so a 0.1 s step-edge impact can cost at most
0.2·β rad. It must exceed the gyro bias it has to cancel (Madgwick: β =
√(3/4)·ω̃ for a gyro error ω̃). DEFAULT_BETA = 0.04 (≈ 4.6 °/s of correction)
is 15x Kenaf's 1σ gyro bias of 0.3 °/s and still 5x the simulator's "harsh"
preset (3x); at 0.02 a 2σ harsh bias already outruns it (docs/estimation.md).
On top, β is scaled by
``accel_trust`` so impacts that change ‖f‖ are ignored almost entirely.
"""

from __future__ import annotations

import math

from shared.messages import SensorFrame
from shared.units import G_MPS2

from robot_agent.estimation.tilt import Vec3, accel_trust, is_finite3, tilt_from_specific_force

Quat = tuple[float, float, float, float]

DEFAULT_BETA = 0.04  # rad/s (quaternion-rate units), see the module docstring
DEFAULT_ACCEL_TOLERANCE_MPS2 = 0.5  # |‖f‖ − g| at which the correction is halved
IDENTITY: Quat = (1.0, 0.0, 0.0, 0.0)


def quat_from_tilt(pitch: float, roll: float) -> Quat:
    """Unit quaternion of a body with this tilt (rad) and zero yaw.

    ZYX Euler angles with yaw 0: rotation about y by −θp (nose up is negative
    about the left axis), then about x by φ = atan2(γy, γz)."""
    gx, gy = math.sin(pitch), math.sin(roll)
    gz = math.sqrt(max(0.0, 1.0 - gx * gx - gy * gy))
    half_phi = 0.5 * math.atan2(gy, gz)
    half_theta = -0.5 * pitch
    cp, sp = math.cos(half_phi), math.sin(half_phi)
    ct, st = math.cos(half_theta), math.sin(half_theta)
    return (cp * ct, sp * ct, cp * st, -sp * st)


def up_from_quat(q: Quat) -> Vec3:
    """World up in body axes: the third row of the rotation matrix of q."""
    w, x, y, z = q
    return (
        2.0 * (x * z - w * y),
        2.0 * (w * x + y * z),
        w * w - x * x - y * y + z * z,
    )


def tilt_from_quat(q: Quat) -> tuple[float, float]:
    """(pitch, roll) in rad of the attitude q (see tilt.py for their meaning)."""
    gx, gy, _ = up_from_quat(q)
    return math.asin(max(-1.0, min(1.0, gx))), math.asin(max(-1.0, min(1.0, gy)))


def madgwick_imu_step(q: Quat, gyro: Vec3, accel: Vec3, beta: float, dt: float) -> Quat:
    """One Madgwick IMU update: q (unit) after dt s of body rate gyro (rad/s),
    corrected towards the specific force accel (m/s², any norm) at gain beta
    (rad/s; 0 = gyro only). A zero accel skips the correction."""
    w, x, y, z = q
    gx, gy, gz = gyro
    # q̇ = ½ q ⊗ (0, ω)
    dw = 0.5 * (-x * gx - y * gy - z * gz)
    dx = 0.5 * (w * gx + y * gz - z * gy)
    dy = 0.5 * (w * gy - x * gz + z * gx)
    dz = 0.5 * (w * gz + x * gy - y * gx)
    ax, ay, az = accel
    norm_a = math.sqrt(ax * ax + ay * ay + az * az)
    if beta > 0.0 and norm_a > 0.0:
        ax, ay, az = ax / norm_a, ay / norm_a, az / norm_a
        # ∇f = Jᵀ f with f = γ(q) − â (rows of J: ∂γx/∂q, ∂γy/∂q, ∂γz/∂q)
        f1 = 2.0 * (x * z - w * y) - ax
        f2 = 2.0 * (w * x + y * z) - ay
        f3 = 1.0 - 2.0 * (x * x + y * y) - az
        s0 = -2.0 * y * f1 + 2.0 * x * f2
        s1 = 2.0 * z * f1 + 2.0 * w * f2 - 4.0 * x * f3
        s2 = -2.0 * w * f1 + 2.0 * z * f2 - 4.0 * y * f3
        s3 = 2.0 * x * f1 + 2.0 * y * f2
        norm_s = math.sqrt(s0 * s0 + s1 * s1 + s2 * s2 + s3 * s3)
        if norm_s > 0.0:
            k = beta / norm_s  # normalised gradient step: bounded correction rate
            dw -= k * s0
            dx -= k * s1
            dy -= k * s2
            dz -= k * s3
    w, x, y, z = w + dw * dt, x + dx * dt, y + dy * dt, z + dz * dt
    n = math.sqrt(w * w + x * x + y * y + z * z)
    return (w / n, x / n, y / n, z / n)


class MadgwickAttitude:
    """Gravity-referenced pitch and roll from Madgwick's IMU filter.

    State: the quaternion ``q`` and the stamp of the last frame. The first
    usable frame sets q from its accelerometer tilt (no slow convergence).
    Frames with a non-finite IMU sample or a stamp that does not advance are
    ignored; ``update`` then returns the previous attitude.
    """

    def __init__(
        self,
        *,
        beta: float = DEFAULT_BETA,
        accel_tolerance_mps2: float = DEFAULT_ACCEL_TOLERANCE_MPS2,
        gravity_mps2: float = G_MPS2,
        max_dt_s: float = 0.1,
    ) -> None:
        self.beta = beta
        self.accel_tolerance_mps2 = accel_tolerance_mps2
        self.gravity_mps2 = gravity_mps2
        self.max_dt_s = max_dt_s
        self.reset()

    def reset(self) -> None:
        self.q: Quat = IDENTITY
        self.last_stamp_s: float | None = None

    @property
    def initialised(self) -> bool:
        return self.last_stamp_s is not None

    def attitude(self) -> tuple[float, float]:
        """Current (pitch, roll), rad."""
        return tilt_from_quat(self.q)

    def set_level(self) -> None:
        """The robot is known to be level now (Estimator.calibrate_level)."""
        self.q = quat_from_tilt(0.0, 0.0)

    def gyro_bias(self) -> Vec3:
        """This filter does not estimate the gyro bias (rad/s): zero."""
        return (0.0, 0.0, 0.0)

    def update(self, frame: SensorFrame) -> tuple[float, float]:
        """Fold in one frame; return (pitch, roll) in rad."""
        accel, gyro, t = frame.accel_mps2, frame.gyro_radps, frame.stamp_s
        if not (is_finite3(accel) and is_finite3(gyro) and math.isfinite(t)):
            return self.attitude()
        if self.last_stamp_s is None:
            tilt = tilt_from_specific_force(accel)
            if tilt is None:
                return self.attitude()
            self.q = quat_from_tilt(*tilt)
            self.last_stamp_s = t
            return tilt
        dt = t - self.last_stamp_s
        if dt <= 0.0:
            return self.attitude()
        dt = min(dt, self.max_dt_s)
        beta = self.beta * accel_trust(accel, self.gravity_mps2, self.accel_tolerance_mps2)
        self.q = madgwick_imu_step(self.q, gyro, accel, beta, dt)
        self.last_stamp_s = t
        return self.attitude()
