"""Synthetic IMU data built from first principles, for the estimation tests.

An attitude profile (pitch 0 → 30° → 0 with roll and yaw excursions, the
shape of a stair climb) gives the body rotation R(t) (body → world, world z
up). From it: the body rate ω = vee(log(Rₖ₋₁ᵀ Rₖ₊₁)) / 2dt, the specific
force f = Rᵀ(a − g) with g = (0, 0, −9.80665) and a the body's acceleration
(smooth drive plus short step-edge impacts of 2–5 m/s²), and an MPU-9250-class
sensor model with the kenaf profile's figures: white noise (density·√rate),
a constant bias and a bias random walk. Ground-truth pitch = asin(x_b·up),
roll = asin(y_b·up). Everything random comes from numpy.random.default_rng(seed).

The tests at the bottom check this generator itself (so a wrong generator
cannot make a wrong filter look right).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from shared.messages import SensorFrame
from shared.profiles import Imu, load_robot

G = 9.80665


def rot_x(a):
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([o, z, z], -1), np.stack([z, c, -s], -1), np.stack([z, s, c], -1)], -2)


def rot_y(a):
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1), np.stack([-s, z, c], -1)], -2)


def rot_z(a):
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2)


def rotation_from_tilt(pitch, roll, yaw):
    """Body → world rotation with x_b·up = sin(pitch), y_b·up = sin(roll)."""
    euler_roll = np.arcsin(np.sin(roll) / np.cos(pitch))
    # a nose-up pitch is a negative rotation about the left (y) axis
    return rot_z(yaw) @ rot_y(-pitch) @ rot_x(euler_roll)


def log_so3(Rm):
    """Rotation vectors of a stack of small rotations."""
    cos_a = np.clip((np.trace(Rm, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
    angle = np.arccos(cos_a)
    v = np.stack([Rm[..., 2, 1] - Rm[..., 1, 2], Rm[..., 0, 2] - Rm[..., 2, 0], Rm[..., 1, 0] - Rm[..., 0, 1]], -1)
    scale = np.where(angle < 1e-9, 0.5, angle / (2.0 * np.maximum(np.sin(angle), 1e-12)))
    return v * scale[..., None]


def smoothstep(t, t0, t1):
    s = np.clip((t - t0) / (t1 - t0), 0.0, 1.0)
    return 0.5 - 0.5 * np.cos(np.pi * s)


@dataclass
class Trajectory:
    t: np.ndarray  # s
    pitch: np.ndarray  # rad, truth
    roll: np.ndarray
    gyro: np.ndarray  # (N, 3) rad/s, measured
    accel: np.ndarray  # (N, 3) m/s², measured
    gyro_true: np.ndarray
    accel_true: np.ndarray
    gyro_bias: np.ndarray  # (N, 3) rad/s, the sensor's bias at each sample

    def frames(self, tracks=None) -> list[SensorFrame]:
        left = tracks[0] if tracks is not None else np.zeros(len(self.t))
        right = tracks[1] if tracks is not None else np.zeros(len(self.t))
        return [
            SensorFrame(
                seq=i,
                stamp_s=float(self.t[i]),
                accel_mps2=tuple(float(v) for v in self.accel[i]),
                gyro_radps=tuple(float(v) for v in self.gyro[i]),
                track_left_m=float(left[i]),
                track_right_m=float(right[i]),
                flipper_front_rad=0.0,
                flipper_rear_rad=0.0,
            )
            for i in range(len(self.t))
        ]


def climb_profile(t, incline_deg=30.0, roll_deg=6.0, yaw_deg=10.0):
    """Pitch 0 → incline → 0 with roll and yaw excursions (rad)."""
    up = smoothstep(t, 3.0, 6.0) - smoothstep(t, 26.0, 29.0)
    pitch = np.radians(incline_deg) * up
    roll = np.radians(roll_deg) * (np.sin(2 * np.pi * 0.15 * t) * 0.7 + 0.3 * np.sin(2 * np.pi * 0.9 * t + 1.0))
    yaw = np.radians(yaw_deg) * np.sin(2 * np.pi * 0.05 * t)
    return pitch, roll, yaw


def slope_profile(incline_deg: float, heading_deg: float):
    """A body lying on a plane that tilts from level to incline_deg (3–6 s) and
    back (26–29 s), yawed by heading_deg (+ = left) from the fall line:
    body x = cos ϕ u + sin ϕ v, y = −sin ϕ u + cos ϕ v with u the uphill fall
    line and v level across, so sin pitch = cos ϕ sin θ, sin roll = −sin ϕ sin θ."""
    phi = math.radians(heading_deg)

    def profile(t):
        theta = math.radians(incline_deg) * (smoothstep(t, 3.0, 6.0) - smoothstep(t, 26.0, 29.0))
        pitch = np.arcsin(math.cos(phi) * np.sin(theta))
        roll = np.arcsin(-math.sin(phi) * np.sin(theta))
        return pitch, roll, np.full_like(t, phi)

    return profile


def make_trajectory(
    seed: int,
    imu: Imu | None = None,
    *,
    duration_s: float = 33.0,
    rate_hz: float = 200.0,
    incline_deg: float = 30.0,
    roll_deg: float = 6.0,
    yaw_deg: float = 10.0,
    n_bumps: int = 25,
    bump_mps2: tuple[float, float] = (2.0, 5.0),
    noise: bool = True,
    profile=None,
) -> Trajectory:
    """``profile(t) -> (pitch, roll, yaw)`` replaces the default climb_profile."""
    imu = imu or load_robot("kenaf").imu
    rng = np.random.default_rng(seed)
    dt = 1.0 / rate_hz
    n = int(round(duration_s * rate_hz)) + 1
    t = np.arange(n) * dt
    if profile is None:
        pitch, roll, yaw = climb_profile(t, incline_deg, roll_deg, yaw_deg)
    else:
        pitch, roll, yaw = profile(t)
    Rm = rotation_from_tilt(pitch, roll, yaw)

    omega = np.zeros((n, 3))
    omega[1:-1] = log_so3(np.swapaxes(Rm[:-2], -1, -2) @ Rm[2:]) / (2 * dt)
    omega[0] = log_so3(Rm[0].T @ Rm[1]) / dt
    omega[-1] = log_so3(Rm[-2].T @ Rm[-1]) / dt

    # body acceleration: gentle drive surges plus step-edge impacts (half-sine pulses)
    a_body = np.zeros((n, 3))
    a_body[:, 0] = 0.05 * np.sin(2 * np.pi * 0.3 * t)
    for _ in range(n_bumps):
        t0 = rng.uniform(1.0, duration_s - 1.0)
        width = rng.uniform(0.02, 0.1)
        amp = rng.uniform(*bump_mps2)
        d = rng.normal(size=3) * np.array([1.0, 0.3, 1.0])
        d /= np.linalg.norm(d)
        inside = (t >= t0) & (t <= t0 + width)
        a_body[inside] += amp * np.sin(np.pi * (t[inside] - t0) / width)[:, None] * d
    up_body = Rm[:, 2, :]  # world z in body axes = third row of R
    accel_true = a_body + G * up_body  # Rᵀ(a − g) with a = R a_body

    accel, gyro = accel_true.copy(), omega.copy()
    gyro_bias = np.zeros((n, 3))
    if noise:
        for meas, dens, bias, walk, name in (
            (accel, imu.accel_noise_density, imu.accel_bias, imu.accel_bias_walk, "a"),
            (gyro, imu.gyro_noise_density, imu.gyro_bias, imu.gyro_bias_walk, "g"),
        ):
            b = rng.normal(0.0, bias, 3) + np.cumsum(rng.normal(0.0, walk * math.sqrt(dt), (n, 3)), axis=0)
            meas += b + rng.normal(0.0, dens * math.sqrt(rate_hz), (n, 3))
            if name == "g":
                gyro_bias = b
    true_pitch = np.arcsin(np.clip(Rm[:, 2, 0], -1, 1))
    true_roll = np.arcsin(np.clip(Rm[:, 2, 1], -1, 1))
    return Trajectory(t, true_pitch, true_roll, gyro, accel, omega, accel_true, gyro_bias)


# ---------------------------------------------------------------- the generator's own tests


def test_profile_tilt_is_what_the_rotation_says():
    t = np.linspace(0, 33, 500)
    p, r, y = climb_profile(t)
    Rm = rotation_from_tilt(p, r, y)
    assert np.allclose(np.arcsin(Rm[:, 2, 0]), p)
    assert np.allclose(np.arcsin(Rm[:, 2, 1]), r)
    assert np.allclose(Rm @ np.swapaxes(Rm, -1, -2), np.eye(3), atol=1e-12)


def test_nose_up_at_rest_reads_g_sin_on_x():
    # at rest, nose up by 30°: f = g·(sin 30°, 0, cos 30°) (reaction to gravity along +x)
    Rm = rotation_from_tilt(np.radians(30.0), 0.0, 0.4)
    f = Rm.T @ np.array([0.0, 0.0, G])
    assert np.allclose(f, [G * 0.5, 0.0, G * math.cos(math.radians(30))])
    # left side up by 10° (level pitch): +y reads +g sin 10°
    Rm = rotation_from_tilt(0.0, np.radians(10.0), 0.0)
    assert (Rm.T @ np.array([0.0, 0.0, G]))[1] > 0.17 * G


def test_noiseless_gyro_integrates_back_to_the_attitude():
    tr = make_trajectory(1, noise=False, n_bumps=0)
    dt = tr.t[1] - tr.t[0]
    Rm = rotation_from_tilt(*climb_profile(tr.t[:1]))[0]
    for w in tr.gyro[1:]:
        a = np.linalg.norm(w * dt)
        k = w * dt / a if a > 0 else np.zeros(3)
        K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
        Rm = Rm @ (np.eye(3) + math.sin(a) * K + (1 - math.cos(a)) * K @ K)
    assert abs(math.asin(Rm[2, 0]) - tr.pitch[-1]) < 1e-4
    assert abs(math.asin(Rm[2, 1]) - tr.roll[-1]) < 1e-4


def test_bumps_are_in_the_requested_range():
    quiet = make_trajectory(3, noise=False, n_bumps=0)
    bumpy = make_trajectory(3, noise=False, n_bumps=25)
    extra = np.linalg.norm(bumpy.accel_true - quiet.accel_true, axis=1)
    assert 2.0 <= extra.max() <= 5.0
    assert (extra > 0.5).mean() > 0.01  # the impacts are not vanishingly rare
