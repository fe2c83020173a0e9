"""Campaigns: many independent runs (missions, sweeps) on one core, on every core of this
machine, or on a Dask distributed cluster — the same results wherever they run.

A campaign is a pure, picklable function of one task and a list of picklable tasks::

    from robot_agent.bench.campaign import mission_tasks, run_campaign, run_mission_task

    tasks = mission_tasks(robot, [load_stairs("paper-30-200")], seeds=range(20))
    rows = run_campaign(run_mission_task, tasks)                               # every core (a process pool)
    rows = run_campaign(run_mission_task, tasks, jobs=1)                       # this process
    rows = run_campaign(run_mission_task, tasks, scheduler="tcp://10.0.0.5:8786")  # Dask, one task each

``rows`` is in task order whatever the order the tasks finished in. The function
must be defined at module level (so a worker can import it) and depend on nothing
but its task: then a run in a worker equals a run here, bit for bit (a lockstep
mission is deterministic from its config). Timing fields (:data:`TIMING_FIELDS`)
are the only ones that differ.

Executors: ``jobs=1`` runs in this process; ``jobs=N`` in a pool of N worker
processes (``concurrent.futures``, started by a fork server, so they begin from a
clean interpreter); ``scheduler=ADDRESS`` submits each task to the Dask scheduler
at ADDRESS and gathers the results as they finish (``distributed.as_completed``).
Dask's workers must be able to import this package (stairpilot installed in the
same version on every worker). No work queue of our own: the pool and Dask do it.

Progress: ``progress(done, total)`` after each task; by default a line on stderr
(missions done, elapsed, ETA) when stderr is a terminal, nothing otherwise.
"""

from __future__ import annotations

import multiprocessing
import os
import sys
import time
import uuid
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import FIRST_EXCEPTION, ProcessPoolExecutor, wait
from typing import Any, TextIO, TypeVar

T = TypeVar("T")
R = TypeVar("R")
Progress = Callable[[int, int], None]

TIMING_FIELDS = ("realtime_factor", "cpu_realtime_factor", "wall_s", "cpu_s")  # per-process, not results
PROGRESS_INTERVAL_S = 0.2  # the terminal line is redrawn at most this often
DASK_CONNECT_TIMEOUT_S = 30.0


