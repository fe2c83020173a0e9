"""Campaigns (robot_agent.bench.pool over robot_agent.bench.campaign.mission_summary): the same
per-mission results in this process, in a pool of worker processes and on a Dask cluster (a
LocalCluster of two worker processes on loopback); results in task order; a failing task stops
the campaign with its own error; progress (done, elapsed, time left) only on a terminal; the
campaign's floor (perfect scaling) beside its wall time."""

from __future__ import annotations

import io
import json
import subprocess
import sys

import pytest

from robot_agent.bench.campaign import deterministic, mission_summary
from robot_agent.bench.pool import (
    Progress,
    default_jobs,
    executor_text,
    parse_scheduler,
    run_all,
    scaling_floor,
)
from robot_agent.mission.lockstep import MissionConfig
from shared.errors import UserError
from shared.messages import Direction
from shared.profiles import load_robot, load_stairs

KENAF = load_robot("kenaf")


def slow_square(x: int) -> int:
    """A task that finishes out of order: later tasks sleep less."""
    import time

    time.sleep(0.05 * (4 - x % 4))
    return x * x


def fails_on_three(x: int) -> int:
    if x == 3:
        raise ValueError("task three fails")
    return x


def short_missions() -> list[MissionConfig]:
    # 12 s of an ascent and a descent: long enough to leave the floor, short enough for a test
    stairs = load_stairs("paper-30-200")
    return [MissionConfig(KENAF, stairs, d, seed=seed, timeout_s=12.0) for d in Direction for seed in (0, 5)]


class Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_results_come_back_in_task_order_wherever_they_ran():
    tasks = list(range(8))
    assert run_all(slow_square, tasks, 1) == [x * x for x in tasks]
    assert run_all(slow_square, tasks, 3) == [x * x for x in tasks]


def test_a_failing_task_stops_the_campaign_with_its_own_error():
    with pytest.raises(ValueError, match="task three fails"):
        run_all(fails_on_three, range(6), 2)
    with pytest.raises(ValueError, match="task three fails"):
        run_all(fails_on_three, range(6), 1)


def test_progress_is_reported_after_every_task_on_a_terminal_only():
    tty, pipe = Tty(), io.StringIO()
    run_all(slow_square, range(5), 2, label="bench missions", stream=tty)
    run_all(slow_square, range(5), 2, label="bench missions", stream=pipe)
    assert pipe.getvalue() == ""  # a pipe or a log file stays clean
    lines = tty.getvalue().split("\r")[1:]
    assert [line.split(" done")[0] for line in lines] == [f"bench missions: {i}/5" for i in range(1, 6)]
    assert tty.getvalue().endswith("\n")


def test_the_progress_line_says_elapsed_and_time_left():
    clock = iter([0.0, 10.0, 20.0, 40.0]).__next__
    tty = Tty()
    line = Progress("bench missions", 4, tty, clock=clock)
    line.step()
    line.step()
    line.step()
    out = tty.getvalue()
    assert "\rbench missions: 1/4 done, 0:10 elapsed, ~0:30 left" in out
    assert "\rbench missions: 2/4 done, 0:20 elapsed, ~0:20 left" in out
    assert "\rbench missions: 3/4 done, 0:40 elapsed, ~0:13 left" in out


def test_the_floor_is_perfect_scaling_of_the_missions_own_times():
    assert scaling_floor([10.0, 20.0, 30.0, 20.0], 2, 50.0) == {
        "missions_serial_s": 80.0, "ideal_wall_s": 40.0, "parallel_efficiency": 0.8}
    assert scaling_floor([10.0], 0, 12.0)["ideal_wall_s"] is None  # a Dask cluster of unknown size
    assert executor_text(2, 6, None) == ("2 processes", 2)
    assert executor_text(4, 1, None) == ("this process", 1)
    assert executor_text(2, 6, "tcp://127.0.0.1:8786") == ("dask tcp://127.0.0.1:8786", 0)


@pytest.mark.parametrize("text", ["127.0.0.1:8786", "tcp://127.0.0.1", "http://127.0.0.1:8786", "tcp://:8786",
                                  "tcp://127.0.0.1:port"])
def test_a_bad_scheduler_address_is_one_line(text):
    with pytest.raises(UserError, match="--scheduler"):
        parse_scheduler(text)
    assert parse_scheduler("tcp://127.0.0.1:8786") == "tcp://127.0.0.1:8786"


def test_default_jobs_is_the_cores_this_process_may_use():
    import os

    assert default_jobs() == len(os.sched_getaffinity(0)) >= 1


