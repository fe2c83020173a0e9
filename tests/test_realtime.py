"""shared.realtime: the one deadline schedule (both policies), hand-over queue, histogram,
rate limiter and node report. Counted in ticks and given times: no clock, no sleep."""

from __future__ import annotations

import numpy as np
import pytest

from shared.realtime import DeadlineSchedule, HandoverQueue, Histogram, NodeReport, RateLimiter

DT = 0.005  # 200 Hz


# ---------------------------------------------------------------- deadlines, both policies


@pytest.mark.parametrize("catch_up_s", [0.0, 0.25])
def test_deadlines_are_absolute_so_late_starts_never_accumulate_into_drift(catch_up_s):
    sched = DeadlineSchedule(DT, start_s=100.0, max_catch_up_s=catch_up_s)
    for k in range(1, 20001):
        due = sched.deadline_s
        assert due == pytest.approx(100.0 + k * DT, abs=1e-9)
        start = sched.start_tick(due + 0.3 * DT)  # every tick wakes 1.5 ms late
        assert not start.missed and start.skipped == 0
    assert sched.missed == sched.skipped == 0 and sched.ticks == 20000
    assert sched.deadline_s == pytest.approx(100.0 + 20001 * DT, abs=1e-9)  # 100 s on: no drift


def test_a_driver_catches_a_short_delay_up_at_once_and_keeps_its_deadlines():
    sched = DeadlineSchedule(DT, start_s=0.0, max_catch_up_s=0.25)
    sched.start_tick(DT)
    start = sched.start_tick(0.0101 + DT)  # tick 2 (due 10 ms) starts at 15.1 ms
    assert start.missed and start.late_s == pytest.approx(0.0051)
    assert sched.wait_s(0.0152) == 0.0  # tick 3 (due 15 ms) runs at once
    assert not sched.start_tick(0.0152).missed
    assert sched.wait_s(0.0153) == pytest.approx(0.0047)  # tick 4 keeps its own deadline, 20 ms
    assert (sched.missed, sched.skipped) == (1, 0)


def test_a_driver_drops_the_backlog_of_a_long_stall_instead_of_bursting_it_out():
    sched = DeadlineSchedule(DT, start_s=0.0, max_catch_up_s=0.25)
    start = sched.start_tick(1.0 + DT)  # a 1 s stall before the first tick
    assert start.missed and start.skipped == 200
    assert 0.0 < sched.wait_s(1.0051) <= DT  # the schedule moved on: the next tick waits again


def test_a_controller_skips_every_lost_slot_instead_of_bursting():
    s = DeadlineSchedule(DT, 0.0)  # no catch-up
    s.start_tick(DT)  # tick 1 on time
    start = s.start_tick(2 * DT + 7.5 * DT)  # tick 2 starts 7.5 periods late
    assert start.missed and start.skipped == 7 and start.late_s == pytest.approx(7.5 * DT)
    assert s.deadline_s == pytest.approx(10 * DT)  # the next slot still ahead, in phase
    assert not s.start_tick(10 * DT).missed  # ... and on time again: one late tick, not a burst of eight
    assert (s.missed, s.skipped) == (1, 7)


def test_exactly_one_period_late_is_late():
    assert DeadlineSchedule(DT, 0.0).start_tick(2 * DT).missed  # deadline DT, started at 2 DT
    assert not DeadlineSchedule(DT, 0.0).start_tick(1.999 * DT).missed


def test_aligning_puts_ticks_half_a_period_after_the_frames():
    s = DeadlineSchedule(DT, 0.0)
    s.start_tick(DT)
    frame_at = 1.0 + 0.3 * DT  # a frame arrived here; the next frames come every DT after it
    s.align(frame_at, 0.5 * DT, now_s=1.0 + 0.4 * DT)
    assert s.deadline_s == pytest.approx(frame_at + 0.5 * DT)
    assert not s.start_tick(s.deadline_s).missed and s.missed == 0  # moving the phase is not lateness
    s.align(frame_at, 0.5 * DT, now_s=frame_at + 3.7 * DT)  # aligned later: the next such time ahead
    assert s.deadline_s == pytest.approx(frame_at + 4.5 * DT)


@pytest.mark.parametrize("period, catch_up", [(0.0, 0.0), (-1.0, 0.0), (float("nan"), 0.0), (DT, -0.1)])
def test_a_schedule_refuses_a_period_or_catch_up_that_is_not_a_time(period, catch_up):
    with pytest.raises(ValueError, match="expected a finite time"):
        DeadlineSchedule(period, 0.0, max_catch_up_s=catch_up)


# ---------------------------------------------------------------- queue, histogram, limiter, report


def test_the_handover_queue_keeps_the_newest_and_counts_what_it_dropped():
    q = HandoverQueue(maxlen=4)
    for i in range(10):
        q.put(bytes([i]))
    assert q.drain() == [bytes([i]) for i in range(6, 10)]
    assert q.dropped == 6 and q.drain() == []


def test_histogram_quantiles_agree_with_the_exact_ones_within_a_bin():
    rng = np.random.default_rng(7)
    values = rng.gamma(2.0, 0.0002, 5000)  # tick-time-like: mostly 0.1-1 ms, a long tail
    h = Histogram(bin_s=10e-6)
    for v in values:
        h.add(float(v))
    for q in (0.5, 0.99):
        assert h.quantile(q) == pytest.approx(float(np.quantile(values, q)), abs=10e-6)
    assert h.max_s == pytest.approx(values.max())


def test_refusal_lines_are_rate_limited_and_say_how_many_were_held_back():
    limiter = RateLimiter(1.0)
    admitted = [limiter.admit(0.005 * i) for i in range(400)]  # a 200 Hz flood for 2 s
    lines = [(i, held) for i, held in enumerate(admitted) if held is not None]
    assert lines == [(0, 0), (200, 199)]


def test_the_node_report_line_gives_loop_health_and_the_nodes_own_tallies():
    r = NodeReport(node="sim", wall_time_s=10.0, ticks=2000, missed_deadlines=3, skipped_ticks=1,
                   tick_p50_s=0.0001, tick_p99_s=0.0004, tick_max_s=0.002, late_p99_s=0.0011, cpu_s=2.5,
                   counts={"frames_published": 2001, "frame_age_p99_s": 0.0021}, where="at t = 10.00 s")
    line = r.line()
    assert line.startswith("stopped at t = 10.00 s after 10.00 s wall, 2000 ticks: 3 missed deadlines, 1 skipped")
    assert "tick p50 0.10 ms, p99 0.40 ms, max 2.00 ms" in line and "cpu 2.50 s (25.0 %)" in line
    assert line.endswith("frames published 2001, frame age p99 2.10 ms")
