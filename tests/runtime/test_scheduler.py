"""Scheduler and clocks: absolute deadlines, skip-and-count overruns, no catch-up burst."""

from __future__ import annotations

import dataclasses
import time

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from seatctl.runtime.clock import Clock, MonotonicClock, VirtualClock
from seatctl.runtime.scheduler import Scheduler, TickTiming

PERIOD_NS = 1_000_000


def test_virtual_clock_jumps_to_deadline_and_never_runs_back() -> None:
    clock = VirtualClock(start_ns=5)
    clock.sleep_until_ns(100)
    assert clock.now_ns() == 100
    clock.sleep_until_ns(50)
    assert clock.now_ns() == 100
    clock.advance(7)
    assert clock.now_ns() == 107
    with pytest.raises(ValueError):
        clock.advance(-1)


def test_both_clocks_satisfy_the_protocol() -> None:
    assert isinstance(VirtualClock(), Clock)
    assert isinstance(MonotonicClock(0.0002), Clock)


def test_monotonic_clock_never_returns_before_the_deadline() -> None:
    clock = MonotonicClock(spin_s=0.0002)
    for _ in range(20):
        deadline = time.monotonic_ns() + 300_000
        clock.sleep_until_ns(deadline)
        assert time.monotonic_ns() >= deadline


def test_monotonic_clock_returns_at_once_for_a_past_deadline() -> None:
    clock = MonotonicClock(spin_s=0.0)
    before = clock.now_ns()
    clock.sleep_until_ns(before - 10_000_000)
    # Bounded by how long one Python call can take, not by any sleep.
    assert clock.now_ns() - before < 1_000_000_000


def test_deadlines_are_absolute_multiples_of_the_period() -> None:
    clock = VirtualClock(start_ns=1_000)
    sched = Scheduler(0.001, clock)
    sched.start()
    for k in range(50):
        timing = sched.wait()
        assert timing.tick == k
        assert timing.deadline_ns == 1_000 + (k + 1) * PERIOD_NS
        assert timing.wake_latency_s == 0.0
        assert timing.missed == 0
        clock.advance(300_000)  # compute shorter than the period: no drift either way
    assert sched.overruns == 0


def test_overrun_skips_missed_slots_without_a_catch_up_burst() -> None:
    clock = VirtualClock()
    sched = Scheduler(0.001, clock)
    sched.start(first_deadline_ns=PERIOD_NS)
    first = sched.wait()
    clock.advance(3_500_000)  # a 3.5-period compute
    late = sched.wait()
    # Woke at 4.5 ms for the 2 ms deadline: the 3 ms and 4 ms slots are gone.
    assert late.deadline_ns == 2 * PERIOD_NS
    assert late.wake_ns == 4_500_000
    assert late.wake_latency_s == pytest.approx(2.5e-3)
    assert late.missed == 2
    assert late.is_overrun
    nxt = sched.wait()
    # The next deadline is the first one still ahead (5 ms), not a past one.
    assert nxt.deadline_ns == 5 * PERIOD_NS
    assert nxt.wake_ns == nxt.deadline_ns
    assert nxt.missed == 0
    assert [first.tick, late.tick, nxt.tick] == [0, 1, 4]
    assert sched.overruns == 1
    assert sched.missed_total == 2


def test_late_wake_inside_the_period_is_not_an_overrun() -> None:
    clock = VirtualClock()
    sched = Scheduler(0.001, clock)
    sched.start(first_deadline_ns=PERIOD_NS)
    sched.wait()
    clock.advance(1_400_000)  # wake 0.4 ms late for the 2 ms deadline
    timing = sched.wait()
    assert timing.missed == 0
    assert timing.wake_latency_s == pytest.approx(0.4e-3)
    assert sched.wait().deadline_ns == 3 * PERIOD_NS


@settings(max_examples=200, deadline=None)
@given(st.lists(st.integers(min_value=0, max_value=10 * PERIOD_NS), min_size=1, max_size=60))
def test_next_deadline_is_always_in_the_future_and_slots_are_accounted(
    computes_ns: list[int],
) -> None:
    clock = VirtualClock()
    sched = Scheduler(0.001, clock)
    sched.start(first_deadline_ns=PERIOD_NS)
    served = 0
    missed = 0
    last: TickTiming | None = None
    for compute_ns in computes_ns:
        last = sched.wait()
        served += 1
        missed += last.missed
        assert last.wake_latency_s >= 0.0
        assert last.deadline_ns == (last.tick + 1) * PERIOD_NS
        assert sched.next_deadline_ns > last.wake_ns  # no burst: never aim at the past
        assert sched.next_deadline_ns - last.wake_ns <= PERIOD_NS
        clock.advance(compute_ns)
    assert last is not None
    # Every slot up to the next deadline was either served or skipped and counted
    # (the slots a late tick skips are the ones after the slot it serves).
    assert last.tick + 1 + last.missed == served + missed
    assert sched.next_deadline_ns == (served + missed + 1) * PERIOD_NS
    assert sched.missed_total == missed


def test_tick_timing_is_an_immutable_slotted_value() -> None:
    timing = Scheduler(0.001, VirtualClock()).wait()
    with pytest.raises(dataclasses.FrozenInstanceError):
        timing.tick = 3  # type: ignore[misc]
    assert not hasattr(timing, "__dict__")


def test_spin_with_an_explicit_clock_is_refused() -> None:
    with pytest.raises(ValueError, match="spin_s"):
        Scheduler(0.001, VirtualClock(), 0.0002)
    with pytest.raises(ValueError):
        Scheduler(0.0)


def test_default_clock_is_monotonic_with_the_spin_tail() -> None:
    sched = Scheduler(0.002, spin_s=0.0003)
    assert isinstance(sched.clock, MonotonicClock)
    assert sched.clock.spin_ns == 300_000
    assert sched.period_s == pytest.approx(0.002)


def test_real_clock_scheduler_keeps_absolute_deadlines() -> None:
    sched = Scheduler(0.001, spin_s=0.0002)
    sched.start()
    t0 = sched.next_deadline_ns
    slots = 0
    for _ in range(100):
        timing = sched.wait()
        # Whatever the VM's noise, deadlines stay on the grid and wake-ups after them.
        assert (timing.deadline_ns - t0) % PERIOD_NS == 0
        assert timing.wake_ns >= timing.deadline_ns
        slots += 1 + timing.missed
    assert (sched.next_deadline_ns - t0) // PERIOD_NS == slots
