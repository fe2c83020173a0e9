"""set_stairs planned off the control loop: a worker process computes the plans, the loop polls.

Planning both directions of a flight takes 10-50 ms (robot_agent.laws.plan): inside
a control tick that is 2-10 missed ticks, and an abort arriving meanwhile would wait
for it. So the agent node hands each set_stairs to :class:`StairsPlanner`, which runs
the pure :func:`robot_agent.core.commands.plan_stairs` in a worker process (its own
interpreter: a thread would share the loop's GIL, and a CPU-bound planner holds it
for the switch interval, 5 ms, at a time). The loop asks :meth:`StairsPlanner.result`
each tick — never waiting — and gives the command to the core with the ready plan
(``OperatorInputs.plans``); the core stays pure and plans itself when given none.

If the worker cannot be used (it has not finished starting — a second or more
on a loaded machine —, it failed to start, died, or is slower than
:data:`PLAN_TIMEOUT_S`), the command goes to the core without a plan and is
planned there, in the tick, as before: slower, never wrong.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import time
from collections.abc import Callable
from concurrent.futures import Future, ProcessPoolExecutor
from typing import TYPE_CHECKING

from shared import messages as m
from shared.profiles import RobotProfile

if TYPE_CHECKING:  # imported where used: the worker lowers its priority before it imports the planner
    from robot_agent.core.commands import StairsPlan

PLAN_TIMEOUT_S = 1.0  # after this, plan in the tick instead (a stuck or overloaded worker); under
# the client's command timeout, so that the operator still gets the answer


WORKER_NICENESS = 15  # planning gives way to the control loop, the drivers and the operator's client


_ROBOT: RobotProfile | None = None  # the worker's robot, given once at its start


def _start_worker(robot: RobotProfile) -> None:
    """Ctrl-C reaches the whole process group: the agent shuts the worker down itself. And the
    worker yields the CPU to everything else on the robot: on two cores, a planner at the
    agent's own priority slowed an abort during set_stairs from ~1 to ~8 ms at p99. The robot
    profile is sent once, here, not pickled with every command."""
    global _ROBOT
    _ROBOT = robot
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        os.nice(WORKER_NICENESS)
    except OSError:  # pragma: no cover - not permitted here: plan at the same priority
        pass


def _warm_up() -> bool:
    import robot_agent.core.commands  # noqa: F401  importing the planner in the worker is the point

    return True


def _plan(incline_rad: float, pitch_m: float, steps: int) -> StairsPlan:
    from robot_agent.core.commands import plan_stairs

    assert _ROBOT is not None
    return plan_stairs(_ROBOT, incline_rad, pitch_m, steps)


class StairsPlanner:
    """One worker process planning set_stairs commands for one robot (module docstring)."""

    def __init__(self, robot: RobotProfile, *, clock: Callable[[], float] = time.monotonic,
                 say: Callable[[str], None] = lambda _line: None) -> None:
        self.robot, self.clock, self.say = robot, clock, say
        self._pool: ProcessPoolExecutor | None = None
        self._warm: Future[bool] | None = None  # the worker has started and imported the planner
        self._jobs: dict[int, tuple[Future[StairsPlan] | None, float]] = {}  # id(cmd) -> (future, submitted at)
        self.planned = self.inline = 0  # commands planned by the worker / left to the core

    def start(self) -> StairsPlanner:
        """Start the worker and import the planner there now, not at the first set_stairs."""
        try:
            method = "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"
            self._pool = ProcessPoolExecutor(1, mp_context=multiprocessing.get_context(method),
                                             initializer=_start_worker, initargs=(self.robot,))
            self._warm = self._pool.submit(_warm_up)
        except (OSError, RuntimeError) as exc:  # pragma: no cover - no processes allowed here
            self.say(f"set_stairs will be planned in the control tick: no planner process ({exc})")
            self._pool = None
        return self

    @property
    def ready(self) -> bool:
        """The worker is up: a command submitted now is planned there."""
        return self._pool is not None and self._warm is not None and self._warm.done()

    def submit(self, cmd: m.SetStairs) -> None:
        """Start planning ``cmd``'s values (no-op without a ready worker: the core will plan it)."""
        future = None
        if self.ready:
            try:
                future = self._pool.submit(_plan, cmd.incline_rad, cmd.pitch_m, cmd.steps)
            except RuntimeError as exc:  # the pool broke (a worker died): the core plans from now on
                self.say(f"set_stairs planned in the control tick from now on: {exc}")
                self._pool = None
        self._jobs[id(cmd)] = (future, self.clock())

    def result(self, cmd: m.SetStairs) -> tuple[bool, StairsPlan | None]:
        """(done, plan): done when the command may go to the core now — with its plan, or
        None to plan it there (no worker, a failure, the timeout)."""
        future, since = self._jobs.get(id(cmd), (None, 0.0))
        if future is not None and not future.done():
            if self.clock() - since < PLAN_TIMEOUT_S:
                return False, None
            future.cancel()
            self.say(f"set_stairs not planned within {PLAN_TIMEOUT_S:g} s by the planner: planned in the tick")
            future = None
        known = self._jobs.pop(id(cmd), None) is not None
        if future is None:
            self.inline += known
            return True, None
        try:
            planned = future.result(timeout=0)
        except Exception as exc:  # noqa: BLE001 - whatever broke the worker, the core can still plan
            self.say(f"set_stairs planned in the tick: the planner failed ({exc!r})")
            self.inline += 1
            return True, None
        self.planned += 1
        return True, planned

    def close(self) -> None:
        pool, self._pool = self._pool, None
        self._jobs.clear()
        if pool is not None:
            pool.shutdown(wait=False, cancel_futures=True)
