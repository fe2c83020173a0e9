"""The pure parts of the layouts: what the footer offers in each state, fitting it in the width, the banner's
reasons, the short pre-arm texts, the stair presets (plain pytest)."""

from __future__ import annotations

from test_console_model import ME, ready, telemetry

from console import layout
from console.banner import PhaseNotes, hold_note, phase_why
from console.model import prearm_checks
from console.offer import label, offered
from console.presets import Preset, matching, stair_presets
from shared.messages import Direction, Event, EventKind, HoldReason, Phase, SupervisorState

ACTIONS = ("app.arm", "app.send_stairs", "app.toggle_direction", "app.control", "app.pause", "app.resume",
           "app.reset", "app.manual", "app.next_robot", "app.drive('up')")


def offers(view, robots: int = 1) -> set[str]:
    return {a.removeprefix("app.").split("(")[0] for a in ACTIONS if offered(a, view, robots)}


def test_at_rest_and_ready_the_footer_offers_arming_and_what_may_change_the_stairs():
    assert offers(ready()) == {"arm", "send_stairs", "toggle_direction", "control", "manual"}
    assert label("app.control", "control", ready()) == "release control"
    assert label("app.control", "control", ready(), compact=True) == "release ctl"


def test_without_control_only_taking_it_and_the_form_are_offered():
    v = ready(telemetry=telemetry(controller=""))
    assert offers(v) == {"control", "toggle_direction"}
    assert label("app.control", "control", v) == "take control"


def test_climbing_offers_pause_and_manual_only_and_a_pause_offers_resume():
    climbing = ready(telemetry=telemetry(phase=Phase.NORMAL_CLIMBING_UP, direction=Direction.ASCEND))
    assert offers(climbing) == {"pause", "control", "manual"}
    paused = ready(telemetry=telemetry(phase=Phase.PAUSED, direction=Direction.ASCEND))
    assert offers(paused) == {"resume", "control", "manual"}


def test_a_hold_offers_reset_and_not_manual():
    held = ready(telemetry=telemetry(phase=Phase.SAFE_HOLD, supervisor=SupervisorState.HOLD,
                                     hold_reason=HoldReason.ABORT))
    assert offers(held) == {"reset", "control"}


def test_armed_offers_start_and_manual_drive_offers_the_drive_keys():
    armed = ready(telemetry=telemetry(phase=Phase.ARMED, direction=Direction.ASCEND))
    assert "arm" in offers(armed) and label("app.arm", "arm", armed) == "start"
    manual = ready(telemetry=telemetry(phase=Phase.MANUAL, manual=True))
    assert {"drive", "manual"} <= offers(manual) and label("app.manual", "manual", manual) == "manual off"


def test_an_observer_and_a_stale_link_are_offered_nothing_that_moves():
    assert offers(ready(observer=True)) == set()
    assert offers(ready(age_s=0.9)) == {"toggle_direction"}


def test_next_robot_only_with_several_alive_and_unknown_actions_as_declared():
    assert "next_robot" in offers(ready(telemetry=telemetry(controller="")), robots=2)
    assert "next_robot" not in offers(ready(), robots=2)  # release control first
    assert offered("app.something_new", ready()) and offered("app.abort", ready(robot_id=None))


def test_fit_keeps_abort_help_and_quit_and_as_many_keys_between_as_fit():
    items = ["ABORT", "aaaa", "bbbbbbbbbb", "cc", "help", "quit"]
    assert layout.fit(items, 100, 1, 2) == [0, 1, 2, 3, 4, 5]
    assert layout.fit(items, 27, 1, 2, sep=" ") == [0, 1, 3, 4, 5]  # bbbbbbbbbb does not fit, cc does
    assert layout.fit(items, 5, 1, 2) == [0, 4, 5]  # never fewer than the kept ones


def test_layout_breakpoints():
    assert layout.compact(80, 24) and layout.compact(120, 24) and layout.compact(80, 40)
    assert not layout.compact(120, 40) and not layout.compact(200, 60)


