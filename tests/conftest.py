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


# ---------------------------------------------------------------- simulator driver node


SIM_READY_TIMEOUT_S = 30.0  # imports and a first zenoh connect on 2 busy cores


@pytest.fixture
def sim_node(child_processes, zenoh_sessions, zenoh_port):
    """``start(*args, robot_id="sim-test", stairs="paper-30-200")`` -> (child, session): a
    ``stairpilot sim`` on this test's port and a test session listening there. Returns once the
    node printed "ready", its liveliness token is seen and it subscribes to its actuator key;
    the child is stopped (by its id) at teardown."""
    from shared import keys
    from shared.discovery import wait_for_subscriber, wait_for_token
    from shared.proc import stairpilot_argv

    def start(*args: str, robot_id: str = "sim-test", stairs: str = "paper-30-200"):
        session = zenoh_sessions(listen_port=zenoh_port)
        argv = stairpilot_argv("sim", "--stairs", stairs, "--robot-id", robot_id,
                               "--zenoh-port", str(zenoh_port), *args)
        child = child_processes(argv, name=f"sim-{robot_id}")
        child.wait_for_line(r"ready", timeout_s=SIM_READY_TIMEOUT_S)
        child.wait_until(lambda: wait_for_token(session, keys.sim_alive(robot_id), 0.2), 10.0, "alive")
        assert wait_for_subscriber(session, keys.actuators(robot_id), 10.0)
        return child, session

    return start


# ---------------------------------------------------------------- agent node (live tests)


@pytest.fixture(scope="module")
def agent_with_stand_in(tmp_path_factory):
    """One ``stairpilot agent`` child for a test module, on a port of its own, with a stand-in
    driver (level frames at the IMU rate) in this process: an ``agent_live_helpers.Live``."""
    from agent_live_helpers import start_live

    started: list[ChildProcess] = []
    sessions: list[zenoh.Session] = []
    log_dir = tmp_path_factory.mktemp("agent-logs")

    def start(argv: list[str], *, name: str = "child", **kw) -> ChildProcess:
        child = ChildProcess(argv, name=name, log_dir=log_dir, **kw)
        started.append(child)
        return child.start()

    def open_(*, listen_port: int | None = None) -> zenoh.Session:
        session = open_session(make_config(listen_port=listen_port))
        sessions.append(session)
        return session

    live = None
    try:
        live = start_live(start, open_, free_port(), "standin")
        yield live
    finally:
        if live is not None:
            live.close()
        for child in reversed(started):
            child.stop()
        for session in sessions:
            session.close()
