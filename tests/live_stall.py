"""The one failure a live test may be rerun for: the operating system stalled a real-time process.

Not a test module. On a shared 2-core machine a process is now and then not scheduled for
15 ms to hundreds of ms (CPU steal, other jobs). The agent then rightly holds the robot
(``sensor_stale``: no IMU frame for 3 periods; ``loop_overrun``: its own ticks late), or the
simulator reports missed deadlines, or a bounded wait of the test expires. Such a run says
nothing about the code, so it may be run again; any other failure may not.

A live test that can lose such a race:

* raises :class:`LiveStall` where it sees the stall, with a message that names it (the hold and
  its time, the missed deadlines), usually through :func:`stall_explains` around its checks;
* carries :data:`rerun_on_stall`, which reruns it (twice at most) on a LiveStall only. pytest
  reports each rerun: ``R`` in the progress line, ``N rerun`` in the final line, and with ``-rR``
  (in the addopts) the test and its stall in the short summary.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager

import pytest

from shared.messages import Event, EventKind, HoldReason, PauseReason

# The holds a stalled machine causes, not the behaviour a live test is about; and the automatic
# pauses (docs/safety.md, "Graded responses") that a shorter stall causes: they add a "paused"
# phase to the climb and delay it.
SCHEDULING_HOLDS = frozenset({HoldReason.SENSOR_STALE.value, HoldReason.LOOP_OVERRUN.value})
SCHEDULING_PAUSES = frozenset({PauseReason.SENSOR_GAP.value, PauseReason.LOOP_OVERRUN.value})
# How an agent's hold event reads in text (robot_agent.core.agent_core: "safe hold: <reason> (<detail>)"),
# as the demo's narration and the mission result's reason print it; a pause: "paused: <reason> (...)".
SCHEDULING_HOLD_TEXT = re.compile(r"(?:safe hold|paused): (?:%s)\b.*"
                                  % "|".join(sorted(SCHEDULING_HOLDS | SCHEDULING_PAUSES)))


class LiveStall(AssertionError):
    """A live test lost a race with the operating system (a scheduling hold, a missed deadline)."""


# pytest-rerunfailures matches ``only_rerun`` against "<exception type name>: <message>" of the
# failure and each exception it was raised from.
rerun_on_stall = pytest.mark.flaky(reruns=2, reruns_delay=1, only_rerun=[r"^LiveStall: "])


def scheduling_holds(events: Iterable[Event]) -> list[str]:
    """The agent's holds (and automatic pauses) for a scheduling reason, as "<stamp s> <text>"."""
    return [f"{e.stamp_s:.3f} {e.text}" for e in events
            if (e.kind is EventKind.HOLD and e.code in SCHEDULING_HOLDS)
            or (e.kind is EventKind.PAUSE and e.code in SCHEDULING_PAUSES and e.text.startswith("paused"))]


def scheduling_holds_in_text(text: str) -> list[str]:
    """The scheduling holds a process's printed lines name (the demo's narration, a mission's reason)."""
    return [m.group(0) for m in SCHEDULING_HOLD_TEXT.finditer(text)]


@contextmanager
def stall_explains(evidence: Callable[[], Iterable[str] | str | None]) -> Iterator[None]:
    """An AssertionError inside becomes a LiveStall if ``evidence()`` (called then) names a stall:
    a non-empty string or list of what showed it. Without evidence the failure stays what it is."""
    try:
        yield
    except LiveStall:
        raise
    except AssertionError as exc:
        found = evidence()
        if isinstance(found, str):
            found = [found] if found else []
        found = list(found or [])
        if found:
            raise LiveStall(f"the machine stalled a real-time process ({'; '.join(found)}), and then: {exc}") from exc
        raise
