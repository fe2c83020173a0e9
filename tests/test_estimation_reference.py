"""The float filters of robot_agent/estimation against their filterpy formulation
(tests/estimation_reference.py), frame by frame, on recorded simulator missions.

Recordings: the open-loop climb of test_estimation_sim.py (2 s standing on the
lower floor, then both belts at 0.05 m/s up paper-30-200 and onto the upper
floor, flippers at 0 rad), its SensorFrames as the simulator stamped them, in
three streams:

* "exact": the simulator's stamps (k·dt);
* "jittered": every stamp moved by a seeded uniform draw within ±50 µs (a
  driver stamping with its own clock);
* "faulty": the jittered stream with a 55 ms and a 0.2 s dropout (the latter
  beyond max_dt_s, so the period is capped), 0.15 s of free fall (no usable
  tilt: windows close without an update), a frame with NaN readings and a
  frame repeating its predecessor's stamp (both ignored).

Agreement, every frame: each state to 1e-9 absolute in its unit (m, m/s; rad,
rad/s). Each covariance entry to 1e-9 *relative to the standard deviations*,
|ΔP_ij| ≤ 1e-9 √(P_ii P_jj): P's entries are 1e-11 … 5e-6 in their units
(the odometry's settled distance variance is 6.5e-11 m²), so an absolute
bound of 1e-9 would say nothing about them. The attitude's P is compared at each
window's end, where KalmanAttitude.covariance() is defined (its state every
frame). Measured: ≤ 5e-14 on states and on P (both filters, every stream).
"""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest
from msgspec.structs import replace

from shared.messages import ActuatorCommand, SensorFrame
from robot_agent.estimation import KalmanAttitude, TrackOdometry

from estimation_reference import ReferenceAttitude, ReferenceOdometry
from test_estimation_sim import CLIMB_S, ROBOT, SPEED, STAIRS, STAND_S

from robot_agent.drivers.sim import Simulator

STATE_TOL = 1e-9  # absolute, in the state's unit
COV_TOL = 1e-9  # relative: |ΔP_ij| / √(P_ii P_jj)
JITTER_S = 50e-6
JITTER_SEED = 15
RECORDINGS = [(4, "default"), (4, "harsh")]
STREAMS = ["exact", "jittered", "faulty"]


@functools.lru_cache(maxsize=None)
def record(seed: int, noise: str) -> tuple[SensorFrame, ...]:
    """The frames of test_estimation_sim's climb (same commands, same order)."""
    sim = Simulator(ROBOT, STAIRS, seed=seed, noise=noise)
    frame = sim.reset(seed, placement="ascend", flipper_rad=0.0)
    frames = []
    still = ActuatorCommand(seq=0, stamp_s=0.0, track_left_mps=0.0, track_right_mps=0.0,
                            flipper_front_rad=0.0, flipper_rear_rad=0.0)
    for _ in range(int(round(STAND_S / sim.dt))):
        frames.append(frame)
        frame = sim.step(still)
    for k in range(int(round(CLIMB_S / sim.dt))):
        frames.append(frame)
        frame = sim.step(ActuatorCommand(seq=k, stamp_s=sim.t, track_left_mps=SPEED, track_right_mps=SPEED,
                                         flipper_front_rad=0.0, flipper_rear_rad=0.0))
    assert sim.truth().region == "upper_floor"  # the climb happened
    return tuple(frames)


def jittered(frames, seed=JITTER_SEED):
    offsets = np.random.default_rng(seed).uniform(-JITTER_S, JITTER_S, len(frames))
    return [replace(f, stamp_s=f.stamp_s + float(d)) for f, d in zip(frames, offsets)]


