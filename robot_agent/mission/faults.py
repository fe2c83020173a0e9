"""Faults a scripted mission injects at simulated times, and ``--inject KIND@T[:ARG]``.

The simulator's own hooks carry the sensor dropout and the non-finite frame;
:class:`FrameFaults` changes the frames between the simulator and the core (a
stuck IMU, frames that arrive late); the lockstep runner itself carries the
operator's faults (abort, heartbeat loss) and the agent stall (the core is not
stepped while the simulator runs on with the last command — in lockstep there
is no motor watchdog: neither the agent node's watchdog thread nor the driver's
command timeout is part of it). Live (``mission --live``) only ``agent_stall``
is injected: the mission starts the agent with ``--stall-on-signal S`` and sends
it SIGUSR1 at T, so the agent's control loop sleeps S s while its watchdog
thread runs on (robot_agent.node.watchdog). docs/autonomy.md, "Faults".
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any

from msgspec.structs import replace

from shared.messages import SensorFrame


@dataclass(frozen=True)
class ImuDropout:
    """No sensor frame arrives in [t_s, t_s + duration_s) (``sensor_gap@T:S``)."""

    t_s: float
    duration_s: float


@dataclass(frozen=True)
class HeartbeatStop:
    """The operator's console sends no heartbeat in [t_s, t_s + duration_s) (``heartbeat_loss@T[:S]``;
    for good by default)."""

    t_s: float
    duration_s: float = math.inf


@dataclass(frozen=True)
class AbortAt:
    """The operator sends abort at t_s (``abort@T``)."""

    t_s: float


@dataclass(frozen=True)
class NonFiniteImu:
    """The first frame sampled at or after t_s carries NaN IMU values (``nonfinite_imu@T``)."""

    t_s: float


@dataclass(frozen=True)
class AgentStall:
    """The agent's core is not stepped in [t_s, t_s + duration_s) while the simulator runs on with
    the last command (``agent_stall@T:S``); the frames and operator inputs of the stall reach it
    at the next tick, which it is told started ``duration_s`` late."""

    t_s: float
    duration_s: float


@dataclass(frozen=True)
class StuckImu:
    """From t_s on (for ``duration_s``, for good by default) every frame repeats the gyro and
    accelerometer readings of the first frame at or after t_s, bit for bit (``stuck_imu@T[:S]``)."""

    t_s: float
    duration_s: float = math.inf


@dataclass(frozen=True)
class SensorLag:
    """From t_s on every frame arrives ``lag_s`` after it was sampled, as regularly as before
    (``sensor_lag@T:S``: a driver that buffers)."""

    t_s: float
    lag_s: float


Fault = ImuDropout | HeartbeatStop | AbortAt | NonFiniteImu | AgentStall | StuckImu | SensorLag

# --inject KIND -> (class, argument: "none" | "required" | "optional", what the argument is)
INJECT_KINDS: dict[str, tuple[type, str, str]] = {
    "abort": (AbortAt, "none", ""),
    "sensor_gap": (ImuDropout, "required", "the gap in seconds"),
    "heartbeat_loss": (HeartbeatStop, "optional", "how long in seconds (default: for good)"),
    "agent_stall": (AgentStall, "required", "the stall in seconds"),
    "stuck_imu": (StuckImu, "optional", "how long in seconds (default: for good)"),
    "nonfinite_imu": (NonFiniteImu, "none", ""),
    "sensor_lag": (SensorLag, "required", "the lag in seconds"),
}
INJECT_FORM = "KIND@T[:ARG], KIND one of " + ", ".join(INJECT_KINDS)


def parse_inject(text: str) -> Fault:
    """``abort@20``, ``sensor_gap@18:0.1`` … → the fault; ValueError with one line saying why not."""
    kind, at, rest = text.partition("@")
    kind = kind.strip()
    if not at or kind not in INJECT_KINDS:
        raise ValueError(f"--inject {text!r}: expected {INJECT_FORM}")
    cls, arg_rule, arg_words = INJECT_KINDS[kind]
    t_text, colon, arg_text = rest.partition(":")
    t = _seconds(text, "T", t_text, allow_zero=True)
    if arg_rule == "none":
        if colon:
            raise ValueError(f"--inject {text!r}: {kind} takes no argument (write {kind}@T)")
        return cls(t)
    if not colon:
        if arg_rule == "required":
            raise ValueError(f"--inject {text!r}: {kind} needs {arg_words} (write {kind}@T:SECONDS)")
        return cls(t)
    return cls(t, _seconds(text, "ARG", arg_text, allow_zero=False))


def _seconds(text: str, name: str, value: str, *, allow_zero: bool) -> float:
    try:
        v = float(value)
    except ValueError:
        raise ValueError(f"--inject {text!r}: {name} must be a number of seconds, got {value!r}") from None
    if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        bound = "≥ 0" if allow_zero else "> 0"
        raise ValueError(f"--inject {text!r}: {name} must be a finite number of seconds {bound}, got {value!r}")
    return v


_KIND_OF = {cls: kind for kind, (cls, _r, _w) in INJECT_KINDS.items()}


def describe(fault: Fault) -> dict[str, Any]:
    """The fault as the JSON result shows it: kind, t_s, arg (seconds or null)."""
    arg = next((getattr(fault, n) for n in ("duration_s", "lag_s") if hasattr(fault, n)), None)
    return {"kind": _KIND_OF[type(fault)], "t_s": fault.t_s,
            "arg": None if arg is None or math.isinf(arg) else arg}


class FrameFaults:
    """Between the simulator and the core: a stuck IMU, frames delivered late."""

    def __init__(self, faults: tuple[Fault, ...] | list[Fault]) -> None:
        self.stuck = [f for f in faults if isinstance(f, StuckImu)]
        self.lags = sorted((f for f in faults if isinstance(f, SensorLag)), key=lambda f: f.t_s)
        self._frozen: dict[StuckImu, tuple[Any, Any]] = {}
        self._queue: deque[SensorFrame] = deque()
        self.active = bool(self.stuck or self.lags)

    def __call__(self, frame: SensorFrame | None, t: float) -> SensorFrame | None:
        """The frame that reaches the core at ``t`` (s), or None."""
        if frame is not None:
            for f in self.stuck:
                if f.t_s - 1e-9 <= frame.stamp_s < f.t_s + f.duration_s:
                    readings = self._frozen.setdefault(f, (frame.accel_mps2, frame.gyro_radps))
                    frame = replace(frame, accel_mps2=readings[0], gyro_radps=readings[1])
        lag = self._lag(t)
        if lag <= 0.0 and not self._queue:
            return frame
        if frame is not None:
            self._queue.append(frame)
        out = None
        while self._queue and self._queue[0].stamp_s <= t - lag + 1e-9:
            out = self._queue.popleft()  # the newest due (older due ones are superseded, as a latest-wins link)
        return out

    def _lag(self, t: float) -> float:
        lag = 0.0
        for f in self.lags:
            if t + 1e-9 >= f.t_s:
                lag = f.lag_s
        return lag
