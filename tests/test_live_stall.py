"""The rerun rule of the live tests (tests/live_stall.py), run on tests written here: a LiveStall
is rerun and each rerun is reported; any other failure is reported at once, never rerun."""

from __future__ import annotations

import pytest
from live_stall import LiveStall, scheduling_holds, scheduling_holds_in_text, stall_explains

from shared.messages import Event, EventKind, Phase

pytest_plugins = ["pytester"]

TESTS = '''
from live_stall import LiveStall, rerun_on_stall, stall_explains

RUNS = {"stall": 0, "plain": 0, "explained": 0, "unexplained": 0}


@rerun_on_stall
def test_stalls_once():
    RUNS["stall"] += 1
    if RUNS["stall"] == 1:
        raise LiveStall("the agent held: safe hold: sensor_stale")


@rerun_on_stall
def test_fails_for_a_reason_of_its_own():
    RUNS["plain"] += 1
    assert RUNS["plain"] == 0, "a fault in the code"


@rerun_on_stall
def test_fails_once_while_the_machine_stalled():
    RUNS["explained"] += 1
    with stall_explains(lambda: ["12.345 safe hold: loop_overrun (3 late ticks)"] if RUNS["explained"] == 1 else []):
        assert RUNS["explained"] == 2


@rerun_on_stall
def test_fails_without_a_stall_to_explain_it():
    RUNS["unexplained"] += 1
    with stall_explains(lambda: []):
        assert False, "no stall here"


def test_runs_counted():
    assert RUNS == {"stall": 2, "plain": 1, "explained": 2, "unexplained": 1}
'''


def test_only_a_live_stall_is_rerun_and_every_rerun_shows_in_the_summary(pytester):
    pytester.makeini("[pytest]\nasyncio_default_fixture_loop_scope = function\n")
    pytester.makepyfile(test_reruns=TESTS)
    result = pytester.runpytest("-p", "no:cacheprovider", "-rfER", "--rerun-show-tracebacks")  # the addopts
    assert result.parseoutcomes() == {"failed": 2, "passed": 3, "rerun": 2}
    # each rerun is listed with its cause, the stall named; then the run that passed
    result.stdout.fnmatch_lines([
        "*= rerun test summary info =*",
        "RERUN test_reruns.py::test_stalls_once",
        "E * live_stall.LiveStall: the agent held: safe hold: sensor_stale",
        "PASSED test_reruns.py::test_stalls_once",
        "RERUN test_reruns.py::test_fails_once_while_the_machine_stalled",
        "E * live_stall.LiveStall: the machine stalled a real-time process (12.345 safe hold: loop_overrun "
        "(3 late ticks)), and then: assert 1 == 2",
        "PASSED test_reruns.py::test_fails_once_while_the_machine_stalled",
        "*= short test summary info =*",
        "FAILED test_reruns.py::test_fails_for_a_reason_of_its_own - Assertion*",
        "FAILED test_reruns.py::test_fails_without_a_stall_to_explain_it - Assertion*",
        "*= 2 failed, 3 passed, 2 rerun in *",
    ])


def event(kind: EventKind, code: str, text: str, stamp_s: float = 1.0) -> Event:
    return Event(robot_id="r", seq=1, stamp_s=stamp_s, kind=kind, phase=Phase.SAFE_HOLD, text=text, code=code)


def test_only_the_holds_a_stalled_machine_causes_count():
    events = [event(EventKind.HOLD, "abort", "safe hold: abort (operator abort)"),
              event(EventKind.HOLD, "sensor_stale", "safe hold: sensor_stale (no IMU frame for 16 ms)", 2.5),
              event(EventKind.PHASE, "sensor_stale", "armed → safe_hold: sensor_stale"),
              event(EventKind.HOLD, "attitude_limit", "safe hold: attitude_limit (pitch 52°)"),
              event(EventKind.HOLD, "loop_overrun", "safe hold: loop_overrun (3 late ticks)", 4.0)]
    assert scheduling_holds(events) == ["2.500 safe hold: sensor_stale (no IMU frame for 16 ms)",
                                        "4.000 safe hold: loop_overrun (3 late ticks)"]


def test_holds_are_read_from_printed_lines_too():
    text = ("ascend: t+  0.5 s → armed: idle → armed\n"
            "ascend: t+  3.1 s hold: safe hold: sensor_stale (no IMU frame for 16 ms)\n"
            "the robot came up holding (sensor_stale) before anything moved: reset\n"
            "ascend: t+ 12.3 s hold: safe hold: abort (operator abort)\n")
    assert scheduling_holds_in_text(text) == ["safe hold: sensor_stale (no IMU frame for 16 ms)"]


def test_a_failure_without_evidence_of_a_stall_stays_a_plain_failure():
    with pytest.raises(AssertionError) as failed:
        with stall_explains(lambda: None):
            raise AssertionError("wrong phase")
    assert type(failed.value) is AssertionError
    with pytest.raises(LiveStall, match=r"stalled a real-time process \(missed 3 deadlines\).*wrong phase"):
        with stall_explains(lambda: "missed 3 deadlines"):
            raise AssertionError("wrong phase")
    with pytest.raises(ValueError):  # not a failed check: never explained away
        with stall_explains(lambda: "missed 3 deadlines"):
            raise ValueError("a bug")
