"""The processes behind ``stairpilot demo``: the simulated robot and the agent, started and
always stopped; and :func:`settle`, which waits until the robot is at rest before a mission.

Both children join the demo's zenoh rendezvous port (which the demo holds as
the hub: the default one unless told otherwise, so monitors and consoles find
them), run in their own process groups with their output in log
files, and are stopped by PID: SIGTERM to the group, SIGKILL after a bound
(shared.proc.ChildProcess). Every start is reported through ``say`` with its PID.
"""

from __future__ import annotations

import tempfile
import threading
import time
from collections.abc import Callable
from contextlib import AbstractContextManager, nullcontext
from pathlib import Path

import zenoh

from shared import keys
from shared.client import HeartbeatPacer
from shared.discovery import wait_for_queryable, wait_for_token
from shared.messages import AT_REST_PHASES, STALE_AFTER_S, Phase, SupervisorState
from shared.proc import ChildProcess, realtime_prefix, stairpilot_argv
from shared.zenoh_config import PORT_ENV

READY_TIMEOUT_S = 60.0  # a cold start (imports, profile load, zenoh) takes 1-3 s; CI machines are slower
STOP_TIMEOUT_S = 5.0  # SIGTERM grace per child before SIGKILL
READINESS_NAME = "launcher"  # the operator name in the abort key whose queryable says the agent is up


class DemoNodes:
    """The sim and agent children of one demo, on rendezvous ``port``; a context manager that
    stops every child it started, whatever happens."""

    def __init__(self, *, robot: str, stairs: str, seed: int, robot_id: str, port: int,
                 say: Callable[[str], None], log_dir: str | Path | None = None,
                 guard: Callable[[], AbstractContextManager[object]] = nullcontext,
                 heading_error_deg: float = 0.0, rerun_args: Callable[[str], list[str]] = lambda _name: []) -> None:
        """``guard()`` wraps each process start (the demo defers signals in it, so no child is left
        started but untracked); the waits for readiness are outside it. ``heading_error_deg``: the
        simulated robot's heading error ϕ at the start (degrees, + = yawed left). ``rerun_args(name)``:
        the ``--rerun`` flags of the child called ``name`` (none by default)."""
        self.robot, self.stairs, self.seed, self.robot_id, self.port = robot, stairs, seed, robot_id, port
        self.heading_error_deg = heading_error_deg
        self.rerun_args = rerun_args
        self._say = say
        self._guard = guard
        self.log_dir = Path(log_dir) if log_dir else Path(tempfile.mkdtemp(prefix="stairpilot-demo-"))
        self.sim: ChildProcess | None = None
        self.agent: ChildProcess | None = None
        self.started: list[ChildProcess] = []
        self._lock = threading.Lock()  # stop_all may come from a signal while a start runs

    def _start(self, name: str, argv: list[str]) -> ChildProcess:
        child = ChildProcess(argv, name=name, log_dir=self.log_dir, env={PORT_ENV: str(self.port)},
                             stop_timeout_s=STOP_TIMEOUT_S)
        with self._guard(), self._lock:
            self.started.append(child)
            child.start()
        self._say(f"started {name} (pid {child.pid}); log {child.stderr_path}")
        return child

    def start_sim(self, placement: str) -> ChildProcess:
        """Start the simulated robot placed to ``placement`` ("ascend" or "descend") and wait for it."""
        # real-time priority where allowed (shared.proc.realtime_prefix says why)
        name = f"sim-{placement}"
        self.sim = self._start(name, [*realtime_prefix(), *stairpilot_argv(
            "sim", "--robot", self.robot, "--stairs", self.stairs, "--seed", str(self.seed),
            "--robot-id", self.robot_id, "--placement", placement, "--heading-error", repr(self.heading_error_deg),
            "--zenoh-port", str(self.port), *self.rerun_args(name))])
        self.sim.wait_for_line(r"ready", READY_TIMEOUT_S)
        return self.sim

    def start_agent(self, session: zenoh.Session, name: str = "agent") -> ChildProcess:
        """Start the agent and wait until it is discoverable and answers commands."""
        self.agent = self._start(name, [*realtime_prefix(), *stairpilot_argv(
            "agent", "--robot", self.robot, "--robot-id", self.robot_id, "--zenoh-port", str(self.port),
            *self.rerun_args(name))])
        self.agent.wait_until(lambda: wait_for_token(session, keys.alive(self.robot_id), 0.2), READY_TIMEOUT_S,
                              what="discoverable")
        abort_key = keys.operator_command(self.robot_id, "abort", READINESS_NAME)  # any name: the agent serves all
        self.agent.wait_until(lambda: wait_for_queryable(session, abort_key, 0.2),
                              READY_TIMEOUT_S, what="answering commands")
        return self.agent

    def stop_sim(self) -> None:
        if self.sim is not None:
            self._stop(self.sim)
            self.sim = None

    def _stop(self, child: ChildProcess) -> None:
        status = child.stop()
        self._say(f"stopped {child.name} (pid {child.pid}, exit {status})")

    def stop_all(self) -> None:
        """Stop every child started, newest first, by PID (idempotent). Inside ``guard()``: a stop
        interrupted half-way would be taken as done by the next call."""
        with self._guard():
            with self._lock:
                children = list(reversed(self.started))
            for child in children:
                if child.running:
                    self._stop(child)
                else:
                    child.stop()  # exited by itself: still sweep its group (a no-op when done)

    def __enter__(self) -> DemoNodes:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop_all()


# ---------------------------------------------------------------- before a mission

SETTLE_S = 2.0  # the robot must look idle and unheld this long before a mission starts
SETTLE_TIMEOUT_S = 20.0  # per try
SETTLE_TRIES = 3
SETTLE_POLL_S = 0.02


class NotSettled(RuntimeError):
    """The robot did not come to rest, unheld, before a mission."""


def settle(client, say: Callable[[str], None], *, clock: Callable[[], float] = time.monotonic,
           sleep: Callable[[float], None] = time.sleep) -> int:
    """Wait until ``client``'s robot has been idle (or completed), unheld and with fresh telemetry for
    SETTLE_S; a safe hold it came up with (nothing has moved yet: e.g. a sensor frame late while the
    just-started processes warm up) is reset, as an operator at the console would. Returns the number
    of resets; NotSettled after SETTLE_TRIES tries. Times in s."""
    pacer = HeartbeatPacer()
    for resets in range(SETTLE_TRIES):
        steady_since = start = clock()
        while True:
            now = clock()
            sample = client.latest_telemetry()
            tel = sample.telemetry if sample is not None else None
            if tel is not None and tel.phase is Phase.SAFE_HOLD:
                break
            fresh = sample is not None and now - sample.received_s < STALE_AFTER_S
            if not (fresh and tel.phase in AT_REST_PHASES and tel.supervisor is SupervisorState.OK):
                steady_since = now
            elif now - steady_since >= SETTLE_S:
                return resets
            if now - start > SETTLE_TIMEOUT_S:
                raise NotSettled(f"robot {client.robot_id} not at rest with fresh telemetry within "
                                 f"{SETTLE_TIMEOUT_S:g} s")
            sleep(SETTLE_POLL_S)
        say(f"the robot came up holding ({tel.hold_reason.value}) before anything moved: "
            "reset, as an operator would")
        for send in (client.take_control, client.reset, client.release_control):
            if pacer.due(clock()):
                client.beat()
            r = send()
            if not r.accepted:
                say(r.describe())
        sleep(SETTLE_POLL_S)
    raise NotSettled(f"robot {client.robot_id} kept coming up in safe hold ({SETTLE_TRIES} resets)")
