"""Gravity-referenced tilt: pure helpers shared by the attitude filters.

Conventions (docs/estimation.md, geometry.md): body frame x forward, y left,
z up. γ = (γx, γy, γz) is the world "up" unit vector seen in body axes; a
resting IMU's specific force is g·γ.

* pitch θp (rad) = angle of body x above the horizontal, nose-up positive:
  sin θp = γx.
* roll θR (rad) = angle of body y above the horizontal, left side up positive:
  sin θR = γy. This is the paper's roll "with respect to the gravity
  direction" (its eq. 7: ŷ·ĝ = cos(π/2 + θR)), the one eq. (8) needs; it is
  not the ZYX Euler roll (sin θR = cos θp · sin φ_zyx).

Both angles cover the upper hemisphere only (body z pointing up), which is
all a stair-climbing robot with pitch/roll limits ever sees.
"""

from __future__ import annotations

import math

Vec3 = tuple[float, float, float]

# Below this specific-force norm (m/s²) the direction of gravity is lost
# (free fall, a dead sensor): no tilt can be measured.
MIN_SPECIFIC_FORCE_MPS2 = 1.0


def tilt_from_specific_force(f: Vec3) -> tuple[float, float] | None:
    """(pitch, roll) in rad from a specific force f (m/s², body axes), or None
    if ‖f‖ is too small to tell where gravity is. Exact only when the body
    does not accelerate (f = g·γ)."""
    fx, fy, fz = f
    if fx * fx + fy * fy + fz * fz < MIN_SPECIFIC_FORCE_MPS2**2:
        return None
    pitch = math.atan2(fx, math.sqrt(fy * fy + fz * fz))
    roll = math.atan2(fy, math.sqrt(fx * fx + fz * fz))
    return pitch, roll


def up_in_body(pitch: float, roll: float) -> Vec3:
    """World up (unit vector) in body axes for a tilt (rad)."""
    gx, gy = math.sin(pitch), math.sin(roll)
    return gx, gy, math.sqrt(max(0.0, 1.0 - gx * gx - gy * gy))


def tilt_rates(omega: Vec3, up: Vec3) -> tuple[float, float]:
    """(dθp/dt, dθR/dt) in rad/s from the body angular rate ω (rad/s) and up γ.

    γ is fixed in the world, so in body axes γ̇ = γ × ω; with sin θp = γx and
    sin θR = γy: θ̇p cos θp = γy ωz − γz ωy and θ̇R cos θR = γz ωx − γx ωz.
    Level, that is θ̇p = −ωy (nose up is a negative turn about the left axis)
    and θ̇R = ωx."""
    wx, wy, wz = omega
    gx, gy, gz = up
    cos_p = math.sqrt(max(1e-12, 1.0 - gx * gx))
    cos_r = math.sqrt(max(1e-12, 1.0 - gy * gy))
    return (gy * wz - gz * wy) / cos_p, (gz * wx - gx * wz) / cos_r


def accel_trust(f: Vec3, gravity_mps2: float, tolerance_mps2: float) -> float:
    """How far to trust the accelerometer as a gravity sensor, in (0, 1].

    1 when ‖f‖ = g; falls as 1 / (1 + (Δ/tol)²) with Δ = ‖f‖ − g, so a
    step-edge impact (Δ of several m/s²) barely moves the attitude. An
    acceleration across gravity changes ‖f‖ only by about a²/2g, which is
    why the filters also bound or robustify the correction itself."""
    fx, fy, fz = f
    d = (math.sqrt(fx * fx + fy * fy + fz * fz) - gravity_mps2) / tolerance_mps2
    return 1.0 / (1.0 + d * d)


def is_finite3(v: Vec3) -> bool:
    return math.isfinite(v[0]) and math.isfinite(v[1]) and math.isfinite(v[2])
