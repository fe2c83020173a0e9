"""Shock from the IMU (robot_agent/estimation/shock.py): frames made here, then a whole mission against the
simulator's ground-truth judge."""

from __future__ import annotations

import math

import pytest

from robot_agent.core import agent_core
from robot_agent.estimation.shock import PEAK_HOLD_S, ShockMeter
from robot_agent.estimation.tilt import up_in_body
from robot_agent.mission.lockstep import MissionConfig, run_mission
from shared.messages import Direction
from shared.profiles import load_robot, load_stairs
from shared.units import G_MPS2

RATE = 200.0
DT = 1.0 / RATE


def at_rest(pitch: float = 0.0, roll: float = 0.0) -> tuple[float, float, float]:
    gx, gy, gz = up_in_body(pitch, roll)
    return G_MPS2 * gx, G_MPS2 * gy, G_MPS2 * gz


def test_a_robot_at_rest_feels_no_shock_level_or_on_the_flight():
    for pitch, roll in ((0.0, 0.0), (math.radians(30.0), math.radians(-4.0))):
        meter = ShockMeter(RATE)
        for k in range(50):
            meter.update(k * DT, at_rest(pitch, roll), pitch, roll)
        assert meter.value == pytest.approx(0.0, abs=1e-9) and meter.peak == pytest.approx(0.0, abs=1e-9)


def test_free_fall_reads_one_g_once_the_20_ms_window_is_full():
    meter = ShockMeter(RATE)
    for k in range(4):  # 20 ms at 200 Hz
        meter.update(k * DT, (0.0, 0.0, 0.0), 0.0, 0.0)
    assert meter.value == pytest.approx(1.0)


def test_a_one_frame_knock_is_averaged_over_20_ms_and_its_peak_held_half_a_second():
    meter = ShockMeter(RATE)
    t = 0.0
    for _ in range(10):
        meter.update(t, at_rest(), 0.0, 0.0)
        t += DT
    knock = (8.0 * G_MPS2, 0.0, G_MPS2)  # 8 g forward for one 5 ms frame
    meter.update(t, knock, 0.0, 0.0)
    assert meter.value == pytest.approx(2.0)  # 8 g over 1 of 4 frames
    last_in_window = t + 3 * DT  # the knock stays in the 20 ms mean for 4 frames
    while t < last_in_window + PEAK_HOLD_S - DT:
        t += DT
        meter.update(t, at_rest(), 0.0, 0.0)
    assert meter.value == pytest.approx(0.0, abs=1e-9) and meter.peak == pytest.approx(2.0)
    t += 2 * DT
    meter.update(t, at_rest(), 0.0, 0.0)
    assert meter.peak == pytest.approx(0.0, abs=1e-9)  # gone once older than the hold


def test_the_agents_shock_follows_the_ground_truth_judge_on_a_hard_landing(monkeypatch):
    # no shock mitigation: the paper's baseline lands hard at the top of the flight (the judge sees > 2 g)
    seen: list[float] = []
    step = agent_core.AgentCore.step

    def recording(self, *args, **kwargs):
        out = step(self, *args, **kwargs)
        seen.append(self.telemetry().shock_g or 0.0)
        return out

    monkeypatch.setattr(agent_core.AgentCore, "step", recording)
    for mitigation in (True, False):
        seen.clear()
        r = run_mission(MissionConfig(robot=load_robot("kenaf"), stairs=load_stairs("paper-30-200"),
                                      direction=Direction.ASCEND, seed=1, shock_mitigation=mitigation))
        assert max(seen) == pytest.approx(r.peak_accel_g, rel=0.15), mitigation
