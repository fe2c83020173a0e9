"""Heading and lateral drift, modelled on top of the sagittal physics.

The pymunk model lives in the stairs' fall-line plane. The robot's yaw ϕ
(heading error against the fall line, + = yawed left) and lateral offset y
(+ = left of the stairs' centre line) are integrated here:

* yaw rate = (v_right − v_left) / tread × (1 + k_skid), k_skid drawn once per
  reset with σ = ``sim.yaw_slip`` (skid-steer tracks never turn exactly as
  their speed difference says);
* plus, while on the flight and driven, a yaw-rate disturbance: a first-order
  Gauss–Markov process (correlation time ``DRIFT_CORRELATION_S``) scaled so
  that the heading it causes wanders like a random walk of density
  ``sim.heading_drift`` (rad/√s) on time scales beyond a second — a smooth
  rate, so the gyroscope sees a physical yaw rate, not white noise;
* only the component along the fall line climbs: the simulator scales the
  sagittal belt speed by cos ϕ; the lateral speed is v_sagittal · tan ϕ
  (= u sin ϕ for a robot moving at u along its heading);
* the side walls bound y to ±(stair width − robot width)/2 (clamped, and the
  contact is flagged);
* roll follows from heading and pitch on the slope: sin θR = −sin ϕ sin θp
  (geometry.md; left side up positive; see ``sensors.elevation_angles``).
"""

from __future__ import annotations

import math
from typing import NamedTuple

DRIFT_CORRELATION_S = 1.0  # yaw-rate disturbance correlation time
MIN_COS_HEADING = 0.05  # keeps tan ϕ finite if a test drives the heading toward ±90°


class YawState(NamedTuple):
    heading: float  # ϕ, rad, + = yawed left of the fall line
    lateral: float  # y, m, + = left of the centre line
    drift_rate: float  # current yaw-rate disturbance, rad/s
    wall_contact: bool
    yaw_rate: float  # total yaw rate over the last step, rad/s


class Yaw:
    """Heading and lateral offset of one episode, advanced once per sensor period by
    :meth:`step` (the constants of the model computed once here).

    tread: track centre distance (m); skid: the episode's k_skid; drift_density:
    ``sim.heading_drift`` scaled by the noise preset (rad/√s); half_free_width:
    how far the centre may move from the stairs' centre line (m).
    """

    def __init__(self, heading: float, dt: float, tread: float, skid: float, drift_density: float,
                 half_free_width: float) -> None:
        self.heading, self.lateral, self.drift_rate, self.wall_contact, self.yaw_rate = heading, 0.0, 0.0, False, 0.0
        self.dt, self.tread, self.half_free_width = dt, tread, half_free_width
        self._turn = 1.0 + skid
        a = math.exp(-dt / DRIFT_CORRELATION_S)
        sigma_rate = drift_density / math.sqrt(2.0 * DRIFT_CORRELATION_S)
        self._decay = a
        self._kick = sigma_rate * math.sqrt(1.0 - a * a)  # per N(0, 1) draw

    def step(self, v_left: float, v_right: float, v_sagittal: float, drifting: bool, drift_normal: float) -> None:
        """Advance by one period. v_left, v_right: belt speeds (m/s); v_sagittal: the body's
        velocity along its x axis in the fall-line plane (m/s); drift_normal: one N(0, 1) draw."""
        drift = self._decay * self.drift_rate + self._kick * drift_normal if drifting else 0.0
        rate = (v_right - v_left) / self.tread * self._turn + drift
        dt = self.dt
        heading = self.heading + rate * dt
        cos_h = max(math.cos(heading), MIN_COS_HEADING)
        lateral = self.lateral + v_sagittal * math.sin(heading) / cos_h * dt
        half = self.half_free_width
        wall = abs(lateral) >= half
        if wall:
            lateral = math.copysign(half, lateral)
        self.heading, self.lateral, self.drift_rate, self.wall_contact, self.yaw_rate = heading, lateral, drift, wall, rate

    def state(self) -> YawState:
        return YawState(self.heading, self.lateral, self.drift_rate, self.wall_contact, self.yaw_rate)


def yaw_step(
    s: YawState,
    *,
    v_left: float,
    v_right: float,
    v_sagittal: float,
    drifting: bool,
    dt: float,
    tread: float,
    skid: float,
    drift_density: float,
    drift_normal: float,
    half_free_width: float,
) -> YawState:
    """Advance heading and lateral offset by ``dt`` (s): :meth:`Yaw.step` as a pure function."""
    y = Yaw(s.heading, dt, tread, skid, drift_density, half_free_width)
    y.lateral, y.drift_rate = s.lateral, s.drift_rate
    y.step(v_left, v_right, v_sagittal, drifting, drift_normal)
    return y.state()
