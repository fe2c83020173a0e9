"""Run many independent missions on several cores: a process pool, results in input order.

``run_all(fn, items, jobs)`` maps a pure, picklable, module-level ``fn`` over
``items`` (each picklable) and returns the results in the order of ``items``
whatever order the workers finish in, so a campaign gives the same results
with ``--jobs 1`` as with ``--jobs N`` (each mission is deterministic from its
own seed and shares nothing with the others). ``jobs == 1`` runs in this
process, without a pool. On a terminal one progress line on stderr is
rewritten as missions finish. Another scheduler (e.g. a Dask cluster) can map
the same ``fn`` over the same items.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any, TextIO, TypeVar

from shared.errors import UserError

T = TypeVar("T")
R = TypeVar("R")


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

    def __init__(self, label: str, total: int, stream: TextIO | None = None) -> None:
        self.stream = sys.stderr if stream is None else stream
        self.enabled = bool(getattr(self.stream, "isatty", lambda: False)())
        self.label, self.total, self.done = label, total, 0
        self.t0 = time.monotonic()

    def step(self) -> None:
        self.done += 1
        if not self.enabled:
            return
        elapsed = time.monotonic() - self.t0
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
            stream: TextIO | None = None) -> list[R]:
    """``[fn(x) for x in items]`` on ``jobs`` processes, in the order of ``items``."""
    progress = Progress(label, len(items), stream)
    results: list[Any] = [None] * len(items)
    try:
        if jobs <= 1 or len(items) <= 1:
            for i, item in enumerate(items):
                results[i] = fn(item)
                progress.step()
            return results
        with ProcessPoolExecutor(max_workers=min(jobs, len(items))) as pool:
            futures = {pool.submit(fn, item): i for i, item in enumerate(items)}
            for fut in as_completed(futures):
                results[futures[fut]] = fut.result()
                progress.step()
        return results
    finally:
        progress.close()
