"""How a scripted mission ends: one judge for the lockstep and the live runner.

The runners feed it what they see, in the same order each loop (a refused
scripted command, the phase and whether the robot is held, the ground-truth
failures so far) and ask :meth:`MissionJudge.over`. Endings, in rank order:

* ``failed`` — a ground-truth failure: outranks every other ending (a hold
  included); the run goes on ``failure_linger_s`` so the peaks are measured whole;
* ``refused`` — the agent refused a scripted command: ends at once;
* ``aborted`` — a safe hold latched: the run goes on ``hold_linger_s`` to watch
  what happens while held (a failure then still turns it into ``failed``); with
  ``recovering`` (an operator who recovers from holds) a hold ends nothing until
  the operator gives up (:meth:`MissionJudge.gave_up`: ``aborted``, or
  ``refused`` if the agent refused the recovery);
* ``completed`` — the agent says completed: ends at once;
* ``timeout`` — none of these within ``timeout_s``.

Times are the runner's mission time (s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

Outcome = Literal["completed", "failed", "aborted", "refused", "timeout"]
OUTCOMES: tuple[str, ...] = ("completed", "failed", "aborted", "refused", "timeout")
TIME_SLACK_S = 1e-9  # float slack on the linger and timeout comparisons (s)


@dataclass(frozen=True)
class FailureSeen:
    """One ground-truth failure: its mode, when it began (s, simulation time), what was seen."""

    mode: str
    t_s: float
    detail: str

    def text(self) -> str:
        return f"{self.mode} at {self.t_s:.2f} s: {self.detail}"


@dataclass
class MissionJudge:
    timeout_s: float
    hold_linger_s: float = 0.0
    failure_linger_s: float = 1.0
    outcome: Outcome | None = None
    reason: str = ""
    hold_t_s: float | None = None
    stop_at_s: float = math.inf
    recovering: bool = False  # holds are recovered from: only giving up ends the run
    hold_text: str = ""  # the first hold, in words

    def __post_init__(self) -> None:
        self.stop_at_s = self.timeout_s

    def refused(self, text: str) -> None:
        """A scripted command was refused (``text``: the agent's reason)."""
        if self.outcome is None:
            self.outcome, self.reason = "refused", text

    def observe(self, t_s: float, *, held: bool, hold_text: str, completed: bool) -> None:
        """What the agent reports at ``t_s``: held (safe hold) with its reason, or completed."""
        if held and self.hold_t_s is None:
            self.hold_t_s = t_s
            self.hold_text = hold_text
            if not self.recovering:
                if self.outcome is None:
                    self.outcome, self.reason = "aborted", hold_text
                self.stop_at_s = min(self.stop_at_s, t_s + self.hold_linger_s)
        if completed and self.outcome is None:
            self.outcome, self.reason = "completed", "completed: level past the last edge"

    def gave_up(self, t_s: float, why: str, *, refused: bool) -> None:
        """The operator gave up recovering from a hold (``why``): aborted, or refused."""
        if self.outcome is None:
            held = self.hold_text or "safe hold"
            self.outcome = "refused" if refused else "aborted"
            self.reason = f"{held}; recovery given up: {why}"
            self.stop_at_s = min(self.stop_at_s, t_s + self.hold_linger_s)

    def failures(self, t_s: float, found: list[FailureSeen]) -> None:
        """The ground-truth failures seen so far (oldest first)."""
        if found and self.outcome not in ("failed", "refused"):
            self.outcome, self.reason = "failed", found[0].text()
            self.stop_at_s = min(self.timeout_s, t_s + self.failure_linger_s)

    def over(self, t_s: float, phase_name: str) -> bool:
        """Whether the run ends at ``t_s`` (a timeout is decided here, in ``phase_name``)."""
        if self.outcome in ("completed", "refused"):
            return True
        if self.outcome in ("aborted", "failed") and t_s >= self.stop_at_s - TIME_SLACK_S:
            return True
        if t_s >= self.timeout_s - TIME_SLACK_S:
            if self.outcome is None:
                self.outcome = "timeout"
                self.reason = f"no completion within {self.timeout_s:g} s (in {phase_name})"
            return True
        return False
