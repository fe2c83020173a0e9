"""Sensor models: a body-frame IMU and the track and flipper encoders.

Body frame (3-D): x forward, y left, z up. The attitude composes the sagittal
pitch θp (about the world's lateral axis) with the heading ϕ about the body's
own z axis (the slope normal, about which skid steering turns):
R = Ry(−θp) · Rz(ϕ) (pitch sign flipped because nose-up is positive here).
Then body x rises asin(sin θp cos ϕ) above the horizontal and body y rises
asin(−sin ϕ sin θp) — the roll θR of geometry.md (sin θR = −sin ϕ sin θp). At
rest the accelerometer reads g · (sin θp cos ϕ, −sin ϕ sin θp, cos θp), so
pitch = asin(a_x/|a|) and roll = asin(a_y/|a|). A nose-up pitch rate reads as a
*negative* gyro y rate (right-hand rule about the left-pointing y axis).

Each IMU axis: truth + constant bias (drawn once per reset) + bias random
walk + white noise with σ = noise density · √(IMU rate). Encoders: belt
travel per side (the belt motion actually produced, integrated) times
(1 + a per-track slip factor drawn per reset), counted in whole
``track_resolution`` steps; flipper angles rounded to ``flipper_resolution``.
All draws come from the one generator the simulator seeds at reset.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from shared.profiles import RobotProfile

NoisePreset = Literal["none", "default", "harsh"]
NOISE_SCALE: dict[str, float] = {"none": 0.0, "default": 1.0, "harsh": 3.0}
HARSH_SCALE = NOISE_SCALE["harsh"]

Vec3 = tuple[float, float, float]


def noise_scale(preset: str) -> float:
    try:
        return NOISE_SCALE[preset]
    except KeyError:
        allowed = ", ".join(repr(k) for k in NOISE_SCALE)
        raise ValueError(f"noise preset {preset!r} is not known; allowed: {allowed}") from None


def world_to_body(v: Vec3, heading: float, pitch: float) -> Vec3:
    """Rᵀ v for R = Ry(−pitch) · Rz(heading); v in the world frame (x uphill, y left, z up)."""
    cp, sp = math.cos(pitch), math.sin(pitch)
    ch, sh = math.cos(heading), math.sin(heading)
    x1 = cp * v[0] + sp * v[2]
    z1 = -sp * v[0] + cp * v[2]
    return (ch * x1 + sh * v[1], -sh * x1 + ch * v[1], z1)


def body_rates(heading: float, pitch_rate: float, heading_rate: float) -> Vec3:
    """Body angular velocity (rad/s) of R = Ry(−θp) · Rz(ϕ) for rates dθp/dt and dϕ/dt."""
    return (-pitch_rate * math.sin(heading), -pitch_rate * math.cos(heading), heading_rate)


def elevation_angles(pitch: float, heading: float) -> tuple[float, float]:
    """(pitch, roll) as gravity-referenced elevations of body x and body y (rad), from the
    sagittal pitch θp and heading ϕ: asin(sin θp cos ϕ), asin(−sin ϕ sin θp)."""
    sp = math.sin(pitch)
    return math.asin(sp * math.cos(heading)), math.asin(-math.sin(heading) * sp)


@dataclass(frozen=True)
class SensorNoise:
    """Per-sample noise figures in SI, already scaled by the preset."""

    accel_white: float  # m/s² per sample
    accel_bias: float  # m/s², 1σ
    accel_walk: float  # m/s² per sample step of the random walk
    gyro_white: float  # rad/s per sample
    gyro_bias: float
    gyro_walk: float
    track_slip: float  # 1σ, fraction
    yaw_slip: float  # 1σ, fraction
    heading_drift: float  # rad/√s

    @classmethod
    def from_profile(cls, robot: RobotProfile, preset: str) -> "SensorNoise":
        k = noise_scale(preset)
        imu = robot.imu
        dt = 1.0 / imu.rate
        return cls(
            accel_white=k * imu.accel_noise_density * math.sqrt(imu.rate),
            accel_bias=k * imu.accel_bias,
            accel_walk=k * imu.accel_bias_walk * math.sqrt(dt),
            gyro_white=k * imu.gyro_noise_density * math.sqrt(imu.rate),
            gyro_bias=k * imu.gyro_bias,
            gyro_walk=k * imu.gyro_bias_walk * math.sqrt(dt),
            track_slip=k * robot.encoders.track_slip,
            yaw_slip=k * robot.sim.yaw_slip,
            heading_drift=k * robot.sim.heading_drift,
        )


class Imu:
    """Adds bias, bias walk and white noise to true specific force and angular rate.

    The noise is computed a block of samples at a time (:meth:`noise_rows`, numpy):
    the bias random walk is a running sum (``np.add.accumulate`` adds in sample order,
    so each bias equals the one a per-sample ``+=`` gives, bit for bit) and the white
    terms are products; a sample then adds two numbers per axis (``simulator._frame``).
    """

    def __init__(self, noise: SensorNoise, rng: np.random.Generator) -> None:
        self.noise = noise
        self.accel_bias = [float(b) for b in rng.normal(0.0, 1.0, 3) * noise.accel_bias]
        self.gyro_bias = [float(b) for b in rng.normal(0.0, 1.0, 3) * noise.gyro_bias]

    def noise_rows(self, normals: np.ndarray) -> np.ndarray:
        """Noise terms for a block of samples from N(0, 1) draws ``normals`` (rows of ≥ 12:
        white ×6, walk ×6): per row the accel bias ×3 and gyro bias ×3 after that sample's
        walk step, then the accel white ×3 and gyro white ×3 terms. Advances the biases."""
        n = self.noise
        out = np.empty((normals.shape[0], 12))
        for axis, (bias, walk, col) in enumerate(
            [(self.accel_bias, n.accel_walk, 6 + i) for i in range(3)]
            + [(self.gyro_bias, n.gyro_walk, 9 + i) for i in range(3)]
        ):
            steps = np.empty(normals.shape[0] + 1)
            steps[0] = bias[axis % 3]
            np.multiply(walk, normals[:, col], out=steps[1:])
            out[:, axis] = np.add.accumulate(steps)[1:]
        np.multiply(n.accel_white, normals[:, 0:3], out=out[:, 6:9])
        np.multiply(n.gyro_white, normals[:, 3:6], out=out[:, 9:12])
        self.accel_bias = out[-1, 0:3].tolist()
        self.gyro_bias = out[-1, 3:6].tolist()
        return out


class Encoders:
    """Track belt travel per side and flipper joint angles, as counted by encoders."""

    def __init__(self, robot: RobotProfile, noise: SensorNoise, rng: np.random.Generator) -> None:
        enc = robot.encoders
        self.track_res = enc.track_resolution
        self.flipper_res = enc.flipper_resolution
        self.slip_left, self.slip_right = (float(s) for s in rng.normal(0.0, 1.0, 2) * noise.track_slip)
        self.belt_left = 0.0  # true belt travel, m
        self.belt_right = 0.0
        self.period = 1.0 / enc.rate
        self._next_sample = 0.0
        self.reading = (0.0, 0.0, 0.0, 0.0)  # left m, right m, front rad, rear rad (held)
        self._scale_left, self._scale_right = 1.0 + self.slip_left, 1.0 + self.slip_right

    def integrate(self, v_left: float, v_right: float, dt: float) -> None:
        self.belt_left += v_left * dt
        self.belt_right += v_right * dt

    def sample(self, t: float, theta_f: float, theta_r: float) -> tuple[float, float, float, float]:
        """The reading at time t (s): new counts at the encoder rate, held in between."""
        if t + 1e-9 >= self._next_sample:
            self._next_sample = (math.floor(t / self.period + 1e-9) + 1) * self.period
            tr, fr = self.track_res, self.flipper_res
            self.reading = (
                math.floor(self.belt_left * self._scale_left / tr) * tr,
                math.floor(self.belt_right * self._scale_right / tr) * tr,
                round(theta_f / fr) * fr,
                round(theta_r / fr) * fr,
            )
        return self.reading
