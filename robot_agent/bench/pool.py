"""Run many independent missions on several cores: a process pool, results in input order.

``run_all(fn, items, jobs)`` maps a pure, picklable, module-level ``fn`` over
``items`` (each picklable) and returns the results in the order of ``items``
whatever order the workers finish in, so a campaign gives the same results
with ``--jobs 1`` as with ``--jobs N`` (each mission is deterministic from its
own seed and shares nothing with the others). ``jobs == 1`` runs in this
process, without a pool. ``scheduler="tcp://HOST:PORT"`` runs each item as one
task on that Dask distributed scheduler instead (``client.map`` and
``as_completed``; its workers must be able to import stairpilot, in the same
version): the same results again. The first item whose ``fn`` raises stops the
campaign (what has not started is cancelled) and its exception is raised here.
On a terminal one progress line on stderr (done, elapsed, time left) is
rewritten as missions finish; a pipe or a log file stays clean.
"""

from __future__ import annotations

import os
import sys
import time
import uuid
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any, TextIO, TypeVar

from shared.errors import UserError

T = TypeVar("T")
R = TypeVar("R")

DASK_CONNECT_TIMEOUT_S = 30.0


def add_pool_flags(p: Any) -> None:
    """``--jobs`` and ``--scheduler`` of a campaign's bench target (an argparse parser)."""
    p.add_argument("--jobs", default=None, metavar="N",
                   help="worker processes on this machine (default: its cores; 1: in this process); "
                        "the results do not depend on it")
    p.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                   help="run each mission as a task on this Dask distributed scheduler instead of local "
                        "processes (its workers need stairpilot installed); the same results")


def default_jobs() -> int:
    """The cores this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def parse_jobs(text: str | int | None) -> int:
    """``--jobs`` value: a whole number ≥ 1 (None: the machine's cores)."""
    if text is None:
        return default_jobs()
    try:
        jobs = int(text)
    except (TypeError, ValueError):
        jobs = 0
    if jobs < 1 or str(text).strip() != str(jobs):
        raise UserError(f"--jobs {text!r} is not allowed; expected a whole number ≥ 1")
    return jobs


class Progress:
    """``label: 37/360 done, 1:23 elapsed, ~4:10 left`` rewritten in place, on a terminal only."""

    def __init__(self, label: str, total: int, stream: TextIO | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.stream = sys.stderr if stream is None else stream
        self.enabled = bool(getattr(self.stream, "isatty", lambda: False)())
        self.label, self.total, self.done = label, total, 0
        self.clock = clock
        self.t0 = clock()

    def step(self) -> None:
        self.done += 1
        if not self.enabled:
            return
        elapsed = self.clock() - self.t0
        left = elapsed / self.done * (self.total - self.done)
        self.stream.write(f"\r{self.label}: {self.done}/{self.total} done, {_clock(elapsed)} elapsed, "
                          f"~{_clock(left)} left ")
        self.stream.flush()

    def close(self) -> None:
        if self.enabled and self.done:
            self.stream.write("\n")
            self.stream.flush()


def _clock(seconds: float) -> str:
    m, s = divmod(int(round(seconds)), 60)
    return f"{m}:{s:02d}"


def run_all(fn: Callable[[T], R], items: Sequence[T], jobs: int, label: str = "missions",
            stream: TextIO | None = None, scheduler: str | None = None) -> list[R]:
    """``[fn(x) for x in items]`` on ``jobs`` processes (or as tasks of the Dask ``scheduler``,
    which takes precedence), in the order of ``items``."""
    progress = Progress(label, len(items), stream)
    results: list[Any] = [None] * len(items)

    def finished(i: int, result: Any) -> None:
        results[i] = result
        progress.step()

    try:
        if scheduler is not None:
            _run_dask(fn, items, scheduler, finished)
        elif jobs <= 1 or len(items) <= 1:
            for i, item in enumerate(items):
                finished(i, fn(item))
        else:
            _run_pool(fn, items, jobs, finished)
        return results
    finally:
        progress.close()


def _run_pool(fn: Callable[[T], R], items: Sequence[T], jobs: int, finished: Callable[[int, R], None]) -> None:
    pool = ProcessPoolExecutor(max_workers=min(jobs, len(items)))
    try:
        futures = {pool.submit(fn, item): i for i, item in enumerate(items)}
        for fut in as_completed(futures):
            finished(futures[fut], fut.result())  # a task's exception is raised here
    except BaseException:
        pool.shutdown(wait=True, cancel_futures=True)  # what has not started does not run
        raise
    pool.shutdown(wait=True)


def _run_dask(fn: Callable[[T], R], items: Sequence[T], address: str, finished: Callable[[int, R], None]) -> None:
    from distributed import Client
    from distributed import as_completed as dask_completed

    try:
        client = Client(address, timeout=DASK_CONNECT_TIMEOUT_S, set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise UserError(f"--scheduler {address}: no Dask scheduler answered ({exc})") from None
    with client:
        campaign = uuid.uuid4().hex[:12]  # keys of our own: a second campaign never reuses results
        keys = [f"{getattr(fn, '__name__', 'task')}-{campaign}-{i}" for i in range(len(items))]
        futures = client.map(fn, items, key=keys, pure=False)
        index = {fut.key: i for i, fut in enumerate(futures)}
        try:
            for fut in dask_completed(futures, loop=client.loop):
                finished(index[fut.key], fut.result())
        finally:
            client.cancel([f for f in futures if not f.done()])


def scaling_floor(own_wall_s: Sequence[float], workers: int, wall_s: float) -> dict[str, Any]:
    """A campaign's floor, measured in the same run: the items' own wall times added up (what
    one core would take) over the workers, i.e. perfect scaling; ``parallel_efficiency`` is
    that over the campaign's wall time. ``workers`` 0 (a Dask cluster, of unknown size): None."""
    serial = float(sum(own_wall_s))
    ideal = serial / workers if workers > 0 else None
    return {
        "missions_serial_s": round(serial, 1),
        "ideal_wall_s": round(ideal, 1) if ideal is not None else None,
        "parallel_efficiency": round(ideal / wall_s, 3) if ideal is not None and wall_s > 0 else None,
    }


def executor_text(jobs: int, items: int, scheduler: str | None) -> tuple[str, int]:
    """(what ran the items, for the output; how many local workers: 0 on a Dask cluster)."""
    if scheduler is not None:
        return f"dask {scheduler}", 0
    workers = max(1, min(jobs, items))
    return ("this process" if workers <= 1 else f"{workers} processes"), workers


def parse_scheduler(text: str | None) -> str | None:
    """``--scheduler`` value: a Dask scheduler address ``tcp://HOST:PORT`` (or tls://, ucx://)."""
    if text is None:
        return None
    scheme, sep, rest = text.partition("://")
    host, colon, port = rest.rpartition(":")
    if not sep or scheme not in ("tcp", "tls", "ucx") or not colon or not host or not port.isdigit():
        raise UserError(f"--scheduler {text!r} is not allowed; expected a Dask scheduler address like "
                        "tcp://127.0.0.1:8786")
    return text
