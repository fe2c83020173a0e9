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
    """Adds bias, bias walk and white noise to true specific force and angular rate."""

    def __init__(self, noise: SensorNoise, rng: np.random.Generator) -> None:
        self.noise = noise
        self.accel_bias = [float(b) for b in rng.normal(0.0, 1.0, 3) * noise.accel_bias]
        self.gyro_bias = [float(b) for b in rng.normal(0.0, 1.0, 3) * noise.gyro_bias]

    def measure(self, specific_force: Vec3, rate: Vec3, normals: list[float]) -> tuple[Vec3, Vec3]:
        """One sample; ``normals`` holds 12 N(0, 1) draws (white ×6, walk ×6)."""
        n = self.noise
        ab, gb = self.accel_bias, self.gyro_bias
        aw, gw, awalk, gwalk = n.accel_white, n.gyro_white, n.accel_walk, n.gyro_walk
        ab[0] += awalk * normals[6]
        ab[1] += awalk * normals[7]
        ab[2] += awalk * normals[8]
        gb[0] += gwalk * normals[9]
        gb[1] += gwalk * normals[10]
        gb[2] += gwalk * normals[11]
        accel = (
            specific_force[0] + ab[0] + aw * normals[0],
            specific_force[1] + ab[1] + aw * normals[1],
            specific_force[2] + ab[2] + aw * normals[2],
        )
        gyro = (
            rate[0] + gb[0] + gw * normals[3],
            rate[1] + gb[1] + gw * normals[4],
            rate[2] + gb[2] + gw * normals[5],
        )
        return accel, gyro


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

    def integrate(self, v_left: float, v_right: float, dt: float) -> None:
        self.belt_left += v_left * dt
        self.belt_right += v_right * dt

    def sample(self, t: float, theta_f: float, theta_r: float) -> tuple[float, float, float, float]:
        """The reading at time t (s): new counts at the encoder rate, held in between."""
        if t + 1e-9 >= self._next_sample:
            self._next_sample = (math.floor(t / self.period + 1e-9) + 1) * self.period
            tr, fr = self.track_res, self.flipper_res
            self.reading = (
                math.floor(self.belt_left * (1.0 + self.slip_left) / tr) * tr,
                math.floor(self.belt_right * (1.0 + self.slip_right) / tr) * tr,
                round(theta_f / fr) * fr,
                round(theta_r / fr) * fr,
            )
        return self.reading
