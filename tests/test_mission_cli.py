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
    (["--stairs", "paper-30-200", "--actual-incline", "85"], "--actual-incline 85 is not allowed; expected 1 to 80 degrees"),
    (["--stairs", "paper-30-200", "--actual-pitch", "two"], "--actual-pitch must be a number of millimetres"),
    (["--stairs", "paper-30-200", "--nosing-friction", "0"], "--nosing-friction 0 is not allowed; expected 0.01 to 10"),
    (["--stairs", "paper-30-200", "--tread-friction", "inf"], "--tread-friction must be a finite number"),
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


def test_the_simulated_flight_can_differ_from_the_entered_one():
    import argparse

    from robot_agent.mission import cli as mission_cli
    from robot_agent.mission.lockstep import run_mission

    parser = argparse.ArgumentParser()
    mission_cli.add_arguments(parser)
    args = parser.parse_args(["--stairs", "paper-30-200", "--direction", "descend", "--actual-pitch", "210",
                              "--nosing-friction", "1.2"])
    cfg = mission_cli.config_from_args(args)
    entered, built = cfg.stairs, cfg.sim_stairs
    assert entered.pitch == pytest.approx(0.200) and built.pitch == pytest.approx(0.210)
    assert built.incline == entered.incline and built.steps == entered.steps
    assert built.nosing_friction == pytest.approx(1.2) and built.tread_friction == entered.tread_friction
    # the operator's stairs go to the agent, the built ones to the simulator (its clearance, too)
    r = run_mission(cfg)
    set_stairs = next(a for a in r.acks if "stairs set" in a.text)
    assert "p 200 mm" in set_stairs.text
    assert r.outcome == "completed", r.reason
    assert "simulated flight: θs 30.0°, p 210 mm, nosing μ 1.2" in mission_cli.format_result(cfg, r)
    plain = parser.parse_args(["--stairs", "paper-30-200", "--direction", "ascend"])
    assert mission_cli.config_from_args(plain).sim_stairs is None


def test_slip_detection_is_lockstep_only(capsys):
    assert main(["mission", "--stairs", "paper-30-200", "--direction", "ascend", "--live", "--slip-detection"]) == 2
    assert "--slip-detection runs in lockstep only" in capsys.readouterr().err
