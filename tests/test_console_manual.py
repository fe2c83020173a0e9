"""Manual drive's deadman, counted in key presses and ticks (no wall clock)."""

from __future__ import annotations

import math

import pytest

from console.manual import DEADMAN_FIRST_HOLD_S, DEADMAN_HOLD_S, RELEASED, Deadman, ManualDrive, ManualRates
from shared.profiles import load_robot

KENAF = load_robot("kenaf")
TICK_S = 0.05  # the console's 20 Hz timer
REPEAT_S = 0.033  # a keyboard repeating at 30 Hz


def ticks(start_s: float, end_s: float) -> list[float]:
    n = round((end_s - start_s) / TICK_S)
    return [start_s + i * TICK_S for i in range(n + 1)]


def test_one_tap_holds_only_for_the_first_hold_time():
    d = Deadman()
    d.press(0.0)
    assert d.held(DEADMAN_FIRST_HOLD_S - 1e-6) and not d.held(DEADMAN_FIRST_HOLD_S + 1e-6)


def test_a_held_key_keeps_the_deadman_and_letting_go_drops_it_within_the_repeat_hold():
    d = Deadman()
    presses = [0.5 + i * REPEAT_S for i in range(60)]  # the keyboard starts repeating 0.5 s after the press
    d.press(0.0)
    for t in presses:
        d.press(t)
    last = presses[-1]
    assert all(d.held(t) for t in ticks(0.0, last))  # never dropped while the key repeats
    after = [t for t in ticks(last, last + 1.0) if not d.held(t)]
    assert after and after[0] - last <= DEADMAN_HOLD_S + TICK_S + 1e-9  # stopped within one tick of the hold


def test_holds_must_be_positive_and_the_first_at_least_the_repeat_one():
    with pytest.raises(ValueError):
        Deadman(hold_s=0.5, first_hold_s=0.3)
    with pytest.raises(ValueError):
        Deadman(hold_s=0.0)


def test_each_key_drives_its_own_axis_at_the_profiles_manual_rates():
    drive = ManualDrive(ManualRates.for_robot(KENAF))
    drive.press("up", 0.0)
    sp = drive.setpoint(0.0)
    assert sp.deadman and sp.speed_mps == pytest.approx(0.1) and sp.yaw_rate_radps == 0.0
    drive.press("left", 0.1)
    sp = drive.setpoint(0.1)
    assert sp.speed_mps == 0.0 and sp.yaw_rate_radps > 0
    assert sp.yaw_rate_radps == pytest.approx(0.5 * KENAF.tracks.max_yaw_rate)
    drive.press("k", 0.2)  # front flippers down
    sp = drive.setpoint(0.2)
    assert sp.flipper_front_rate_radps == pytest.approx(-0.5 * KENAF.flippers.max_rate)
    assert math.isclose(math.degrees(-sp.flipper_front_rate_radps), 30.0)  # half of Kenaf's 60°/s
    drive.press("o", 0.3)
    assert drive.setpoint(0.3).flipper_rear_rate_radps > 0 and drive.setpoint(0.3).flipper_front_rate_radps == 0


def test_another_key_starts_a_new_run_and_release_stops_at_once():
    drive = ManualDrive(ManualRates.for_robot(KENAF))
    drive.press("up", 0.0)
    drive.press("up", 0.03)  # a repeat: now only the short hold
    assert not drive.setpoint(0.03 + DEADMAN_HOLD_S + 0.01).deadman
    drive.press("down", 1.0)
    assert drive.setpoint(1.0 + DEADMAN_HOLD_S + 0.01).speed_mps < 0  # first press of a new key: the long hold
    drive.release()
    assert drive.setpoint(1.01) == RELEASED
