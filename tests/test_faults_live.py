"""Faults that must never strand the robot, live: real processes on loopback, every time bound
asserted from stamps on one clock (this machine's monotonic clock, which the agent, the client
library and this test all read). Issue 12, "Live fault tests"."""

from __future__ import annotations

import argparse

import pytest
from live_stall import rerun_on_stall, scheduling_holds_in_text, stall_explains

from robot_agent.mission.faults import AgentStall
from robot_agent.mission.live import run_live
from robot_agent.mission.lockstep import MissionConfig
from robot_agent.node.watchdog import CHECK_PERIOD_S, TIMEOUT_S as WATCHDOG_S
from shared.messages import Direction
from shared.proc import free_port
from shared.profiles import load_robot, load_stairs

pytestmark = [pytest.mark.live]
ROBOT = load_robot("kenaf")
STAIRS = load_stairs("paper-30-200")
SAFE_WITHIN_S = 0.2  # the issue: safe outputs at the driver within 200 ms of a stalled tick


def mission_args(port: int) -> argparse.Namespace:
    return argparse.Namespace(robot_id=None, zenoh_config=None, zenoh_port=port, rerun="off", robot="kenaf",
                              stairs=STAIRS.name, ros2=False, mcap=None)


# ---------------------------------------------------------------- agent stalls: the watchdog


@rerun_on_stall
@pytest.mark.parametrize("stall_s", [0.3, 0.6])
def test_an_agent_stall_gets_safe_outputs_to_the_driver_within_200_ms_and_latches(stall_s):
    """``mission --live --inject agent_stall@T:S``: the agent's loop sleeps S s (SIGUSR1), its
    watchdog thread runs on. Both times on this process's clock: the signal going out, and the
    arrival of the first actuator command with both tracks stopped (this process is a peer on
    the same loopback as the driver)."""
    cfg = MissionConfig(ROBOT, STAIRS, Direction.ASCEND, timeout_s=6.0, faults=(AgentStall(2.0, stall_s),),
                        hold_linger_s=0.5)
    r = run_live(mission_args(free_port()), cfg)
    (stall,) = r.injected
    print(f"stall {stall_s} s: safe command at the driver {stall['safe_after_ms']} ms after the signal; "
          f"holds {r.holds}; pauses {r.pauses}")
    with stall_explains(lambda: [h["text"] for h in r.holds if "watchdog" not in h["text"]]
                        + scheduling_holds_in_text(" ".join(f"paused: {p['reason']}" for p in r.pauses))):
        assert stall["kind"] == "agent_stall" and stall["safe_after_ms"] is not None
        # the watchdog's own bound (timeout + one check) is below the issue's, and the test holds to both
        assert stall["safe_after_ms"] <= (WATCHDOG_S + CHECK_PERIOD_S) * 1000.0 + 20.0
        assert stall["safe_after_ms"] <= SAFE_WITHIN_S * 1000.0
        assert r.outcome == "aborted" and [h["reason"] for h in r.holds] == ["loop_overrun"], r.reason
        hold = r.holds[0]
        assert "watchdog" in hold["text"] and hold["phase"] == "pitch_up_ascend"
        # latched when the loop came back: about the stall after the signal, not before it
        assert stall["t_s"] + stall_s - 0.05 <= hold["t_s"] <= stall["t_s"] + stall_s + 0.25

