"""Ground truth: what really happened, kept apart from the sensors (the agent never reads it).

Shock is measured as a person would feel it, not as a stiff contact solver
reports it: rigid contacts put per-step accelerations of hundreds of m/s² into
any touch. :class:`ShockMeter` takes the 20 ms moving mean (boxcar) of the main
body's acceleration vector at its centre of gravity and reports its magnitude
in g. The mean of a(t) over a window is exactly Δv / window, so it is computed
from velocity samples at the sensor rate, with no per-physics-step work; the
solver's alternating impulse jitter cancels inside the window while a real
landing impulse does not. The result is the body's *kinematic* acceleration
(0 g at rest, not the accelerometer's 1 g).
"""

from __future__ import annotations

from bisect import bisect_left
from collections import deque
from typing import Literal

import msgspec

from robot_agent.drivers.sim.stairs_body import StairLayout

SHOCK_WINDOW_S = 0.020

Region = Literal["lower_floor", "flight", "upper_floor"]


class Truth(msgspec.Struct, frozen=True, kw_only=True):
    """Simulator ground truth at one sensor instant. World frame: x toward the stairs
    (uphill), z up, y left; SI units (m, rad, s); accelerations in g."""

    t_s: float
    x_m: float  # body origin (midway between the main axles)
    z_m: float
    pitch_rad: float  # elevation of body x above the horizontal, + = nose up
    roll_rad: float  # elevation of body y (left), + = left side up: sin θR = −sin ϕ sin θp
    heading_rad: float  # ϕ against the fall line, + = yawed left
    lateral_m: float  # + = left of the stairs' centre line
    wall_contact: bool  # the lateral offset is held by a side wall
    cog_x_m: float  # whole robot's centre of gravity
    cog_z_m: float
    flipper_front_rad: float  # true joint angles, 0 = straight out, + = up
    flipper_rear_rad: float
    belt_speed_mps: float  # belt surface speed in the fall-line plane (+ = forward)
    contacts: list[tuple[float, float]]  # world (x, z) points touching the stairs
    travel_m: float  # true progress along the body x axis since reset (signed)
    belt_travel_m: float  # belt travel in the fall-line plane since reset (signed)
    slip_ratio: float  # 1 − progress / belt travel over the last SLIP_RATIO_WINDOW_S (0 idle)
    free_fall_m: float  # largest drop of the CoG while touching nothing, so far
    accel_filtered_g: float  # 20 ms moving mean of the body acceleration, magnitude
    accel_peak_g: float  # its largest value since reset
    steps_passed: int  # step edges behind the CoG (0 on the lower floor, n on the upper)
    region: Region  # where the CoG is: lower floor, over the flight, upper floor


class ShockMeter:
    """Magnitude (g) of the boxcar mean of acceleration over ``window`` sensor periods."""

    def __init__(self, window: int, dt: float, g: float, v0: tuple[float, float, float]) -> None:
        self._window_s = window * dt
        self._g = g
        self._v: deque[tuple[float, float, float]] = deque([v0] * (window + 1), maxlen=window + 1)
        self.value = 0.0
        self.peak = 0.0

    def update(self, v: tuple[float, float, float]) -> float:
        return self.update_xyz(v[0], v[1], v[2])

    def update_xyz(self, vx: float, vy: float, vz: float) -> float:
        """One period's velocity (m/s, world x, y, z); returns the filtered magnitude (g)."""
        hist = self._v
        hist.append((vx, vy, vz))
        ox, oy, oz = hist[0]
        dx, dy, dz = vx - ox, vy - oy, vz - oz
        value = self.value = (dx * dx + dy * dy + dz * dz) ** 0.5 / self._window_s / self._g
        if value > self.peak:
            self.peak = value
        return value


class FreeFallMeter:
    """Largest drop of the CoG (m) between losing every contact and touching again."""

    def __init__(self, cog_z: float) -> None:
        self._last_contact_z = cog_z
        self.airborne = False
        self.current = 0.0
        self.peak = 0.0

    def update(self, in_contact: bool, cog_z: float) -> float:
        if in_contact:
            self.airborne = False
            self.current = 0.0
            self._last_contact_z = cog_z
        else:
            self.airborne = True
            self.current = max(self.current, self._last_contact_z - cog_z)
            self.peak = max(self.peak, self.current)
        return self.current


def region_of(layout: StairLayout, cog_x: float) -> Region:
    if cog_x < 0.0:
        return "lower_floor"
    if cog_x > layout.edges[-1][0]:
        return "upper_floor"
    return "flight"


def steps_passed(layout: StairLayout, cog_x: float) -> int:
    return sum(1 for ex, _ez in layout.edges if cog_x > ex)


class EdgeCounter:
    """:func:`steps_passed` by bisection over the edges' x (they rise along x)."""

    def __init__(self, layout: StairLayout) -> None:
        self._xs = [ex for ex, _ez in layout.edges]
        if self._xs != sorted(self._xs):
            raise ValueError("stair edges must be in increasing x")

    def __call__(self, cog_x: float) -> int:
        return bisect_left(self._xs, cog_x) if cog_x == cog_x else 0  # edges with x < cog_x; NaN passes none
