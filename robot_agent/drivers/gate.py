"""What every driver does with actuator commands, whatever robot is behind it: judge each
payload (the command gate) and stop the motors when commands stop (the motor watchdog).

The gate obeys only the agent it is paired with (robot_agent.drivers.pairing): a
command counts only when the paired agent signed it and its seq is above the last
one taken; when that agent's pairing token goes, the motors stop at once.

The simulator's driver node and the ROS 2 driver both build on it; it imports no
simulator, so a real robot's driver never loads the mock robot. No zenoh, no clock,
no I/O: every function takes the time or the tick it needs, so tests count ticks.
Scheduling, queues and statistics are :mod:`shared.realtime`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from robot_agent.drivers.pairing import AgentPairing
from shared.messages import ActuatorCommand
from shared.profiles import RobotProfile
from shared.wire import WireError, decode

# A real motor driver stops when its controller goes quiet; so does this one, after the
# robot profile's ``supervisor.driver_command_timeout_s`` (default 0.2 s = 40 IMU periods at
# 200 Hz: far above the agent's tick, 5 ms; short enough that a dead agent drives the robot
# at most 10 mm on at the 50 mm/s climbing speed). The agent's own watchdog
# (robot_agent.node.watchdog) sends the safe command sooner when only its loop stalls.


def command_timeout_s(robot: RobotProfile) -> float:
    """The driver's command timeout (s): the robot profile's."""
    return robot.supervisor.driver_command_timeout


# A stall longer than this (a suspended process, a swapped machine) is not
# caught up tick by tick: the backlog is dropped and the schedule moves on.
MAX_CATCH_UP_S = 0.25
REFUSAL_LOG_INTERVAL_S = 1.0  # at most one refusal line on stderr per this much time
LIMIT_TOLERANCE = 1e-9  # floating-point slack on the profile's limits (m/s, rad)


@dataclass(frozen=True)
class CommandLimits:
    """What the driver accepts: |track speed| ≤ max_track_mps (m/s), flipper targets in
    [flipper_min_rad, flipper_max_rad] (rad)."""

    max_track_mps: float
    flipper_min_rad: float
    flipper_max_rad: float

    @classmethod
    def of(cls, robot: RobotProfile) -> CommandLimits:
        return cls(robot.tracks.max_speed, robot.flippers.angle_min, robot.flippers.angle_max)


def check_command(payload: bytes, limits: CommandLimits) -> ActuatorCommand | str:
    """The command in ``payload``, or one line saying why it is refused.

    Refused: anything shared.wire refuses (not msgpack, wrong fields or types,
    a non-finite number, another schema version), a track speed beyond the
    profile's limit, a flipper target outside the flipper range.
    """
    try:
        cmd: ActuatorCommand = decode(payload, ActuatorCommand)
    except WireError as exc:
        return str(exc)
    return check_values(cmd, limits)


def check_values(cmd: ActuatorCommand, limits: CommandLimits) -> ActuatorCommand | str:
    """``cmd``, or one line saying why its values are refused: a non-finite number, a track
    speed beyond the profile's limit, a flipper target outside the flipper range. For a
    command built by the driver itself (e.g. from a robot's own messages), not decoded."""
    for name in ("track_left_mps", "track_right_mps", "flipper_front_rad", "flipper_rear_rad"):
        value = getattr(cmd, name)
        if not math.isfinite(value):
            return f"{name} = {value!r} is not a finite number"
    v = limits.max_track_mps + LIMIT_TOLERANCE
    for side, speed in (("left", cmd.track_left_mps), ("right", cmd.track_right_mps)):
        if abs(speed) > v:
            return (f"track_{side}_mps = {speed:g} m/s is out of range; "
                    f"allowed ±{limits.max_track_mps:g} m/s")
    lo, hi = limits.flipper_min_rad - LIMIT_TOLERANCE, limits.flipper_max_rad + LIMIT_TOLERANCE
    for name, angle in (("front", cmd.flipper_front_rad), ("rear", cmd.flipper_rear_rad)):
        if not lo <= angle <= hi:
            return (f"flipper_{name}_rad = {angle:g} rad ({math.degrees(angle):.1f}°) is out of range; "
                    f"allowed {limits.flipper_min_rad:.4g} to {limits.flipper_max_rad:.4g} rad "
                    f"({math.degrees(limits.flipper_min_rad):.0f}° to {math.degrees(limits.flipper_max_rad):.0f}°)")
    return cmd


class CommandGate:
    """Judges every actuator payload and says what the motors do at each tick.

    A payload counts only when ``pairing`` admits it (signed by the paired agent)
    and its seq advances; then it must be a valid command (:func:`check_command`).
    The newest valid command drives the motors until ``timeout_ticks`` ticks pass
    without another, or the paired agent's token goes (:meth:`token`); then the
    motors stop: tracks 0, flippers held at the angles measured when the stop began
    (a real driver holds its encoder position). Before the first valid command the
    motors are stopped the same way.
    """

    def __init__(self, limits: CommandLimits, timeout_ticks: int, pairing: AgentPairing) -> None:
        if timeout_ticks < 1:
            raise ValueError(f"timeout_ticks = {timeout_ticks} must be ≥ 1")
        self.limits = limits
        self.timeout_ticks = timeout_ticks
        self.pairing = pairing
        self.unpaired = 0  # refused: not from the paired agent, or not newer (part of ``refused``)
        self.valid = 0
        self.refused = 0
        self.last_refusal = ""
        self._last: ActuatorCommand | None = None
        self._last_tick = 0
        self._held: tuple[float, float] | None = None

    def offer(self, payload: bytes, tick: int, attachment: bytes | None = None) -> str | None:
        """Judge one payload (and its zenoh attachment, the agent's signature) received before
        ``tick``; None if accepted, else the reason."""
        unpaired = self.pairing.admit(payload, attachment)
        result: ActuatorCommand | str = unpaired if unpaired is not None else check_command(payload, self.limits)
        if not isinstance(result, str) and (stale := self.pairing.advance(result.seq)) is not None:
            unpaired = result = stale
        return self._judged(result, tick, unpaired)

    def offer_command(self, cmd: ActuatorCommand, tick: int) -> str | None:
        """Judge one command the driver built itself from its own robot's messages (values
        only: no agent signed it); None if accepted, else the reason."""
        return self._judged(check_values(cmd, self.limits), tick)

    def refuse(self, reason: str) -> str:
        """Count a command the driver could not even read (e.g. a robot message that does not
        decode); returns ``reason``. The last valid command stays in force."""
        return self._judged(reason, 0)  # type: ignore[return-value]

    def _judged(self, result: ActuatorCommand | str, tick: int, unpaired: str | None = None) -> str | None:
        if isinstance(result, str):
            self.refused += 1
            self.unpaired += unpaired is not None
            self.last_refusal = result
            return result
        self.valid += 1
        self._last, self._last_tick, self._held = result, tick, None
        return None

    def token(self, key_expr: str, alive: bool) -> str:
        """A pairing token came or went (liveliness PUT/DELETE); the paired agent's going stops
        the motors at once. Returns what a log should say ("" for nothing)."""
        lost, note = self.pairing.token(key_expr, alive)
        if lost:
            self._last, self._held = None, None
        return note

    def stopped(self, tick: int) -> bool:
        """True when no valid command is fresh at ``tick`` (the motors are stopped)."""
        return self._last is None or tick - self._last_tick >= self.timeout_ticks

    def command_for(self, tick: int, stamp_s: float, measured_flippers_rad: tuple[float, float]) -> ActuatorCommand:
        """What the motors get at ``tick``: the newest valid command, or the stop command."""
        if not self.stopped(tick):
            assert self._last is not None
            return self._last
        if self._held is None:
            self._held = measured_flippers_rad
        return ActuatorCommand(
            seq=0, stamp_s=stamp_s, track_left_mps=0.0, track_right_mps=0.0,
            flipper_front_rad=self._held[0], flipper_rear_rad=self._held[1],
        )
