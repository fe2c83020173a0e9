"""Child processes started and stopped cleanly: tests, ``mission --live`` and ``demo``.

A child runs in its own process group (so its own children go with it), its
stdout and stderr go to files (a pipe nobody drains would block it), and it is
stopped by its id: SIGTERM to the group, then SIGKILL after a bound. Readiness
is a line on **stderr** (zenoh logs to stdout, so stdout is no handshake
channel) or any predicate, e.g. a liveliness token (shared.discovery.wait_for_token).

    with ChildProcess(stairpilot_argv("agent", "--robot-id", "r1"), log_dir=tmp) as agent:
        agent.wait_for_line(r"ready", timeout_s=10)
        ...
"""

from __future__ import annotations

import contextlib
import functools
import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path

DEFAULT_STOP_TIMEOUT_S = 5.0  # SIGTERM grace before SIGKILL
KILL_WAIT_S = 5.0  # after SIGKILL the kernel reaps at once; this only bounds a wedged wait
POLL_S = 0.02  # between readiness checks
TAIL_CHARS = 2000  # of a failed child's stderr, quoted in the error


class ChildFailed(RuntimeError):
    """A child exited, or did not become ready in time; the text quotes its stderr tail."""


@contextlib.contextmanager
def stop_on_signals() -> Iterator[threading.Event]:
    """An event that SIGTERM and SIGINT set (a CLI's loop polls it and ends cleanly);
    the previous handlers come back on exit."""
    stop = threading.Event()
    previous = {sig: signal.signal(sig, lambda *_: stop.set()) for sig in (signal.SIGTERM, signal.SIGINT)}
    try:
        yield stop
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def stairpilot_argv(*args: str) -> list[str]:
    """The command line of a ``stairpilot`` subcommand run with this interpreter."""
    return [sys.executable, "-m", "shared.cli", *args]


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago (for tests: bind, read, close)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class ChildProcess:
    """One child process; a context manager that starts it and always stops it.

    ``env`` entries are added to (not replacing) this process's environment;
    ``log_dir`` holds ``<name>.stdout`` and ``<name>.stderr`` (default: a new
    temporary directory, kept for post-mortems).
    """

    def __init__(
        self,
        argv: Sequence[str],
        *,
        name: str = "child",
        log_dir: str | os.PathLike | None = None,
        env: Mapping[str, str] | None = None,
        cwd: str | os.PathLike | None = None,
        stop_timeout_s: float = DEFAULT_STOP_TIMEOUT_S,
    ) -> None:
        self.argv = list(argv)
        self.name = name
        self._log_dir = Path(log_dir) if log_dir is not None else None
        self._env = dict(env or {})
        self._cwd = cwd
        self.stop_timeout_s = stop_timeout_s
        self._popen: subprocess.Popen | None = None
        self._stopped = False
        self.stdout_path: Path | None = None
        self.stderr_path: Path | None = None

    # ------------------------------------------------------------ start / stop

    def start(self) -> ChildProcess:
        if self._popen is not None:
            raise RuntimeError(f"{self.name} was already started")
        log_dir = self._log_dir or Path(tempfile.mkdtemp(prefix=f"stairpilot-{self.name}-"))
        log_dir.mkdir(parents=True, exist_ok=True)
        self.stdout_path = log_dir / f"{self.name}.stdout"
        self.stderr_path = log_dir / f"{self.name}.stderr"
        env = {**os.environ, "PYTHONUNBUFFERED": "1", **self._env}
        with open(self.stdout_path, "wb") as out, open(self.stderr_path, "wb") as err:
            self._popen = subprocess.Popen(
                self.argv, stdin=subprocess.DEVNULL, stdout=out, stderr=err,
                env=env, cwd=self._cwd, start_new_session=True,  # own session = own process group
            )
        return self

    @property
    def pid(self) -> int:
        if self._popen is None:
            raise RuntimeError(f"{self.name} has not been started")
        return self._popen.pid

    @property
    def returncode(self) -> int | None:
        """The exit status once it has exited (negative: killed by that signal), else None."""
        return None if self._popen is None else self._popen.poll()

    @property
    def running(self) -> bool:
        return self._popen is not None and self._popen.poll() is None

    def signal(self, sig: int) -> None:
        """Send ``sig`` to the child itself (not its group), by its id; nothing if it is gone."""
        if self.running:
            try:
                os.kill(self.pid, sig)
            except ProcessLookupError:
                pass

    def _signal_group(self, sig: int) -> None:
        try:
            os.killpg(self.pid, sig)  # the child leads its own group: pgid == pid
        except (ProcessLookupError, PermissionError):
            pass  # already gone (the group is empty)

    def stop(self, timeout_s: float | None = None) -> int | None:
        """SIGTERM the child's group, wait at most ``timeout_s`` (s), then SIGKILL it. Idempotent.

        Returns the child's exit status (None if it was never started).
        """
        if self._popen is None:
            return None
        if self._stopped:
            return self._popen.returncode  # never signal a reaped id twice: it may be reused
        self._stopped = True
        timeout_s = self.stop_timeout_s if timeout_s is None else timeout_s
        if self._popen.poll() is None:
            self._signal_group(signal.SIGTERM)
            try:
                self._popen.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self._signal_group(signal.SIGKILL)
                self._popen.wait(KILL_WAIT_S)
        self._signal_group(signal.SIGKILL)  # grandchildren left behind in the group, if any
        return self._popen.returncode

    def __enter__(self) -> ChildProcess:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # ------------------------------------------------------------ output and readiness

    def stdout_text(self) -> str:
        return self.stdout_path.read_text(errors="replace") if self.stdout_path else ""

    def stderr_text(self) -> str:
        return self.stderr_path.read_text(errors="replace") if self.stderr_path else ""

    def _failure(self, why: str) -> ChildFailed:
        tail = self.stderr_text()[-TAIL_CHARS:]
        return ChildFailed(f"{self.name} (pid {self.pid}) {why}; stderr ends:\n{tail}")

    def wait_until(self, ready: Callable[[], bool], timeout_s: float, what: str = "ready") -> None:
        """Poll ``ready()`` until it is true; ChildFailed if the child exits or ``timeout_s`` (s) passes."""
        deadline = time.monotonic() + timeout_s
        while True:
            if ready():
                return
            if not self.running:
                raise self._failure(f"exited with status {self.returncode} before it was {what}")
            if time.monotonic() >= deadline:
                raise self._failure(f"was not {what} within {timeout_s:g} s")
            time.sleep(POLL_S)

    def wait_for_line(self, pattern: str | re.Pattern, timeout_s: float) -> re.Match:
        """Wait for a line on the child's stderr matching ``pattern`` (re.search); return the match."""
        regex = re.compile(pattern) if isinstance(pattern, str) else pattern
        found: list[re.Match] = []

        def seen() -> bool:
            for line in self.stderr_text().splitlines():
                if m := regex.search(line):
                    found.append(m)
                    return True
            return False

        self.wait_until(seen, timeout_s, what=f"showing {regex.pattern!r} on stderr")
        return found[0]


@functools.cache
def realtime_prefix() -> list[str]:
    """``chrt -f 10`` when this machine lets us use it, else nothing.

    The supervisor holds after 15 ms without a sensor frame (3 IMU periods). On a
    loaded 2-core machine at normal priority the simulator's frames reach the agent
    with gaps of 15-30 ms many times a minute (measured: 24 gaps > 15 ms in 15 s
    at load 4), which holds the robot for a real reason that is not the one under
    test or demonstrated. Robots run these loops at real-time priority; so do the
    demo's and the live tests' sim and agent, where the machine allows it.
    """
    try:
        ok = subprocess.run(["chrt", "-f", "10", "true"], capture_output=True, timeout=5, check=False).returncode == 0
    except (OSError, subprocess.SubprocessError):
        ok = False
    return ["chrt", "-f", "10"] if ok else []
