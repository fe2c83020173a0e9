"""Manual drive from a terminal: a hold-to-run deadman made of key presses (pure).

Terminals send no key-up events, so "held" can only be inferred: a held key
repeats. Each drive key press holds the deadman for a short time and sets the
motion; the console's timer sends the setpoint while it is held and a stopped
one (deadman released) as soon as the presses stop. The first press of a run
holds longer than a repeat, because a keyboard waits 250-660 ms before it
starts repeating; after that repeats come every 30-50 ms and a short hold
drops the deadman soon after the key is let go (docs/console.md, "Manual").

Only the last key pressed repeats, so one motion at a time: the setpoint is
that key's axis alone.
"""

from __future__ import annotations

from dataclasses import dataclass

from shared.profiles import RobotProfile

DEADMAN_HOLD_S = 0.3  # a repeat must come within this, or the deadman drops
DEADMAN_FIRST_HOLD_S = 0.7  # the first press of a run: covers the keyboard's repeat delay
MANUAL_SPEED_MPS = 0.1  # manual track speed: twice the climbing speed, slow near stairs
YAW_RATE_SHARE = 0.5  # of the robot's max yaw rate
FLIPPER_RATE_SHARE = 0.5  # of the flippers' max joint rate


@dataclass(frozen=True)
class Motion:
    """Unit command of one drive key: each field −1, 0 or +1."""

    speed: int = 0  # + = forward
    yaw: int = 0  # + = turn left
    front: int = 0  # + = front flipper up
    rear: int = 0  # + = rear flipper up


# key (Textual key name) -> (motion, what it does); shown on the help screen in this order
DRIVE_KEYS: dict[str, tuple[Motion, str]] = {
    "up": (Motion(speed=+1), "drive forward"),
    "down": (Motion(speed=-1), "drive backward"),
    "left": (Motion(yaw=+1), "turn left"),
    "right": (Motion(yaw=-1), "turn right"),
    "i": (Motion(front=+1), "front flippers up"),
    "k": (Motion(front=-1), "front flippers down"),
    "o": (Motion(rear=+1), "rear flippers up"),
    "l": (Motion(rear=-1), "rear flippers down"),
}


@dataclass(frozen=True)
class Setpoint:
    """What the timer sends: rates in SI (m/s, rad/s)."""

    deadman: bool
    speed_mps: float = 0.0
    yaw_rate_radps: float = 0.0
    flipper_front_rate_radps: float = 0.0
    flipper_rear_rate_radps: float = 0.0


RELEASED = Setpoint(deadman=False)


@dataclass(frozen=True)
class ManualRates:
    """Magnitudes (SI) of one press of each axis."""

    speed_mps: float
    yaw_rate_radps: float
    flipper_rate_radps: float

    @classmethod
    def for_robot(cls, robot: RobotProfile) -> ManualRates:
        return cls(min(MANUAL_SPEED_MPS, robot.tracks.max_speed), YAW_RATE_SHARE * robot.tracks.max_yaw_rate,
                   FLIPPER_RATE_SHARE * robot.flippers.max_rate)


class Deadman:
    """Held while presses keep coming: ``first_hold_s`` after the first press of a run,
    ``hold_s`` after each later one (s, on the caller's clock)."""

    def __init__(self, hold_s: float = DEADMAN_HOLD_S, first_hold_s: float = DEADMAN_FIRST_HOLD_S) -> None:
        if not (0 < hold_s <= first_hold_s):
            raise ValueError(f"deadman holds {hold_s!r} s / {first_hold_s!r} s are not allowed; "
                             "use 0 < hold <= first hold")
        self.hold_s = hold_s
        self.first_hold_s = first_hold_s
        self._until: float | None = None

    def press(self, now_s: float) -> None:
        repeating = self.held(now_s)
        self._until = now_s + (self.hold_s if repeating else self.first_hold_s)

    def held(self, now_s: float) -> bool:
        return self._until is not None and now_s <= self._until

    def release(self) -> None:
        self._until = None


class ManualDrive:
    """The drive keys and the deadman together: :meth:`press` on a key, :meth:`setpoint` per tick."""

    def __init__(self, rates: ManualRates, deadman: Deadman | None = None) -> None:
        self.rates = rates
        self.deadman = deadman or Deadman()
        self.motion = Motion()
        self.key = ""

    def press(self, key: str, now_s: float) -> None:
        """A drive key (a :data:`DRIVE_KEYS` name) was pressed at ``now_s`` (s)."""
        motion, _ = DRIVE_KEYS[key]
        if key != self.key:
            self.deadman.release()  # another key: a new run, not a repeat of the last one
        self.key, self.motion = key, motion
        self.deadman.press(now_s)

    def release(self) -> None:
        self.deadman.release()
        self.key, self.motion = "", Motion()

    def setpoint(self, now_s: float) -> Setpoint:
        if not self.deadman.held(now_s):
            return RELEASED
        m, r = self.motion, self.rates
        return Setpoint(True, m.speed * r.speed_mps, m.yaw * r.yaw_rate_radps, m.front * r.flipper_rate_radps,
                        m.rear * r.flipper_rate_radps)
