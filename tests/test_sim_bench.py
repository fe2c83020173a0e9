"""``stairpilot bench sim`` as a user runs it (short runs: this is not the benchmark itself)."""

import json
import subprocess
import sys


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "shared.cli", "bench", *args], capture_output=True, text=True, timeout=120
    )


def test_bench_sim_json_reports_the_real_time_factor_and_physics_rate():
    out = run("sim", "--json", "--runs", "1", "--duration", "2")
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)
    assert result["target"] == "sim" and result["physics_rate_hz"] == 600.0
    assert result["rtf_median"] > 1.0 and len(result["rtf_runs"]) == 1
    assert 0.0 < result["physics_share"] < 1.0
    # beside it the floor measured in the same run: the bare physics of the same bodies, which
    # retraces the simulator's physics exactly and is faster than the whole simulator
    assert result["floor_matches"] is True
    assert result["floor_rtf_median"] > result["rtf_median"] and 0.0 < result["ratio_to_floor"] < 1.0
    assert result["meets_target"] == (result["rtf_median"] >= 100.0 or result["ratio_to_floor"] >= 0.66)


def test_bench_refuses_bad_values_with_one_line():
    out = run("sim", "--runs", "0")
    assert out.returncode == 2
    assert "--runs 0 is not allowed" in out.stderr and "Traceback" not in out.stderr
    out = run("nope")
    assert out.returncode == 2 and "invalid choice: 'nope'" in out.stderr


def test_bench_lockstep_times_a_mission_of_at_least_a_minute():
    out = run("lockstep", "--json", "--runs", "1")
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)
    assert result["target"] == "lockstep" and result["outcomes"] == ["completed"]
    assert result["sim_seconds_median"] >= 60.0 and result["stairs"] == "paper-30-200, 10 steps"
    rtf = result["rtf_median"]
    assert rtf > 1.0 and result["rtf_runs"] == [rtf]
    # the per-tick cost is the same figure seen from the other side: 1 / (rtf x 200 Hz)
    assert abs(result["us_per_tick"] - 1e6 / (rtf * 200.0)) < 0.01 * result["us_per_tick"]
    assert result["target_rtf"] == 50.0 and result["meets_target"] == (rtf >= 50.0)  # issue 15


def test_bench_lockstep_refuses_a_mission_shorter_than_the_duration():
    out = run("lockstep", "--runs", "1", "--duration", "600")
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "under --duration 600 s" in lines[0] and "Traceback" not in out.stderr
