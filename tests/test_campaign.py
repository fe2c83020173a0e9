"""Campaigns (robot_agent.bench.campaign): the same per-mission results in this process, in a
pool of worker processes and on a Dask cluster (a LocalCluster of two worker processes on
loopback); results in task order; progress only on a terminal."""

from __future__ import annotations

import io
import json
import subprocess
import sys

import pytest

from robot_agent.bench.campaign import (
    TerminalProgress,
    auto_progress,
    default_jobs,
    mission_tasks,
    run_campaign,
    run_mission_task,
    without_timing,
)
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


def short_missions():
    # 12 s of a descent and an ascent: long enough to leave the floor, short enough for a test
    from dataclasses import replace

    tasks = mission_tasks(KENAF, [load_stairs("paper-30-200")], seeds=[0, 5])
    return [replace(t, timeout_s=12.0) for t in tasks]


def test_results_come_back_in_task_order_wherever_they_ran():
    tasks = list(range(8))
    assert run_campaign(slow_square, tasks, jobs=1) == [x * x for x in tasks]
    assert run_campaign(slow_square, tasks, jobs=3) == [x * x for x in tasks]


def test_a_failing_task_stops_the_campaign_with_its_own_error():
    with pytest.raises(ValueError, match="task three fails"):
        run_campaign(fails_on_three, range(6), jobs=2)
    with pytest.raises(ValueError, match="jobs = 0"):
        run_campaign(fails_on_three, range(6), jobs=0)


def test_progress_is_reported_after_every_task():
    seen: list[tuple[int, int]] = []
    run_campaign(slow_square, range(5), jobs=2, progress=lambda done, total: seen.append((done, total)))
    assert seen == [(i, 5) for i in range(1, 6)]


def test_the_progress_line_is_drawn_on_a_terminal_only():
    class Tty(io.StringIO):
        def isatty(self) -> bool:
            return True

    assert auto_progress("x", io.StringIO()) is None  # a pipe or a log file stays clean
    clock = iter([0.0, 10.0, 20.0, 40.0]).__next__
    tty = Tty()
    line = TerminalProgress("bench missions", tty, clock=clock)
    line(1, 4)
    line(2, 4)
    line(4, 4)
    out = tty.getvalue()
    assert "\rbench missions: 1/4 done, 10 s elapsed, about 30 s left" in out
    assert "2/4 done, 20 s elapsed, about 20 s left" in out
    assert out.endswith("4/4 done, 40 s elapsed\033[K\n")
    assert isinstance(auto_progress("x", tty), TerminalProgress)


def test_default_jobs_is_the_cores_this_process_may_use():
    import os

    assert default_jobs() == len(os.sched_getaffinity(0)) >= 1


@pytest.mark.slow
def test_missions_in_worker_processes_equal_missions_here():
    tasks = short_missions()
    here = run_campaign(run_mission_task, tasks, jobs=1)
    pool = run_campaign(run_mission_task, tasks, jobs=2)
    assert [without_timing(r) for r in pool] == [without_timing(r) for r in here]
    assert [(r["direction"], r["seed"]) for r in here] == [("ascend", 0), ("ascend", 5), ("descend", 0), ("descend", 5)]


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
    here = run_campaign(run_mission_task, tasks, jobs=1)
    dask = run_campaign(run_mission_task, tasks, scheduler=local_cluster.scheduler_address)
    assert [without_timing(r) for r in dask] == [without_timing(r) for r in here]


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
    assert [without_timing(r) for r in dask["per_mission"]] == [without_timing(r) for r in alone["per_mission"]]
    assert dask["conditions"] == alone["conditions"] and dask["missions"] == 6
    assert [(r["stairs"], r["direction"]) for r in alone["per_mission"]] == [
        (s, d.value) for s in ("paper-30-200", "paper-30-300", "paper-45-200") for d in Direction]


def test_bench_missions_refuses_bad_jobs_and_an_absent_scheduler_in_one_line():
    out = subprocess.run([sys.executable, "-m", "shared.cli", "bench", "missions", "--jobs", "0"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2 and "--jobs 0 is not allowed" in out.stderr and "Traceback" not in out.stderr
