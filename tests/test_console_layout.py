"""The console's layouts at 80x24, 120x40 and 200x60 under Pilot, read off the screen as an operator sees it.

Each size shows every field of the stairs form, the pre-arm checks, the phase
banner with why the robot is in its phase, attitude, flippers, the supervisor,
and a footer with abort, help and quit; a bigger terminal gives the plots and
the log the rows (tests/console_screen.py: the screen as text, widgets' regions).
"""

from __future__ import annotations

import pytest
from console_screen import screen_rows, wholly_shown
from test_console_app import (  # noqa: F401  (the autouse fixtures: Pilot's idle threshold, the state dir)
    ME,
    FakeRobot,
    app_on,
    pilot_idle_threshold,
    state_home,
    telemetry,
    until,
)

from shared.messages import Direction, EventKind, HoldReason, Phase, SupervisorState

pytestmark = pytest.mark.live

SIZES = [(80, 24), (120, 40), (200, 60)]


@pytest.fixture
def robot(zenoh_pair):
    fake = FakeRobot(zenoh_pair[0])
    yield fake
    fake.close()
FORM = {"incline": "30", "pitch": "200", "steps": "4"}
# what must be on screen at every size: (widget id, words the screen must show)
ALWAYS_SHOWN = ["link", "banner", "result", "preset", "incline", "pitch", "steps", "direction", "preview", "arm",
                "checks", "attitude", "flippers", "progress", "supervisor", "manual", "log", "keys"]


def shown(app, ids) -> list[str]:
    main = app.screen_stack[0]
    return [i for i in ids if not wholly_shown(main.query_one(f"#{i}"))]


async def settled(pilot, app, condition=lambda: True) -> str:
    """Wait for telemetry, two redraws and ``condition``; the screen as text."""
    await until(pilot, lambda: app.view.telemetry is not None and condition(), "telemetry", timeout_s=10.0)
    await pilot.pause(0.3)
    return "\n".join(screen_rows(app))


@pytest.mark.parametrize("size", SIZES, ids=lambda s: f"{s[0]}x{s[1]}")
async def test_every_piece_the_operator_needs_is_on_screen(zenoh_pair, robot, size):
    app = app_on(zenoh_pair, initial_form=FORM)
    async with app.run_test(size=size) as pilot:
        text = await settled(pilot, app)
        assert shown(app, ALWAYS_SHOWN) == []
        for words in ("stairs", "incline θs", "pitch p", "steps n", "direction", "ascend", "descend", "PLAN",
                      "PRE-ARM CHECKS", "ARM [a]", "IDLE", "pitch", "roll", "heading", "front", "rear",
                      "tracks", "supervisor OK", "manual", "F9/^X", "ABORT", "? ", "help", "^q", "quit"):
            assert words in text, (words, text)
        for check in ("link", "control", "phase", "supervisor", "level", "stairs", "plan"):
            assert f"✔ {check}" in text or f"✘ {check}" in text, check
        rows = screen_rows(app)
        assert "F9/^X" in rows[-1] and "quit" in rows[-1]  # the footer is the last row, never cut


@pytest.mark.parametrize("size", SIZES, ids=lambda s: f"{s[0]}x{s[1]}")
async def test_the_banner_says_who_paused_and_what_held(zenoh_pair, robot, size):
    robot.state = telemetry(phase=Phase.PAUSED, direction=Direction.ASCEND, armed=True)
    app = app_on(zenoh_pair, initial_form=FORM)
    async with app.run_test(size=size) as pilot:
        await settled(pilot, app)  # subscribed: the events reach this console
        robot.event(EventKind.PHASE, "normal_climbing_up → paused: paused by op-b")
        text = await settled(pilot, app, lambda: "op-b" in app.screen_stack[0].query_one("#banner").shown_text)
        assert "PAUSED" in text and "paused by op-b" in text
        robot.state = telemetry(phase=Phase.SAFE_HOLD, direction=Direction.ASCEND, supervisor=SupervisorState.HOLD,
                                hold_reason=HoldReason.ABORT)
        robot.event(EventKind.HOLD, "safe hold: abort (operator abort by op-b)", "abort")
        text = await settled(pilot, app, lambda: "SAFE HOLD" in app.screen_stack[0].query_one("#banner").shown_text)
        banner = [row for row in screen_rows(app) if "SAFE HOLD" in row and "ABORT" in row]
        assert banner and "operator abort by op-b" in text, text
        assert "reset" in screen_rows(app)[-1]  # the footer offers what the hold allows


async def test_our_own_abort_is_named_in_the_banner(zenoh_pair, robot):
    robot.state = telemetry(phase=Phase.NORMAL_CLIMBING_UP, direction=Direction.ASCEND, armed=True)
    robot.after["abort"] = telemetry(phase=Phase.SAFE_HOLD, direction=Direction.ASCEND,
                                     supervisor=SupervisorState.HOLD, hold_reason=HoldReason.ABORT)
    app = app_on(zenoh_pair, initial_form=FORM)
    async with app.run_test(size=(80, 24)) as pilot:
        await settled(pilot, app)
        await pilot.press("f9")
        text = await settled(pilot, app, lambda: "by you" in app.screen_stack[0].query_one("#banner").shown_text)
        assert f"by you ({ME})" in text


async def test_a_bigger_terminal_gives_the_plots_and_the_log_the_rows(zenoh_pair, robot):
    heights = {}
    for size in ((120, 40), (200, 60)):
        app = app_on(zenoh_pair, initial_form=FORM)
        async with app.run_test(size=size) as pilot:
            await settled(pilot, app)
            main = app.screen_stack[0]
            plot, log, keys = (main.query_one(s) for s in ("#spark-pitch_rad", "#log", "#keys"))
            assert wholly_shown(plot) and log.region.bottom == keys.region.y == size[1] - 1  # nothing left over
            heights[size] = plot.region.height, log.region.height
    (plot_s, log_s), (plot_l, log_l) = heights[(120, 40)], heights[(200, 60)]
    assert plot_l >= 2 * plot_s and log_l > log_s + 10


async def test_80x24_has_no_room_for_plots_and_says_the_plan_in_one_line(zenoh_pair, robot):
    app = app_on(zenoh_pair, initial_form=FORM)
    async with app.run_test(size=(80, 24)) as pilot:
        text = await settled(pilot, app)
        main = app.screen_stack[0]
        assert not main.query_one("#plots").display
        assert main.query_one("#preview").region.height == 1 and "FEASIBLE to ascend" in text
