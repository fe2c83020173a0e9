"""The climb as the console saw it: running figures while it lasts, a summary when it ends (pure).

:class:`MissionTracker` is fed every telemetry sample the console draws (about
10 Hz). A climb starts at the first climbing phase and ends at COMPLETED, at
a SAFE HOLD, or when the robot leaves the climb otherwise (disarmed, manual);
a pause is part of it. Should the robot climb on after a hold without being
armed again (a "continue"), the same climb goes on and its summary is made
again at its next end. Figures: duration on the robot's clock, steps passed,
distance, the peak shock (``Telemetry.shock_g``, itself a 0.5 s peak, so the
console's sampling misses none), the largest |roll|, |pitch| and |heading
error|, and the holds and pauses on the way.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

from console import format as fmt
from shared.messages import Direction, HoldReason, Phase, Telemetry

IN_CLIMB = fmt.CLIMBING | {Phase.PAUSED}


@dataclass(frozen=True)
class MissionSummary:
    """One climb (SI; robot time)."""

    direction: Direction | None
    started_s: float
    duration_s: float
    end_phase: Phase | None  # None while it lasts
    hold_reason: HoldReason = HoldReason.NONE  # why it ended, when held
    hold_note: str = ""  # who or what held it, from the agent's events
    steps_passed: int = 0
    steps: int | None = None  # of the stairs sent, when known
    distance_m: float = 0.0
    peak_shock_g: float | None = None  # None: the agent sends none
    max_roll_rad: float = 0.0
    max_pitch_rad: float = 0.0
    max_heading_rad: float | None = None  # None: never observable
    holds: tuple[str, ...] = ()
    pauses: int = 0
    samples: int = 0

    @property
    def running(self) -> bool:
        return self.end_phase is None

    @property
    def result(self) -> str:
        if self.end_phase is None:
            return "CLIMBING"
        if self.end_phase is Phase.COMPLETED:
            return "COMPLETED"
        if self.end_phase is Phase.SAFE_HOLD:
            return f"SAFE HOLD: {fmt.hold_text(self.hold_reason)}"
        return f"ENDED in {fmt.phase_label(self.end_phase)}"

    def record(self) -> dict[str, Any]:
        """The summary's figures for the session file (SI, as the wire)."""
        return {"direction": self.direction.value if self.direction else None, "result": self.result,
                "end_phase": self.end_phase.value if self.end_phase else None,
                "hold_reason": self.hold_reason.value, "hold_note": self.hold_note,
                "started_s": self.started_s, "duration_s": round(self.duration_s, 3),
                "steps_passed": self.steps_passed, "steps": self.steps, "distance_m": round(self.distance_m, 4),
                "peak_shock_g": None if self.peak_shock_g is None else round(self.peak_shock_g, 3),
                "max_abs_roll_rad": round(self.max_roll_rad, 5), "max_abs_pitch_rad": round(self.max_pitch_rad, 5),
                "max_abs_heading_error_rad": None if self.max_heading_rad is None else round(self.max_heading_rad, 5),
                "holds": list(self.holds), "pauses": self.pauses, "telemetry_samples": self.samples}


def _max(a: float | None, b: float | None) -> float | None:
    if b is None or not math.isfinite(b):
        return a
    return abs(b) if a is None else max(a, abs(b))


