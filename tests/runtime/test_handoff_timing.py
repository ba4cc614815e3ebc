"""The hand-off aligned timing table against synthetic timing with a known cost."""

from __future__ import annotations

import numpy as np
import pytest

from seatctl.runtime.handoff_timing import OFFSETS, handoff_timing

BLOCK = 250
PERIOD_S = 1e-3


def _synthetic(cost_s: float, gap_blocks: tuple[int, ...] = ()) -> tuple[np.ndarray, ...]:
    # 40 blocks of ticks with 5 us wake-ups, and `cost_s` more on the tick after every
    # hand-off; the blocks in `gap_blocks` were dropped (absent from the file).
    tick = np.arange(40 * BLOCK, dtype=np.int64)
    keep = ~np.isin(tick // BLOCK, gap_blocks)
    wake = np.full(tick.size, 5e-6)
    wake[(tick % BLOCK == 0) & (tick > 0)] += cost_s
    compute = np.full(tick.size, 40e-6)
    return tick[keep], wake[keep], compute[keep]


def test_the_tick_after_a_hand_off_shows_its_cost_and_no_other() -> None:
    tick, wake, compute = _synthetic(200e-6)
    h = handoff_timing(tick, wake, compute, BLOCK, PERIOD_S)
    assert h.handoffs == 40
    after = h.offsets.index(1)
    assert h.wake_mean_s[after] == pytest.approx(205e-6)
    assert h.wake_median_s[after] == pytest.approx(205e-6)
    for i, offset in enumerate(OFFSETS):
        if offset != 1:
            assert h.wake_mean_s[i] == pytest.approx(5e-6)
        assert h.compute_mean_s[i] == pytest.approx(40e-6)
    assert h.typical_wake_median_s == pytest.approx(5e-6)


def test_late_wake_ups_after_hand_offs_are_counted_against_chance() -> None:
    tick, wake, compute = _synthetic(2e-3)
    h = handoff_timing(tick, wake, compute, BLOCK, PERIOD_S)
    assert h.late_wakeups == 39 and h.late_near_handoff == 39
    assert h.near_fraction_by_chance == pytest.approx(5 / BLOCK)


def test_dropped_blocks_do_not_shift_the_alignment() -> None:
    tick, wake, compute = _synthetic(200e-6, gap_blocks=(7, 8, 20))
    h = handoff_timing(tick, wake, compute, BLOCK, PERIOD_S)
    after = h.offsets.index(1)
    assert h.wake_median_s[after] == pytest.approx(205e-6)
    assert h.wake_mean_s[h.offsets.index(2)] == pytest.approx(5e-6)
