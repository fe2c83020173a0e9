"""``stairpilot bench stress``: its flags, its figures and its busy processes (the live missions
themselves are the mission --live machinery's, tested there; here one_mission is replaced)."""

from __future__ import annotations

import json
import os

import pytest

from robot_agent.bench import stress
from shared.cli import main


@pytest.mark.parametrize(("flags", "words"), [
    (["--busy", "x"], "--busy 'x' is not allowed; expected a whole number from 0 to 64"),
    (["--busy", "-1"], "--busy '-1' is not allowed; expected a whole number from 0 to 64"),
    (["--busy", "65"], "from 0 to 64"),
    (["--missions", "0"], "--missions '0' is not allowed; expected a whole number from 1 to 1000"),
    (["--missions", "2.5"], "--missions '2.5' is not allowed"),
])
def test_bad_flags_exit_2_with_one_line(flags, words, capsys):
    assert main(["bench", "stress", *flags]) == 2
    err = capsys.readouterr().err
    assert words in err and len(err.strip().splitlines()) == 1


def canned(outcomes):
    rows = iter(outcomes)

    def one_mission(robot, robot_arg, stairs, stairs_arg, seed):
        outcome, pauses, holds = next(rows)
        return {"seed": seed, "outcome": outcome, "reason": "", "duration_s": 37.5,
                "pauses": [{"reason": p, "duration_s": 0.03} for p in pauses],
                "holds": [{"reason": h, "phase": "normal_climbing_up", "text": f"safe hold: {h}"} for h in holds],
                "failures": [], "wall_s": 40.0}

    return one_mission


def pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def test_the_figures_count_completed_missions_pauses_and_latched_holds_and_the_busy_processes_go(monkeypatch):
    monkeypatch.setattr(stress, "one_mission", canned([
        ("completed", ["sensor_gap", "sensor_gap"], []),
        ("aborted", ["loop_overrun"], ["sensor_stale"]),
        ("completed", [], []),
    ]))
    seen: list[int] = []
    real_start = stress.start_busy

    def start_busy(stack, n):
        spinners = real_start(stack, n)
        seen.extend(s.pid for s in spinners)
        assert all(pid_alive(p) for p in seen)
        return spinners

    monkeypatch.setattr(stress, "start_busy", start_busy)
    out = stress.run("kenaf", "paper-30-200", busy=2, missions=3, say=lambda _line: None)
    assert len(seen) == 2 and not any(pid_alive(p) for p in seen), "the busy processes are stopped by their ids"
    assert out["completed"] == 2 and out["completed_without_hold"] == 2 and out["missions_with_a_latched_hold"] == 1
    assert out["holds"] == {"sensor_stale": 1} and out["pauses"] == {"sensor_gap": 2, "loop_overrun": 1}
    assert out["pauses_total"] == 3 and out["acceptance"] is False  # 2 of 3 completed with no latched hold
    assert out["machine"]["nproc"] == os.cpu_count()
    text = out["text"]
    assert "completed 2/3 (2 without a hold); latched holds: 1 sensor_stale; pauses: 3 (2 sensor_gap, " \
           "1 loop_overrun)" in text and "acceptance (≥ 90% of the missions completed with no latched hold): NO" in text
    assert "sensor_stale in normal_climbing_up" in text
    json.dumps({k: v for k, v in out.items() if k != "text"})  # the --json output is JSON


@pytest.mark.parametrize(("last", "accepted"), [(("aborted", [], ["sensor_stale"]), True),
                                               (("completed", [], []), True)])
def test_nine_of_ten_completed_without_a_latched_hold_is_the_acceptance(monkeypatch, last, accepted):
    monkeypatch.setattr(stress, "one_mission", canned([("completed", [], [])] * 9 + [last]))
    out = stress.run("kenaf", "paper-30-200", busy=0, missions=10, say=lambda _line: None)
    assert out["completed_without_hold"] >= 9 and out["acceptance"] is accepted


def test_eight_of_ten_is_not(monkeypatch):
    monkeypatch.setattr(stress, "one_mission", canned([("completed", [], [])] * 8 + [("aborted", [], ["abort"])] * 2))
    assert stress.run("kenaf", "paper-30-200", busy=0, missions=10, say=lambda _line: None)["acceptance"] is False
