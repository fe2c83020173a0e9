"""Ground-truth judges of the paper's four failure modes (§3.3), thresholds from
``robot.failures`` (and ``controller.h_max`` for the free fall).

Each judge raises one event when its condition becomes true and re-arms once
it is false again, so a long stall is one ``slipping`` event, not one per tick.

* slipping: over the last ``slip_window``, driven all the time (commanded mean
  track speed ≠ 0), the true progress along the driven direction is below
  ``slip_min_progress`` of the belt travel;
* falling_backward: pitch above ``backward_pitch_limit``, or, while driven
  uphill (forward), sliding back more than ``slide_back_distance`` from the
  furthest point reached in that drive;
* direction_error: |ϕ| above ``heading_limit``, or the lateral offset within
  ``lateral_margin`` of a side wall;
* excessive_shock: a free fall of the CoG higher than ``h_max``, or the 20 ms
  mean body acceleration above ``shock_limit``.
"""

from __future__ import annotations

import math
from collections import deque
from typing import NamedTuple

import msgspec

from shared.messages import FailureMode
from shared.profiles import RobotProfile
from shared.units import G_MPS2

DRIVEN_SPEED_MPS = 1e-3  # a commanded mean track speed below this is "not driven"
MIN_JUDGED_BELT_TRAVEL_M = 0.005  # below this belt travel in the window, slip is not judged
# The judges, in the order of FailureJudge.update's conditions: slip, pitch, slide back,
# heading, side wall, free fall, shock.
JUDGE_MODES: tuple[FailureMode, ...] = (
    "slipping",
    "falling_backward",
    "falling_backward",
    "direction_error",
    "direction_error",
    "excessive_shock",
    "excessive_shock",
)


class Failure(msgspec.Struct, frozen=True, kw_only=True):
    """One detected failure: its mode, the sensor time it began (s), what was seen."""

    mode: FailureMode
    t_s: float
    detail: str


class JudgeInput(NamedTuple):
    """One sensor period of truth, as the judges need it (SI)."""

    t: float
    commanded_speed: float  # mean of the (clamped) left/right commands, m/s
    belt_step: float  # belt travel in the fall-line plane this period, m (signed)
    progress_step: float  # true travel along body x this period, m (signed)
    pitch: float  # sagittal θp, rad
    heading: float  # ϕ, rad
    lateral: float  # y, m
    free_fall: float  # current drop while airborne, m
    accel_g: float  # filtered body acceleration, g


class FailureJudge:
    """The judges over a run; :meth:`update` once per sensor period, ``events`` the result."""

    def __init__(self, robot: RobotProfile, dt: float, half_free_width: float) -> None:
        f = robot.failures
        self.limits = f
        self.h_max = robot.controller.h_max
        self.shock_limit_g = f.shock_limit / G_MPS2
        self.wall_distance = max(0.0, half_free_width - f.lateral_margin)
        self.window = max(1, round(f.slip_window / dt))
        self._slip_share = f.slip_min_progress
        self._pitch_limit = f.backward_pitch_limit
        self._slide_limit = f.slide_back_distance
        self._heading_limit = f.heading_limit
        self._hist: deque[tuple[float, float, bool]] = deque()  # (|belt|, progress, driven) per period
        self._belt_sum = self._prog_sum = 0.0
        self._driven_count = 0
        self._progress = 0.0  # cumulative signed progress
        self._uphill_best: float | None = None
        self._active: tuple[bool, ...] = (False,) * len(JUDGE_MODES)
        self.events: list[Failure] = []

    def update(self, s: JudgeInput) -> None:
        self.judge(*s)

    def judge(self, t: float, commanded_speed: float, belt_step: float, progress_step: float, pitch: float,
              heading: float, lateral: float, free_fall: float, accel_g: float) -> None:
        """One sensor period (the fields of :class:`JudgeInput`, in order)."""
        driven = commanded_speed > DRIVEN_SPEED_MPS or commanded_speed < -DRIVEN_SPEED_MPS
        hist = self._hist
        belt, prog = abs(belt_step), progress_step * (1.0 if belt_step >= 0.0 else -1.0)
        hist.append((belt, prog, driven))
        self._belt_sum += belt
        self._prog_sum += prog
        self._driven_count += driven
        if len(hist) > self.window:
            b, p, d = hist.popleft()
            self._belt_sum -= b
            self._prog_sum -= p
            self._driven_count -= d
        progress = self._progress = self._progress + progress_step
        if commanded_speed > DRIVEN_SPEED_MPS:  # driven uphill (forward)
            best = self._uphill_best
            best = progress if best is None or progress > best else best
            self._uphill_best = best
            back = best - progress
        else:
            self._uphill_best, back = None, 0.0
        belt_sum = self._belt_sum
        conditions = (
            self._driven_count == self.window
            and belt_sum > MIN_JUDGED_BELT_TRAVEL_M
            and self._prog_sum < self._slip_share * belt_sum,
            pitch > self._pitch_limit,
            back > self._slide_limit,
            abs(heading) > self._heading_limit,
            abs(lateral) >= self.wall_distance,
            free_fall > self.h_max,
            accel_g > self.shock_limit_g,
        )
        if conditions == self._active:  # the usual tick: nothing starts
            return
        s = JudgeInput(t, commanded_speed, belt_step, progress_step, pitch, heading, lateral, free_fall, accel_g)
        for i, (now, was) in enumerate(zip(conditions, self._active)):
            if now and not was:
                self.events.append(Failure(mode=JUDGE_MODES[i], t_s=t, detail=self._detail(i, s, back)))
        self._active = conditions

    def _detail(self, judge: int, s: JudgeInput, back: float) -> str:
        f = self.limits
        if judge == 0:
            return (
                f"true travel {self._prog_sum * 1e3:.0f} mm for {self._belt_sum * 1e3:.0f} mm of belt "
                f"over {f.slip_window:g} s (limit {f.slip_min_progress * 100:.0f} %)"
            )
        if judge == 1:
            return f"pitch {math.degrees(s.pitch):.1f}° beyond {math.degrees(f.backward_pitch_limit):.1f}°"
        if judge == 2:
            return f"slid back {back * 1e3:.0f} mm while driven uphill (limit {f.slide_back_distance * 1e3:.0f} mm)"
        if judge == 3:
            return f"heading error {math.degrees(s.heading):.1f}° beyond ±{math.degrees(f.heading_limit):.1f}°"
        if judge == 4:
            return (
                f"lateral offset {s.lateral * 1e3:.0f} mm reaches the side-wall margin "
                f"(±{self.wall_distance * 1e3:.0f} mm)"
            )
        if judge == 5:
            return f"free fall {s.free_fall * 1e3:.0f} mm above h_max {self.h_max * 1e3:.0f} mm"
        return f"20 ms mean body acceleration {s.accel_g:.2f} g above {self.shock_limit_g:.2f} g"