def default_jobs() -> int:
    """The cores this process may run on (its CPU affinity), at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


class TerminalProgress:
    """``label: 37/120 done, 1 m 12 s elapsed, about 2 m 40 s left`` on one line of ``stream``,
    redrawn in place; a newline at the end. Call it as ``progress(done, total)``."""

    def __init__(self, label: str, stream: TextIO = sys.stderr, clock: Callable[[], float] = time.monotonic) -> None:
        self.label, self.stream, self.clock = label, stream, clock
        self._t0 = clock()
        self._drawn = -float("inf")

    def __call__(self, done: int, total: int) -> None:
        now = self.clock()
        if done < total and now - self._drawn < PROGRESS_INTERVAL_S:
            return
        self._drawn = now
        elapsed = now - self._t0
        left = f", about {_duration(elapsed / done * (total - done))} left" if 0 < done < total else ""
        self.stream.write(f"\r{self.label}: {done}/{total} done, {_duration(elapsed)} elapsed{left}\033[K")
        if done >= total:
            self.stream.write("\n")
        self.stream.flush()


def _duration(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 60} m {s % 60:02d} s" if s >= 60 else f"{s} s"


def auto_progress(label: str, stream: TextIO = sys.stderr) -> Progress | None:
    """A :class:`TerminalProgress` when ``stream`` is a terminal, else None (pipes and logs stay clean)."""
    isatty = getattr(stream, "isatty", None)
    return TerminalProgress(label, stream) if isatty is not None and isatty() else None


def run_campaign(fn: Callable[[T], R], tasks: Iterable[T], *, jobs: int | None = None,
                 scheduler: str | None = None, progress: Progress | None = None) -> list[R]:
    """``[fn(task) for task in tasks]``, run where asked (module docstring); results in task order.

    jobs: worker processes (None: :func:`default_jobs`; 1: this process); scheduler: a
    Dask scheduler address (``tcp://HOST:PORT``), which takes precedence. The first
    task that raises stops the campaign and its exception is raised here.
    """
    items = list(tasks)
    if jobs is not None and jobs < 1:
        raise ValueError(f"jobs = {jobs} must be ≥ 1")
    results: list[Any] = [None] * len(items)
    done = 0

    def finished(i: int, result: R) -> None:
        nonlocal done
        results[i] = result
        done += 1
        if progress is not None:
            progress(done, len(items))

    if scheduler is not None:
        _run_dask(fn, items, scheduler, finished)
    else:
        workers = min(default_jobs() if jobs is None else jobs, len(items))
        if workers <= 1:
            for i, task in enumerate(items):
                finished(i, fn(task))
        else:
            _run_pool(fn, items, workers, finished)
    return results


def _run_pool(fn: Callable[[T], R], items: Sequence[T], workers: int, finished: Callable[[int, R], None]) -> None:
    method = "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"
    with ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context(method)) as pool:
        pending = {pool.submit(fn, task): i for i, task in enumerate(items)}
        try:
            while pending:
                ready, _ = wait(pending, return_when=FIRST_EXCEPTION)
                for fut in ready:
                    i = pending.pop(fut)
                    finished(i, fut.result())  # a task's exception is raised here
        except BaseException:
            for fut in pending:
                fut.cancel()
            raise


def _run_dask(fn: Callable[[T], R], items: Sequence[T], address: str, finished: Callable[[int, R], None]) -> None:
    from distributed import Client, as_completed

    with Client(address, timeout=DASK_CONNECT_TIMEOUT_S, set_as_default=False) as client:
        campaign = uuid.uuid4().hex[:12]
        keys = [f"{getattr(fn, '__name__', 'task')}-{campaign}-{i}" for i in range(len(items))]
        futures = client.map(fn, items, key=keys, pure=False)
        index = {fut.key: i for i, fut in enumerate(futures)}
        try:
            for fut in as_completed(futures, loop=client.loop):
                finished(index[fut.key], fut.result())
        finally:
            client.cancel([f for f in futures if not f.done()])


# ---------------------------------------------------------------- lockstep missions as tasks


def mission_tasks(robot: Any, stairs: Iterable[Any], seeds: Iterable[int], *, directions: Iterable[Any] | None = None,
                  noise: str = "default", shock_mitigation: bool = True) -> list[Any]:
    """One :class:`~robot_agent.mission.lockstep.MissionConfig` per stairs x direction x seed, in
    that order (stairs outermost, seeds innermost: the order of ``bench missions``' table)."""
    from robot_agent.mission.lockstep import MissionConfig
    from shared.messages import Direction

    ways = list(Direction) if directions is None else list(directions)
    seed_list = list(seeds)
    return [MissionConfig(robot, s, d, seed=seed, noise=noise, shock_mitigation=shock_mitigation)
            for s in stairs for d in ways for seed in seed_list]


def run_mission_task(cfg: Any) -> dict[str, Any]:
    """One lockstep mission (a MissionConfig) as a row of plain values: what identifies it,
    its results (:data:`robot_agent.mission.lockstep.RESULT_KEYS` and more) and its timing
    (:data:`TIMING_FIELDS`: this worker's real-time factors, wall and CPU seconds)."""
    from robot_agent.mission.lockstep import run_mission

    wall0, cpu0 = time.perf_counter(), time.process_time()
    r = run_mission(cfg)
    return {
        "stairs": cfg.stairs.name, "direction": cfg.direction.value, "seed": cfg.seed, "noise": cfg.noise,
        "shock_mitigation": cfg.shock_mitigation,
        **r.as_dict(),
        "hold_t_s": r.hold_t_s, "clearance_mm": r.clearance_mm,
        "cpu_realtime_factor": r.cpu_realtime_factor,
        "wall_s": time.perf_counter() - wall0, "cpu_s": time.process_time() - cpu0,
    }


def without_timing(row: dict[str, Any]) -> dict[str, Any]:
    """The row minus :data:`TIMING_FIELDS` (what must be equal wherever a task ran)."""
    return {k: v for k, v in row.items() if k not in TIMING_FIELDS}
