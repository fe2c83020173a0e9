"""The agent's watchdog (robot_agent.node.watchdog): checks counted on an injected clock, never slept."""

from __future__ import annotations

import pytest

from robot_agent.core.supervisor import SupervisorInputs, SupervisorLimits, SupervisorState, supervise
from robot_agent.node.watchdog import CHECK_PERIOD_S, LATCH_AFTER_S, TIMEOUT_S, LoopWatchdog
from shared.messages import HoldReason
from shared.profiles import load_robot

P = CHECK_PERIOD_S


def run_checks(wd: LoopWatchdog, ticks_at, n: int, start: int = 0, period: float = P):
    """``n`` checks ``period`` apart; ``ticks_at(k)`` is the loop's count at check k."""
    return [wd.check((start + k) * period, ticks_at(k)) for k in range(n)]


def test_a_loop_that_ticks_between_every_check_never_trips():
    wd = LoopWatchdog()
    verdicts = run_checks(wd, lambda k: k * 4, 500)  # 4 ticks of 5 ms per check of 20 ms
    assert not any(v.trip for v in verdicts) and wd.trips == 0


def test_a_stuck_loop_trips_on_the_first_check_past_the_timeout_and_latches_past_the_grace_time():
    wd = LoopWatchdog()  # timeout 0.12 s, latch after 0.25 s (Kenaf's grace time)
    verdicts = run_checks(wd, lambda k: min(k, 10) * 4, 30)  # the count stops at check 10
    first = next(k for k, v in enumerate(verdicts) if v.trip)
    # silent since check 10 (t = 0.2 s): the first check with silence ≥ 0.12 s is check 16
    assert first == 10 + round(TIMEOUT_S / P)
    assert (first - 10) * P <= TIMEOUT_S + P  # safe outputs within timeout + one check of the stall
    assert all(v.trip for v in verdicts[first:]), "the safe command goes on until the loop ticks"
    assert wd.trips == 1
    # a silence it saw up to the grace time: safe command, no latch (a transient: the loop's lateness
    # pauses); the first check past it latches
    latched = next(k for k, v in enumerate(verdicts) if v.latch)
    assert latched == 10 + round(LATCH_AFTER_S / P) + 1 and not any(v.latch for v in verdicts[:latched])
    assert "0.260 s while the watchdog ran, longer than 0.250 s" in verdicts[latched].why
    assert "after 0.120 s" in verdicts[latched].why


def latch_after_is_the_timeout(wd: LoopWatchdog) -> bool:
    return wd.latch_after_s == wd.timeout_s


def test_a_loop_that_has_not_ticked_yet_is_not_watched():
    # the agent starting up slowly (0.6 s before its first tick, e.g. a rerun file opening) is no
    # stall: nothing has been commanded yet; the watchdog arms with the first tick
    wd = LoopWatchdog()
    verdicts = run_checks(wd, lambda k: 0 if k < 30 else (k - 29) * 4, 60)
    assert not any(v.trip or v.latch for v in verdicts) and wd.trips == 0
    stuck = run_checks(wd, lambda k: 4, 30, start=60)  # after its first ticks it is watched again
    assert any(v.trip for v in stuck) and any(v.latch for v in stuck)


def test_latching_never_comes_before_the_trip():
    wd = LoopWatchdog(latch_after_s=0.0)  # a profile with pauses off (grace 0): latch at the trip
    verdicts = run_checks(wd, lambda k: min(k, 5), 20)
    first = next(k for k, v in enumerate(verdicts) if v.trip)
    assert latch_after_is_the_timeout(wd) and not verdicts[first].latch and verdicts[first + 1].latch


def test_the_loop_coming_back_clears_the_trip():
    wd = LoopWatchdog()
    counts = [0] * 8 + [1] * 10 + [2, 3, 4]
    verdicts = run_checks(wd, lambda k: counts[k], len(counts))
    assert verdicts[14].trip and not verdicts[-1].trip and not verdicts[-2].trip


def test_a_stall_of_the_whole_process_trips_but_does_not_latch():
    """The watchdog's own checks late too (SIGSTOP, a starved process): the safe command goes,
    the stall is graded by the loop's lateness instead of latched as seen."""
    wd = LoopWatchdog()
    assert not wd.check(0.0, 7).trip
    assert not wd.check(P, 7).trip  # one on-time check of silence
    v = wd.check(P + 0.3, 7)  # the next check came 0.3 s later: not watched
    assert v.trip and not v.latch
    v = wd.check(2 * P + 0.3, 7)
    assert v.trip and not v.latch, "40 ms watched of 0.32 s silence is below the timeout"


def test_a_silence_shorter_than_the_timeout_is_quiet():
    wd = LoopWatchdog()
    wd.check(0.0, 1)
    for k in range(1, round(TIMEOUT_S / P)):
        assert not wd.check(k * P, 1).trip


@pytest.mark.parametrize("period, timeout", [(0.0, 0.1), (0.2, 0.1), (0.1, 0.1)])
def test_a_check_period_not_below_the_timeout_is_refused(period, timeout):
    with pytest.raises(ValueError, match="check period"):
        LoopWatchdog(timeout, period)


def test_what_the_watchdog_saw_latches_loop_overrun_with_its_words():
    limits = SupervisorLimits.from_profile(load_robot("kenaf"))
    state = supervise(SupervisorState(), SupervisorInputs(t_s=0.0, newest_frame_t_s=0.0), limits)
    assert not state.holding
    held = supervise(state, SupervisorInputs(t_s=0.005, newest_frame_t_s=0.005, watchdog="loop stuck 0.12 s"),
                     limits)
    assert held.holding and held.reason is HoldReason.LOOP_OVERRUN and held.detail == "loop stuck 0.12 s"
    later = supervise(held, SupervisorInputs(t_s=0.01, newest_frame_t_s=0.01), limits)
    assert later.holding, "a hold latches until an operator resets"
