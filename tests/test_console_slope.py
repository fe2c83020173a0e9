"""On the flight: the heading error's text in every phase, and the warning for a manual turn there (plain pytest)."""

from __future__ import annotations

import math

from test_console_model import KENAF, telemetry

from console.slope import heading_text, on_slope, turn_warning
from shared.messages import Phase

TOL = KENAF.supervisor.level_tolerance
LIMIT = KENAF.failures.heading_limit  # 20°
THETA_S = math.radians(30.0)


def text(**kw) -> tuple[str, str]:
    stairs = kw.pop("stairs", THETA_S)
    return heading_text(telemetry(**kw), stairs, TOL, LIMIT)


def test_the_agents_heading_error_is_shown_in_manual_on_the_flight():
    words, style = text(phase=Phase.MANUAL, pitch_rad=THETA_S, heading_error_rad=math.radians(4.0))
    assert words == "+4.0° to the fall line (fails at ±20°)" and style == "bold cyan"


def test_the_heading_error_turns_yellow_then_red_towards_the_failure_limit():
    assert text(pitch_rad=THETA_S, heading_error_rad=math.radians(-11.0))[1] == "bold yellow"
    words, style = text(pitch_rad=THETA_S, heading_error_rad=math.radians(16.0))
    assert words.startswith("⚠ +16.0°") and style == "bold white on red"


def test_without_a_figure_the_console_says_why_instead_of_off_the_slope():
    # the old console said "— (off the slope)" at +30° in manual: the agent had no θs then
    assert text(pitch_rad=0.0)[0] == "— level: no flight to measure against"
    assert text(pitch_rad=THETA_S, stairs=None)[0] == "— not reported: the robot has no stairs [s]"
    assert text(pitch_rad=math.radians(12.0))[0] == "— not measurable: tilt 12.0° is not θs 30.0°"


def test_the_short_texts_fit_the_narrow_right_column():
    cases = [dict(pitch_rad=THETA_S, heading_error_rad=math.radians(-16.0)), dict(pitch_rad=0.0),
             dict(pitch_rad=THETA_S, stairs=None), dict(pitch_rad=math.radians(12.0))]
    for kw in cases:
        stairs = kw.pop("stairs", THETA_S)
        words, _style = heading_text(telemetry(**kw), stairs, TOL, LIMIT, compact=True)
        assert len(words) <= 26, words  # 34 cells less "heading "
    assert heading_text(telemetry(pitch_rad=THETA_S, heading_error_rad=0.1), THETA_S, TOL, LIMIT,
                        compact=True)[0] == "+5.7° (fails ±20°)"


def test_a_turn_is_dangerous_on_the_slope_only():
    assert turn_warning(telemetry(pitch_rad=0.01), TOL, LIMIT) == ""
    warning = turn_warning(telemetry(pitch_rad=THETA_S, heading_error_rad=math.radians(6.0)), TOL, LIMIT)
    assert warning.startswith("⚠ TURNING ON THE SLOPE: heading error +6.0°") and "±20°" in warning
    assert on_slope(telemetry(pitch_rad=0.0, roll_rad=math.radians(8.0)), TOL)  # across a slope, too
    assert on_slope(telemetry(pitch_rad=0.0, heading_error_rad=0.0), TOL)  # the agent says so