@dataclass
class MissionTracker:
    """Feed it telemetry; :attr:`current` is the climb under way, or the last one."""

    current: MissionSummary | None = None
    _after_hold: bool = field(default=False, repr=False)  # the last climb ended held, nothing else since
    _last_phase: Phase | None = field(default=None, repr=False)

    def feed(self, t: Telemetry, steps: int | None = None, hold_note: str = "") -> MissionSummary | None:
        """One telemetry sample (``steps``: of the stairs sent; ``hold_note``: who or what held the
        robot, from the agent's events); returns the summary when the climb ended at this sample."""
        phase, last = t.phase, self._last_phase
        self._last_phase = phase
        c = self.current
        if c is None or not c.running:
            if phase not in fmt.CLIMBING:  # nothing under way and nothing starts
                if phase is not Phase.SAFE_HOLD:
                    self._after_hold = False
                return None
            if c is not None and self._after_hold:  # climbing on after the hold, not armed again
                c = replace(c, end_phase=None, hold_reason=HoldReason.NONE, hold_note="")
            else:  # the first sample of the climb (up to one sample period after its start)
                c = MissionSummary(direction=t.direction, started_s=t.stamp_s, duration_s=0.0, end_phase=None)
            self._after_hold = False
        c = replace(
            c, direction=c.direction or t.direction, duration_s=t.stamp_s - c.started_s,
            steps_passed=max(c.steps_passed, t.steps_passed), steps=steps if steps is not None else c.steps,
            distance_m=t.distance_m, peak_shock_g=_max(c.peak_shock_g, t.shock_g),
            max_roll_rad=max(c.max_roll_rad, abs(t.roll_rad)), max_pitch_rad=max(c.max_pitch_rad, abs(t.pitch_rad)),
            max_heading_rad=_max(c.max_heading_rad, t.heading_error_rad), samples=c.samples + 1,
        )
        if phase is Phase.PAUSED and last is not Phase.PAUSED:
            c = replace(c, pauses=c.pauses + 1)
        if phase in IN_CLIMB:
            self.current = c
            return None
        held = phase is Phase.SAFE_HOLD
        hold = fmt.hold_text(t.hold_reason) + (f" ({hold_note})" if hold_note else "")
        c = replace(c, end_phase=phase, hold_reason=t.hold_reason if held else HoldReason.NONE,
                    hold_note=hold_note if held else "", holds=c.holds + ((hold,) if held else ()))
        self._after_hold = held
        self.current = c
        return c


HOLD_SHOWN = 40  # characters of a hold (reason and who or what) in the panel; the record keeps it all


def _cut(text: str, n: int) -> str:
    return text if len(text) <= n else text[:n - 1] + "…"


def duration(seconds: float) -> str:
    """``41.5 s``; ``12.3 min`` from ten minutes."""
    return f"{seconds:.1f} s" if seconds < 600.0 else f"{seconds / 60.0:.1f} min"


def summary_lines(s: MissionSummary, compact: bool = False) -> list[str]:
    """The summary panel's lines (and, joined, the log's)."""
    way = fmt.direction_label(s.direction).lower()
    of = f"/{s.steps}" if s.steps is not None else ""
    shock = "—" if s.peak_shock_g is None else f"{s.peak_shock_g:.2f} g"
    heading = "—" if s.max_heading_rad is None else fmt.deg(s.max_heading_rad, signed=False)
    roll = fmt.deg(s.max_roll_rad, signed=False)
    holds = "; ".join(_cut(h, HOLD_SHOWN) for h in s.holds) if s.holds else "none"
    head = "THIS CLIMB" if s.running else "LAST CLIMB"
    if compact:
        return [f"{head} {way}: {s.result}",
                f"{duration(s.duration_s)} · steps {s.steps_passed}{of} · shock {shock}",
                f"roll ≤{roll} · heading ≤{heading}",
                f"holds {holds} · pauses {s.pauses}"]
    return [f"{head} ({way}): {s.result}",
            f"{duration(s.duration_s)} · steps {s.steps_passed}{of} · {fmt.metres(s.distance_m)} · peak shock {shock}"
            + ("" if s.peak_shock_g is not None else " (the robot reports none)"),
            f"max |roll| {roll} · max |heading error| {heading}",
            f"holds: {holds} · pauses: {s.pauses}"]


def summary_text(s: MissionSummary) -> str:
    """One line for the log: ``CLIMB SUMMARY (ascent): COMPLETED · 41.5 s · steps 4/4 · …``."""
    return "CLIMB SUMMARY " + " · ".join(summary_lines(s)).removeprefix("LAST CLIMB ")
