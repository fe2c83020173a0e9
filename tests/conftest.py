"""Shared fixtures. One section per area; each fixture cleans up everything it made.

Zenoh fixtures open real sessions on loopback (127.0.0.1) with multicast
scouting off, on ports no other test uses, and close them at teardown.
Process fixtures stop every child they started, by its id.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator

import pytest
import zenoh

from shared.proc import ChildProcess, free_port
from shared.zenoh_config import make_config, open_session

# ---------------------------------------------------------------- zenoh


@pytest.fixture
def zenoh_port() -> int:
    """A loopback port of this test's own, for a listening session or a rendezvous."""
    return free_port()


SessionFactory = Callable[..., zenoh.Session]


@pytest.fixture
def zenoh_sessions() -> Iterator[SessionFactory]:
    """``open(listen_port=None, connect_ports=())`` -> a loopback peer session, closed at teardown."""
    opened: list[zenoh.Session] = []

    def open_(*, listen_port: int | None = None, connect_ports: Iterable[int] = ()) -> zenoh.Session:
        session = open_session(make_config(listen_port=listen_port, connect_ports=connect_ports))
        opened.append(session)
        return session

    yield open_
    for session in reversed(opened):
        session.close()


@pytest.fixture
def zenoh_pair(zenoh_sessions: SessionFactory, zenoh_port: int) -> tuple[zenoh.Session, zenoh.Session]:
    """(robot side, operator side): two connected peer sessions; the first listens."""
    robot = zenoh_sessions(listen_port=zenoh_port)
    operator = zenoh_sessions(connect_ports=[zenoh_port])
    return robot, operator


# ---------------------------------------------------------------- child processes


@pytest.fixture
def child_processes(tmp_path) -> Iterator[Callable[..., ChildProcess]]:
    """``start(argv, name=..., env=...)`` -> a started ChildProcess logging to tmp_path; all are
    stopped at teardown (SIGTERM to their group, SIGKILL after the bound)."""
    started: list[ChildProcess] = []

    def start(argv: list[str], *, name: str = "child", **kw) -> ChildProcess:
        child = ChildProcess(argv, name=name, log_dir=tmp_path / "logs", **kw)
        started.append(child)
        return child.start()

    yield start
    for child in reversed(started):
        child.stop()