@pytest.mark.slow
def test_missions_in_worker_processes_equal_missions_here():
    tasks = short_missions()
    here = run_all(mission_summary, tasks, 1)
    pool = run_all(mission_summary, tasks, 2)
    assert [deterministic(r) for r in pool] == [deterministic(r) for r in here]
    assert all(r["wall_s"] > 0 and r["cpu_s"] > 0 for r in pool)  # each mission's own times, for the floor


@pytest.fixture
def local_cluster():
    """A Dask LocalCluster on loopback: two worker processes of one thread, no dashboard."""
    distributed = pytest.importorskip("distributed")
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                       dashboard_address=None, silence_logs=40)
    try:
        yield cluster
    finally:
        cluster.close()


@pytest.mark.slow
def test_missions_on_a_dask_cluster_equal_missions_here(local_cluster):
    assert local_cluster.scheduler_address.startswith("tcp://127.0.0.1:")
    tasks = short_missions()
    here = run_all(mission_summary, tasks, 1)
    dask = run_all(mission_summary, tasks, 1, scheduler=local_cluster.scheduler_address)
    assert [deterministic(r) for r in dask] == [deterministic(r) for r in here]


def test_no_scheduler_at_the_address_is_one_line(monkeypatch):
    pytest.importorskip("distributed")
    from shared.proc import free_port

    monkeypatch.setattr("robot_agent.bench.pool.DASK_CONNECT_TIMEOUT_S", 0.5)
    with pytest.raises(UserError, match="no Dask scheduler answered"):
        run_all(slow_square, [1, 2], 1, scheduler=f"tcp://127.0.0.1:{free_port()}")


def bench_missions(*flags: str) -> dict:
    out = subprocess.run([sys.executable, "-m", "shared.cli", "bench", "missions", "--seeds", "3", "--json",
                          "--per-mission", *flags], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    assert out.stderr == ""  # no progress line when stderr is not a terminal
    return json.loads(out.stdout)


@pytest.mark.slow
def test_bench_missions_on_a_dask_scheduler_gives_the_per_mission_results_of_one_process(local_cluster):
    dask = bench_missions("--scheduler", local_cluster.scheduler_address)
    alone = bench_missions("--jobs", "1")
    assert dask["executor"] == f"dask {local_cluster.scheduler_address}" and alone["executor"] == "this process"
    assert alone["ideal_wall_s"] == alone["missions_serial_s"] > 0 and dask["ideal_wall_s"] is None
    assert [deterministic(r) for r in dask["per_mission"]] == [deterministic(r) for r in alone["per_mission"]]
    assert dask["conditions"] == alone["conditions"] and dask["missions"] == 6
    assert [(r["stairs"], r["direction"]) for r in alone["per_mission"]] == [
        (s, d.value) for s in ("paper-30-200", "paper-30-300", "paper-45-200") for d in Direction]


def test_bench_missions_refuses_bad_jobs_and_an_absent_scheduler_in_one_line():
    out = subprocess.run([sys.executable, "-m", "shared.cli", "bench", "missions", "--jobs", "0"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2 and "--jobs '0' is not allowed" in out.stderr and "Traceback" not in out.stderr
    out = subprocess.run([sys.executable, "-m", "shared.cli", "bench", "missions", "--scheduler", "localhost"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2 and "--scheduler 'localhost' is not allowed" in out.stderr
    assert "Traceback" not in out.stderr


def test_bench_missions_help_describes_its_own_flags():
    out = subprocess.run([sys.executable, "-m", "shared.cli", "bench", "missions", "--help"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0
    for flag in ("--seeds", "--jobs", "--scheduler", "--per-mission", "--noise", "--no-shock-mitigation"):
        assert flag in out.stdout
    for other in ("--aborts", "--inclines", "--runs", "--conditions"):  # other targets' flags
        assert other not in out.stdout


@pytest.mark.parametrize(("target", "own", "others"), [
    ("latency", ("--aborts", "--set-stairs-aborts", "--ros2", "--via-router", "--normal-priority"), ("--seeds", "--jobs")),
    ("recovery", ("--conditions", "--seeds", "--jobs", "--scheduler"), ("--aborts", "--inclines")),
    ("envelope", ("--inclines", "--pitches", "--baseline", "--jobs", "--scheduler"), ("--aborts", "--conditions")),
])
def test_every_bench_target_describes_its_own_flags(target, own, others):
    import argparse

    from robot_agent.bench import cli as bench_cli

    parser = argparse.ArgumentParser()
    bench_cli.add_arguments(parser)
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices[target]
    text = sub.format_help()
    assert all(flag in text for flag in own) and not any(flag in text for flag in others), text
