"""Child processes: readiness on stderr, stop by id (SIGTERM, then SIGKILL), whole group, free ports."""

from __future__ import annotations

import signal
import socket
import sys
import threading
import time
from pathlib import Path

import pytest

from shared.discovery import RobotChange, RobotWatcher, discover
from shared.proc import ChildFailed, ChildProcess, free_port, stairpilot_argv

pytestmark = pytest.mark.live

WAIT_S = 10.0  # a child python importing zenoh starts in well under a second
REPO = Path(__file__).resolve().parents[1]

# A stand-in for an agent: joins zenoh, declares its liveliness token, says so on stderr, idles.
TOKEN_CHILD = """
import sys, threading
from shared.zenoh_config import make_config, open_session
session = open_session(make_config(connect_ports=[int(sys.argv[1])]))
token = session.liveliness().declare_token(f"stairpilot/{sys.argv[2]}/alive")
print("agent ready", file=sys.stderr, flush=True)
threading.Event().wait()
"""


def python(code: str, *args: str) -> list[str]:
    return [sys.executable, "-c", code, *args]


def is_dead(pid: int) -> bool:
    """Gone, or a zombie nobody reaped yet (a container's init may not reap)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except FileNotFoundError:
        return True
    return stat.rsplit(")", 1)[1].split()[0] == "Z"


def test_a_child_agent_is_discovered_and_goes_away_when_stopped(child_processes, zenoh_sessions, zenoh_port):
    me = zenoh_sessions(listen_port=zenoh_port)
    changed = threading.Event()
    with RobotWatcher(me, on_change=changed.set) as watcher:
        child = child_processes(python(TOKEN_CHILD, str(zenoh_port), "sim-7"), name="agent", cwd=REPO)
        child.wait_for_line(r"agent ready", WAIT_S)
        deadline = time.monotonic() + WAIT_S
        while watcher.robots() != ["sim-7"] and time.monotonic() < deadline:
            changed.wait(0.05)
        assert discover(me, 1.0) == ["sim-7"]

        status = child.stop()
        assert status == -signal.SIGTERM and not child.running
        deadline = time.monotonic() + WAIT_S  # the socket closes with the process: token gone in ms
        while watcher.robots() and time.monotonic() < deadline:
            changed.wait(0.05)
        assert watcher.changes() == [RobotChange("sim-7", True), RobotChange("sim-7", False)]
        assert discover(me, 1.0) == []
    assert child.stop() == status  # idempotent, and signals nothing the second time


def test_a_child_ignoring_sigterm_is_killed_after_the_bound(child_processes):
    child = child_processes(
        python("import signal, sys, threading\n"
               "signal.signal(signal.SIGTERM, signal.SIG_IGN)\n"
               "print('up', file=sys.stderr, flush=True)\n"
               "threading.Event().wait()"),
        stop_timeout_s=0.3,
    )
    child.wait_for_line("up", WAIT_S)
    t0 = time.monotonic()
    assert child.stop() == -signal.SIGKILL
    assert 0.3 <= time.monotonic() - t0 < 3.0


GRANDCHILD = ("import signal, sys, threading; signal.signal(signal.SIGTERM, signal.SIG_IGN); "
              "print('grandchild deaf', file=sys.stderr, flush=True); threading.Event().wait()")


def test_stop_takes_the_childs_own_children_with_it(child_processes):
    """Even one that ignores SIGTERM and outlives its parent: the group is swept with SIGKILL."""
    child = child_processes(
        python("import subprocess, sys, threading\n"
               f"g = subprocess.Popen([sys.executable, '-c', {GRANDCHILD!r}])\n"
               "print('grandchild', g.pid, file=sys.stderr, flush=True)\n"
               "threading.Event().wait()"),
    )
    grandchild = int(child.wait_for_line(r"grandchild (\d+)", WAIT_S).group(1))
    child.wait_for_line("grandchild deaf", WAIT_S)  # it ignores SIGTERM from here on
    assert not is_dead(grandchild)
    child.stop()
    deadline = time.monotonic() + WAIT_S
    while not is_dead(grandchild) and time.monotonic() < deadline:
        time.sleep(0.01)
    assert is_dead(grandchild)


def test_a_child_that_dies_before_ready_fails_with_its_stderr(child_processes):
    child = child_processes(python("import sys; print('no stairs profile', file=sys.stderr); sys.exit(3)"))
    with pytest.raises(ChildFailed, match=r"exited with status 3 before .*\n.*no stairs profile"):
        child.wait_for_line("ready", WAIT_S)


def test_a_child_never_ready_fails_after_the_timeout(child_processes):
    child = child_processes(python("import threading; threading.Event().wait()"))
    t0 = time.monotonic()
    with pytest.raises(ChildFailed, match=r"was not showing 'ready' on stderr within 0.3 s"):
        child.wait_for_line("ready", 0.3)
    assert time.monotonic() - t0 < 3.0
    assert child.running  # a timeout is the caller's to act on; teardown stops it


def test_stairpilot_subcommand_runs_with_logs_in_files(tmp_path):
    with ChildProcess(stairpilot_argv("profiles"), name="profiles", log_dir=tmp_path) as child:
        child.wait_until(lambda: not child.running, WAIT_S, what="finished")
    assert child.returncode == 0
    assert "kenaf" in child.stdout_text()
    assert (tmp_path / "profiles.stdout").exists() and (tmp_path / "profiles.stderr").exists()


def test_free_port_is_bindable_on_loopback():
    port = free_port()
    assert 1 <= port <= 65535
    with socket.socket() as s:
        s.bind(("127.0.0.1", port))
