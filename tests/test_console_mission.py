"""The climb as the console saw it: figures from telemetry, and the summary when it ends (plain pytest)."""

from __future__ import annotations

import math

from test_console_model import telemetry

from console.mission import MissionTracker, summary_lines, summary_text
from shared.messages import Direction, HoldReason, Phase, SupervisorState

DEG = math.radians
UP = Direction.ASCEND


def feed(tracker: MissionTracker, samples: list[dict], steps: int | None = 4, note: str = ""):
    ended = []
    for k, kw in enumerate(samples):
        kw = {"seq": k + 1, "stamp_s": 100.0 + k, "direction": UP, **kw}
        out = tracker.feed(telemetry(**kw), steps, note)
        if out is not None:
            ended.append(out)
    return ended


def test_a_completed_ascent_has_its_duration_peaks_and_no_holds():
    tracker = MissionTracker()
    ended = feed(tracker, [
        dict(phase=Phase.ARMED),  # armed is not yet the climb
        dict(phase=Phase.PITCH_UP_ASCEND, shock_g=0.2, pitch_rad=DEG(10)),
        dict(phase=Phase.NORMAL_CLIMBING_UP, shock_g=0.4, roll_rad=DEG(-3.0), heading_error_rad=DEG(-2.5),
             steps_passed=2, pitch_rad=DEG(30)),
        dict(phase=Phase.PAUSED, shock_g=None),
        dict(phase=Phase.PAUSED),
        dict(phase=Phase.NORMAL_CLIMBING_UP, heading_error_rad=DEG(1.0), steps_passed=3),
        dict(phase=Phase.PITCH_DOWN_ASCEND, shock_g=0.61, roll_rad=DEG(1.0), heading_error_rad=None, steps_passed=4),
        dict(phase=Phase.COMPLETED, steps_passed=4, distance_m=1.6),
        dict(phase=Phase.IDLE),
    ])
    assert len(ended) == 1
    s = ended[0]
    assert s.result == "COMPLETED" and s.direction is UP and s.duration_s == 6.0
    assert s.peak_shock_g == 0.61 and math.isclose(math.degrees(s.max_roll_rad), 3.0)
    assert math.isclose(math.degrees(s.max_heading_rad), 2.5) and s.pauses == 1 and s.holds == ()
    assert (s.steps_passed, s.steps, s.distance_m) == (4, 4, 1.6)
    assert tracker.current is s  # the last climb stays on show at rest
    lines = summary_lines(s)
    assert lines == ["LAST CLIMB (ascent): COMPLETED", "6.0 s · steps 4/4 · 1.60 m · peak shock 0.61 g",
                     "max |roll| 3.0° · max |heading error| 2.5°", "holds: none · pauses: 1"]
    assert all(len(line) <= 56 for line in lines)  # the right column at 120 columns
    assert summary_text(s).startswith("CLIMB SUMMARY (ascent): COMPLETED")
    assert s.record()["peak_shock_g"] == 0.61 and s.record()["result"] == "COMPLETED"


def test_a_hold_ends_the_climb_with_its_reason_and_who():
    tracker = MissionTracker()
    [s] = feed(tracker, [
        dict(phase=Phase.NORMAL_CLIMBING_UP),
        dict(phase=Phase.SAFE_HOLD, supervisor=SupervisorState.HOLD, hold_reason=HoldReason.ABORT),
        dict(phase=Phase.SAFE_HOLD, supervisor=SupervisorState.HOLD, hold_reason=HoldReason.ABORT),
    ], note="operator abort by op-b")
    assert s.result == "SAFE HOLD: abort" and s.holds == ("abort (operator abort by op-b)",)
    assert "holds: abort (operator abort by op-b)" in summary_lines(s)[3]
    assert s.peak_shock_g is None and "(the robot reports none)" in summary_lines(s)[1]
    assert s.max_heading_rad is None and "max |heading error| —" in summary_lines(s)[2]
    long = "sensor stale (newest sensor frame is 0.017 s old (limit 0.015 s))"
    [s] = feed(MissionTracker(), [dict(phase=Phase.NORMAL_CLIMBING_UP),
                                  dict(phase=Phase.SAFE_HOLD, hold_reason=HoldReason.SENSOR_STALE)],
               note=long.removeprefix("sensor stale (")[:-1])
    assert s.holds == (long,) and s.record()["holds"] == [long]  # all of it kept
    assert summary_lines(s)[3] == "holds: sensor stale (newest sensor frame is 0.… · pauses: 0"


def test_climbing_on_after_a_hold_is_the_same_climb_and_a_new_arm_is_a_new_one():
    tracker = MissionTracker()
    held = dict(phase=Phase.SAFE_HOLD, supervisor=SupervisorState.HOLD, hold_reason=HoldReason.SENSOR_STALE)
    ended = feed(tracker, [dict(phase=Phase.NORMAL_CLIMBING_UP), held,
                           dict(phase=Phase.NORMAL_CLIMBING_UP), dict(phase=Phase.COMPLETED)])
    assert [e.result for e in ended] == ["SAFE HOLD: sensor stale", "COMPLETED"]
    assert ended[1].holds == ("sensor stale",) and ended[1].started_s == ended[0].started_s
    ended = feed(tracker, [held, dict(phase=Phase.IDLE), dict(phase=Phase.ARMED),
                           dict(phase=Phase.PITCH_UP_ASCEND), dict(phase=Phase.COMPLETED)])
    assert len(ended) == 1 and ended[0].holds == () and ended[0].duration_s == 1.0


def test_the_running_climb_shows_its_figures_so_far():
    tracker = MissionTracker()
    feed(tracker, [dict(phase=Phase.PITCH_UP_ASCEND, shock_g=0.3), dict(phase=Phase.NORMAL_CLIMBING_UP)])
    s = tracker.current
    assert s.running and s.result == "CLIMBING"
    compact = summary_lines(s, compact=True)
    assert compact[0] == "THIS CLIMB ascent: CLIMBING" and all(len(line) <= 34 for line in compact)