def test_the_short_prearm_texts_fit_a_narrow_column():
    views = [ready(), ready(telemetry=telemetry(controller="")), ready(sent=None), ready(age_s=3.0),
             ready(telemetry=telemetry(pitch_rad=0.2)), ready(observer=True),
             ready(telemetry=telemetry(phase=Phase.SAFE_HOLD, supervisor=SupervisorState.HOLD,
                                       hold_reason=HoldReason.HEARTBEAT_LOST))]
    for v in views:
        for c in prearm_checks(v):
            assert len(c.brief) <= 26, c  # 43 columns: 1 of border, 2 of padding, 3 of mark, 11 of name


def event(kind: EventKind, text: str, phase: Phase, code: str = "") -> Event:
    return Event(robot_id="r1", seq=1, stamp_s=1.0, kind=kind, phase=phase, text=text, code=code)


def test_the_banner_reason_comes_from_the_agents_events():
    assert phase_why("normal_climbing_up → paused: paused by op-b") == "paused by op-b"
    assert hold_note("safe hold: abort (operator abort by op-b)", "abort") == "operator abort by op-b"
    assert hold_note("safe hold: sensor_stale (15 ms)", "abort") == "sensor_stale (15 ms)"
    notes = PhaseNotes(ME)
    notes.on_event(event(EventKind.PHASE, "normal_climbing_up → paused: paused by op-b", Phase.PAUSED))
    assert notes.for_phase(Phase.PAUSED) == "paused by op-b" and notes.for_phase(Phase.IDLE) == ""
    notes.on_event(event(EventKind.HOLD, "safe hold: abort (operator abort by op-b)", Phase.PAUSED, "abort"))
    notes.on_event(event(EventKind.PHASE, "paused → safe_hold: abort", Phase.SAFE_HOLD, "abort"))
    assert notes.for_phase(Phase.SAFE_HOLD, HoldReason.ABORT) == "operator abort by op-b"  # the hold said more


def test_our_own_abort_is_named_until_the_robot_leaves_the_hold():
    notes = PhaseNotes(ME)
    notes.on_own_abort()
    notes.saw(Phase.NORMAL_CLIMBING_UP)  # our Ack may come before telemetry shows the hold
    assert notes.for_phase(Phase.SAFE_HOLD, HoldReason.ABORT) == f"by you ({ME})"
    notes.on_event(event(EventKind.HOLD, "safe hold: abort (operator abort)", Phase.SAFE_HOLD, "abort"))
    notes.saw(Phase.SAFE_HOLD)
    assert notes.for_phase(Phase.SAFE_HOLD, HoldReason.ABORT) == f"operator abort · by you ({ME})"
    notes.saw(Phase.IDLE)  # reset
    notes.on_event(event(EventKind.HOLD, "safe hold: abort (operator abort by op-b)", Phase.SAFE_HOLD, "abort"))
    assert notes.for_phase(Phase.SAFE_HOLD, HoldReason.ABORT) == "operator abort by op-b"


def test_every_stair_profile_is_a_preset_and_fills_the_form_as_typed():
    presets = stair_presets()
    assert {p.name for p in presets} >= {"paper-30-200", "paper-30-300", "paper-45-200"}
    paper = next(p for p in presets if p.name == "paper-30-200")
    assert paper.texts() == {"incline": "30", "pitch": "200", "steps": "4"}
    assert paper.label == "paper-30-200 · 30°, 200 mm, 4 steps"
    assert matching(presets, {"incline": "30.0", "pitch": "200", "steps": "4"}) == paper
    assert matching(presets, {"incline": "31", "pitch": "200", "steps": "4"}) is None
    assert matching(presets, {"incline": "x", "pitch": "200", "steps": "4"}) is None
    assert matching([Preset("flat", 15.0, 120.5, 2)], {"incline": "15", "pitch": "120.5", "steps": "2"}).name == "flat"


def test_the_help_fits_an_80_column_terminal():
    import re

    from console.screens.help import HELP_TEXT

    # 80 columns less the box's border and padding; markup tags take no room
    assert max(len(re.sub(r"\[/?[a-z ]*\]", "", line)) for line in HELP_TEXT.splitlines()) <= 76
