"""Scripted drives without the agent: open-loop command scripts, and one
truth-fed script for checking what the physics can do.

A *drive function* maps (t, truth) to (track speed m/s, θf rad, θr rad);
:func:`drive` runs it against a :class:`Simulator` for a given time.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from robot_agent.drivers.sim.failures import Failure
from robot_agent.drivers.sim.simulator import Simulator
from robot_agent.drivers.sim.truth import Truth
from shared.messages import ActuatorCommand, SensorFrame
from shared.profiles import RobotProfile, StairProfile

DriveFn = Callable[[float, Truth], tuple[float, float, float]]
UNFOLD_TIME_S = 3.0  # 165° of flipper travel at 60°/s, with a margin, before driving off


def in_line_angles(robot: RobotProfile) -> tuple[float, float]:
    """Eq. (5): flipper lower belts in line with the main track, Δ = asin((r_tip − r_m)/l)
    (geometry.md: exact; the paper's arctan is 0.2° less for Kenaf)."""
    g = robot.geometry
    return math.asin((g.r_f - g.r_m) / g.l_f), math.asin((g.r_r - g.r_m) / g.l_r)  # eq. (5) with (1)


def pitch_up_angles(robot: RobotProfile, pitch_rad: float = 0.0) -> tuple[float, float]:
    """Eqs. (3), (4) at a given body pitch: front lower belt at arctan(1/μ), rear δ above
    the floor behind."""
    c = robot.controller
    d_f, d_r = in_line_angles(robot)
    front = math.atan(1.0 / c.mu) - pitch_rad + d_f  # eq. (3)
    rear = pitch_rad + d_r + c.delta  # eq. (4)
    return front, rear


@dataclass(frozen=True)
class Segment:
    """From ``t_start`` (s) on: this mean track speed (m/s) and these flipper targets (rad)."""

    t_start: float
    speed_mps: float
    flipper_front_rad: float
    flipper_rear_rad: float


def scripted(segments: Sequence[Segment]) -> DriveFn:
    """Open loop: the last segment that has started rules."""
    ordered = sorted(segments, key=lambda s: s.t_start)

    def command(t: float, _truth: Truth) -> tuple[float, float, float]:
        current = ordered[0]
        for seg in ordered:
            if seg.t_start <= t:
                current = seg
        return current.speed_mps, current.flipper_front_rad, current.flipper_rear_rad

    return command


def ascent_script(robot: RobotProfile, flippers: tuple[float, float], speed_mps: float | None = None) -> DriveFn:
    """Unfold to ``flippers`` standing still, then drive forward at the ascend speed."""
    v = robot.controller.ascend_speed if speed_mps is None else speed_mps
    return scripted([Segment(0.0, 0.0, *flippers), Segment(UNFOLD_TIME_S, v, *flippers)])


def pitch_up_then_in_line(robot: RobotProfile, stairs: StairProfile) -> DriveFn:
    """Truth-fed (not open loop): eqs. (3)-(4) at the true pitch until θp ≥ θs − e_p (eq. 9),
    then eq. (5) for good. A check of the physics, not a controller."""
    normal = [False]
    v = robot.controller.ascend_speed

    def command(t: float, truth: Truth) -> tuple[float, float, float]:
        if truth.pitch_rad >= stairs.incline - robot.controller.e_p:
            normal[0] = True
        if normal[0]:
            return (v, *in_line_angles(robot))
        theta_f, theta_r = pitch_up_angles(robot, max(0.0, truth.pitch_rad))
        return (0.0 if t < UNFOLD_TIME_S else v), theta_f, theta_r  # unfold standing still first

    return command


@dataclass
class DriveResult:
    truths: list[Truth] = field(default_factory=list)  # one per recorded period
    frames: list[SensorFrame | None] = field(default_factory=list)
    failures: list[Failure] = field(default_factory=list)


def drive(
    sim: Simulator, command: DriveFn, duration_s: float, *, record_every: int = 1, keep_frames: bool = False
) -> DriveResult:
    """Step ``sim`` (already reset) for ``duration_s`` seconds under ``command``."""
    out = DriveResult()
    steps = round(duration_s / sim.dt)
    truth = sim.truth()
    for i in range(steps):
        speed, theta_f, theta_r = command(sim.t, truth)
        cmd = ActuatorCommand(
            seq=i,
            stamp_s=sim.t,
            track_left_mps=speed,
            track_right_mps=speed,
            flipper_front_rad=theta_f,
            flipper_rear_rad=theta_r,
        )
        frame = sim.step(cmd)
        truth = sim.truth()
        if keep_frames:
            out.frames.append(frame)
        if i % record_every == 0:
            out.truths.append(truth)
    out.failures = sim.failures()
    return out
