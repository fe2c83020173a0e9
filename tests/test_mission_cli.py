"""``stairpilot mission`` as a user runs it: exit codes, JSON keys, one-line refusals."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from robot_agent.mission.lockstep import FAULT_KEYS, RESULT_KEYS
from shared.cli import main


def cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "shared.cli", "mission", *args], capture_output=True, text=True,
                          timeout=300, check=False)


def test_a_paper_mission_completes_with_exit_0_and_exactly_the_json_keys():
    out = cli("--robot", "kenaf", "--stairs", "paper-30-200", "--direction", "descend", "--json", "--seed", "1")
    assert out.returncode == 0, out.stdout + out.stderr
    result = json.loads(out.stdout)
    assert tuple(result) == RESULT_KEYS
    assert result["outcome"] == "completed" and result["failures"] == []
    assert [p["phase"] for p in result["phases"]][-1] == "completed"
    assert result["realtime_factor"] > 1.0


@pytest.mark.parametrize("args,words", [
    (["--incline", "30", "--pitch", "400", "--steps", "4"], "breaks L >= 2p"),
    (["--incline", "60", "--pitch", "200", "--steps", "4"], "outside this robot's range 15.0° to 50.0°"),
])
def test_stairs_the_plan_refuses_exit_2_with_the_reason(args, words, capsys):
    code = main(["mission", "--direction", "ascend", *args, "--json"])
    assert code == 2
    result = json.loads(capsys.readouterr().out)
    assert result["outcome"] == "refused" and words in result["reason"]
    code = main(["mission", "--direction", "ascend", *args])
    out = capsys.readouterr().out
    assert code == 2 and "REFUSED" in out and words in out


@pytest.mark.parametrize("args,words", [
    (["--incline", "30", "--pitch", "200", "--steps", "0"], "'steps' = 0 is not allowed"),
    (["--incline", "thirty", "--pitch", "200", "--steps", "4"], "--incline must be a number of degrees"),
    (["--incline", "30", "--pitch", "2e", "--steps", "4"], "--pitch must be a number of millimetres"),
    (["--incline", "30", "--pitch", "200", "--steps", "four"], "--steps must be a whole number"),
    (["--incline", "nan", "--pitch", "200", "--steps", "4"], "finite"),
    (["--stairs", "paper-30-200", "--seed", "-1"], "--seed must be a whole number ≥ 0"),
    (["--stairs", "paper-30-200", "--timeout", "0"], "--timeout must be more than 0 s"),
    (["--stairs", "paper-30-200", "--noise", "loud"], "--noise must be one of none, default, harsh"),
    (["--stairs", "nowhere"], "no stair profile named 'nowhere'"),
    (["--stairs", "paper-30-200", "--incline", "30"], "not both"),
    (["--incline", "30"], "missing: --pitch, --steps"),
])
def test_bad_arguments_exit_2_with_one_line(args, words, capsys):
    code = main(["mission", "--direction", "ascend", *args])
    err = capsys.readouterr().err
    assert code == 2 and words in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_a_bad_direction_is_refused_in_one_line():
    out = cli("--stairs", "paper-30-200", "--direction", "sideways")
    assert out.returncode == 2 and "--direction must be ascend or descend" in out.stderr
    assert "Traceback" not in out.stderr


def test_inject_and_after_hold_add_the_fault_keys_to_the_json(capsys):
    code = main(["mission", "--stairs", "paper-30-200", "--direction", "ascend", "--seed", "2", "--json",
                 "--inject", "abort@20", "--after-hold", "retreat"])
    result = json.loads(capsys.readouterr().out)
    assert code == 0 and tuple(result) == RESULT_KEYS + FAULT_KEYS
    assert result["injected"] == [{"kind": "abort", "t_s": 20.0, "arg": None}]
    assert result["holds"][0]["reason"] == "abort" and "abort by 'operator'" in result["holds"][0]["text"]
    after = result["after_hold"]
    assert after["mode"] == "retreat" and after["final_place"] == "lower_landing" and after["reached"]


@pytest.mark.parametrize("inject,words", [
    ("abort", "expected KIND@T[:ARG], KIND one of abort, sensor_gap, heartbeat_loss, agent_stall, stuck_imu"),
    ("sensor_gap@18", "sensor_gap needs the gap in seconds"),
    ("sensor_gap@18:-1", "ARG must be a finite number of seconds > 0"),
    ("abort@soon", "T must be a number of seconds, got 'soon'"),
    ("abort@20:1", "abort takes no argument"),
])
def test_bad_injections_exit_2_with_one_line(inject, words, capsys):
    code = main(["mission", "--stairs", "paper-30-200", "--direction", "ascend", "--inject", inject])
    err = capsys.readouterr().err
    assert code == 2 and words in err and len(err.strip().splitlines()) == 1


def test_after_hold_is_lockstep_only_and_checked(capsys):
    assert main(["mission", "--stairs", "paper-30-200", "--direction", "ascend", "--after-hold", "onward"]) == 2
    assert "--after-hold must be continue or retreat" in capsys.readouterr().err
    assert main(["mission", "--stairs", "paper-30-200", "--direction", "ascend", "--live", "--inject", "abort@3"]) == 2
    assert "lockstep only" in capsys.readouterr().err