def with_faults(frames):
    n = len(frames)
    out = list(frames)
    free_fall = range(n // 2, n // 2 + 30)  # 0.15 s with no gravity in sight
    for i in free_fall:
        out[i] = replace(out[i], accel_mps2=(0.05, -0.02, 0.3))
    out[n // 3] = replace(out[n // 3], accel_mps2=(math.nan, 0.0, 9.8), track_left_m=math.nan)
    out.insert(n // 4, replace(out[n // 4 - 1], accel_mps2=(3.0, 0.0, 9.0), track_left_m=1.0))  # same stamp
    drops = set(range(2 * n // 3, 2 * n // 3 + 40)) | set(range(n // 5, n // 5 + 11))  # 0.2 s, 55 ms
    return [f for i, f in enumerate(out) if i not in drops]


def stream(seed: int, noise: str, kind: str) -> list[SensorFrame]:
    frames = record(seed, noise)
    if kind == "exact":
        return list(frames)
    if kind == "jittered":
        return jittered(frames)
    return with_faults(jittered(frames))


def cov_error(ours, ref) -> float:
    ours, ref = np.asarray(ours), np.asarray(ref)
    sd = np.sqrt(np.diag(ref))
    return float((np.abs(ours - ref) / np.outer(sd, sd)).max())


def run_odometry(frames, **ref_kw):
    ours = TrackOdometry(ROBOT.geometry.tread, ROBOT.encoders.track_resolution)
    ref = ReferenceOdometry(ROBOT.geometry.tread, ROBOT.encoders.track_resolution, **ref_kw)
    dx = dp = 0.0
    for f in frames:
        ours.update(f.stamp_s, f.track_left_m, f.track_right_m)
        ref.update(f.stamp_s, f.track_left_m, f.track_right_m)
        dx = max(dx, float(np.abs(np.array(ours.state()) - ref.state()).max()))
        dp = max(dp, cov_error(ours.covariance(), ref.covariance()))
    return dx, dp, ours


def run_attitude(frames, **ref_kw):
    ours, ref = KalmanAttitude(ROBOT.imu), ReferenceAttitude(ROBOT.imu, **ref_kw)
    dx = dp = 0.0
    windows = 0
    for f in frames:
        ours.update(f)
        closed = ref.update(f)
        dx = max(dx, float(np.abs(np.array(ours.state()) - ref.state()).max()))
        if closed:
            windows += 1
            dp = max(dp, cov_error(ours.covariance(), ref.covariance()))
    return dx, dp, ref, windows


@pytest.mark.parametrize("kind", STREAMS)
@pytest.mark.parametrize("seed,noise", RECORDINGS)
def test_odometry_is_the_filterpy_filter(seed, noise, kind):
    frames = stream(seed, noise, kind)
    dx, dp, ours = run_odometry(frames)
    assert dx <= STATE_TOL and dp <= COV_TOL, (dx, dp)
    assert ours.distance_m() > 1.0  # the climb was driven


@pytest.mark.parametrize("kind", STREAMS)
@pytest.mark.parametrize("seed,noise", RECORDINGS)
def test_attitude_filter_is_the_filterpy_filter(seed, noise, kind):
    frames = stream(seed, noise, kind)
    dx, dp, ref, windows = run_attitude(frames)
    assert dx <= STATE_TOL and dp <= COV_TOL, (dx, dp)
    # what was compared: a covariance every 4 frames, the gate on the tip onto the upper floor
    assert windows >= len(frames) // 4 - 20 and ref.updates > 0.9 * windows
    assert ref.gated > 0
    if kind == "faulty":
        assert ref.windows_without_update >= 5  # the free fall: P grows with no update


def test_the_comparison_sees_the_stamps_jitter():
    # the jittered stream really asks for each frame's own period: the same filters with a
    # constant period (what a frozen F and Q amount to) are far outside the tolerance
    frames = stream(4, "default", "jittered")
    dt = 1.0 / ROBOT.imu.rate
    dx, _, _ = run_odometry(frames, nominal_dt_s=dt)
    assert dx > 1e3 * STATE_TOL
    dx, _, _, _ = run_attitude(frames, nominal_dt_s=dt)
    assert dx > 1e3 * STATE_TOL
