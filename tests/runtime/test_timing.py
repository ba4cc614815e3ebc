"""Timing histograms: percentiles against numpy.percentile on known data, windows."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from seatctl.runtime.timing import Histogram, TimingStats

BIN_S = 1e-6


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_percentiles_match_numpy_within_one_bin(seed: int) -> None:
    rng = np.random.default_rng(seed)
    # A long-tailed latency-like sample, all inside the 100 ms range.
    data = np.concatenate([rng.exponential(20e-6, 20_000), rng.uniform(0.001, 0.05, 30)])
    hist = Histogram(BIN_S, 0.1)
    for value in data:
        hist.add(float(value))
    qs = (0.0, 1.0, 50.0, 90.0, 99.0, 99.9, 100.0)
    ours = hist.percentiles(qs)
    for q, value in zip(qs, ours, strict=True):
        assert abs(value - np.percentile(data, q)) <= BIN_S, q
    assert hist.max_s == data.max()
    assert hist.min_s == data.min()
    assert hist.count == len(data)
    assert hist.sum_s == pytest.approx(data.sum())


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.floats(min_value=0.0, max_value=0.0999, allow_nan=False), min_size=1, max_size=300),
    st.sampled_from([0.0, 12.5, 50.0, 99.0, 99.9, 100.0]),
)
def test_percentile_is_within_one_bin_for_any_data(values: list[float], q: float) -> None:
    hist = Histogram(BIN_S, 0.1)
    for v in values:
        hist.add(v)
    (ours,) = hist.percentiles((q,))
    assert abs(ours - np.percentile(values, q)) <= BIN_S


def test_overflow_bin_keeps_count_and_exact_max() -> None:
    hist = Histogram(BIN_S, 0.01)
    for v in (1e-6, 2e-6, 0.5, 3.0):
        hist.add(v)
    assert hist.counts[-1] == 2
    assert hist.percentiles((100.0,)) == [3.0]
    assert hist.max_s == 3.0


def test_negative_durations_count_as_zero() -> None:
    hist = Histogram(BIN_S, 0.01)
    hist.add(-5e-6)
    assert hist.counts[0] == 1
    assert hist.min_s == 0.0


def test_empty_summary_is_nan_not_an_error() -> None:
    summary = TimingStats(0.001).summary()
    assert summary["ticks"] == 0
    assert math.isnan(summary["wake_p99_s"])
    assert math.isnan(summary["compute_max_s"])


def test_summary_reports_overruns_missed_slots_and_compute_overruns() -> None:
    stats = TimingStats(period_s=0.001)
    stats.record(10e-6, 100e-6, 0)
    stats.record(2.5e-3, 1.2e-3, 2)
    stats.record(5e-6, 1.5e-3, 0)
    s = stats.summary()
    assert s["ticks"] == 3
    assert s["overruns"] == 1
    assert s["missed_slots"] == 2
    assert s["compute_overruns"] == 2
    assert s["wake_max_s"] == 2.5e-3
    assert s["compute_min_s"] == 100e-6
    assert s["bin_s"] == BIN_S
    assert set(s) >= {
        f"{w}_{p}_s" for w in ("wake", "compute") for p in ("p50", "p99", "p999", "max")
    }


def test_window_resets_while_the_run_keeps_everything() -> None:
    rng = np.random.default_rng(7)
    first = rng.uniform(0, 50e-6, 500)
    second = rng.uniform(100e-6, 200e-6, 700)
    stats = TimingStats(period_s=0.001)
    for v in first:
        stats.record(float(v), float(v) / 2, 0)
    w1 = stats.snapshot_and_reset_window()
    stats.record(3e-3, 10e-6, 2)
    for v in second:
        stats.record(float(v), float(v) / 2, 0)
    w2 = stats.snapshot_and_reset_window()
    w3 = stats.snapshot_and_reset_window()
    run = stats.summary()

    assert w1["ticks"] == 500 and w1["overruns"] == 0
    assert abs(w1["wake_p99_s"] - np.percentile(first, 99)) <= BIN_S
    assert w2["ticks"] == 701 and w2["overruns"] == 1 and w2["missed_slots"] == 2
    assert w2["wake_min_s"] >= 100e-6 - BIN_S
    assert w3["ticks"] == 0
    everything = np.concatenate([first, [3e-3], second])
    assert run["ticks"] == stats.ticks == 1201
    assert run["overruns"] == 1
    assert abs(run["wake_p50_s"] - np.percentile(everything, 50)) <= BIN_S
    computes = np.concatenate([first / 2, [10e-6], second / 2])
    assert abs(run["compute_p999_s"] - np.percentile(computes, 99.9)) <= BIN_S
    assert run["wake_max_s"] == 3e-3


def test_summary_mid_window_does_not_disturb_the_window() -> None:
    stats = TimingStats()
    for _ in range(10):
        stats.record(1e-5, 1e-5, 0)
    assert stats.summary()["ticks"] == 10
    assert stats.snapshot_and_reset_window()["ticks"] == 10
    assert stats.summary()["ticks"] == 10


def test_record_does_not_grow_the_histograms() -> None:
    stats = TimingStats()
    arrays = (stats.wake.counts, stats.compute.counts)
    for i in range(1000):
        stats.record(i * 1e-6, 1e-5, 0)
    assert stats.wake.counts is arrays[0] and stats.compute.counts is arrays[1]
    assert stats.wake.counts.dtype == np.int64
