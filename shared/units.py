"""Unit conversions at the edges. Inside the code everything is SI (m, rad, s, kg)."""

from __future__ import annotations

import math

MM_PER_M = 1000.0
G_MPS2 = 9.80665  # standard gravity, m/s²


def deg_to_rad(deg: float) -> float:
    return math.radians(deg)


def rad_to_deg(rad: float) -> float:
    return math.degrees(rad)


def mm_to_m(mm: float) -> float:
    return mm / MM_PER_M


def m_to_mm(m: float) -> float:
    return m * MM_PER_M


# Unit tags used by profile files: the suffix of a TOML key names its unit,
# and this table converts the file's value to SI once, at load time.
TO_SI = {
    "mm": 1.0 / MM_PER_M,
    "deg": math.pi / 180.0,
    "deg_s": math.pi / 180.0,  # deg/s -> rad/s
    "mm_s": 1.0 / MM_PER_M,  # mm/s -> m/s
    "mm_s2": 1.0 / MM_PER_M,
    "kg": 1.0,
    "hz": 1.0,
    "s": 1.0,
    "ms": 1.0e-3,
    "nm": 1.0,  # newton metre
    "g": G_MPS2,  # multiples of standard gravity -> m/s²
    "mg": G_MPS2 * 1.0e-3,
    "dps": math.pi / 180.0,  # gyro figures in deg/s
    "dph": math.pi / 180.0 / 3600.0,  # deg/h
    "ug_rthz": G_MPS2 * 1.0e-6,  # µg/√Hz -> (m/s²)/√Hz
    "dps_rthz": math.pi / 180.0,  # (deg/s)/√Hz -> (rad/s)/√Hz
    "pct": 0.01,
    "1": 1.0,  # dimensionless
    "count": 1.0,
}
