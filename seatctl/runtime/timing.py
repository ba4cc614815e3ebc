"""Per-tick timing accounting without allocation in the hot path (LinuxCNC ``timedelta``).

Wake-up latency and compute time go into fixed histograms preallocated at start:
``bin_s`` wide bins (1 µs by default) from 0 to ``range_s`` (100 ms) plus one overflow
bin. Recording a tick is two index computations and two integer increments, whatever the
run length, and the percentiles of a day-long run cost the same as those of a second.

Resolution: a reported percentile is within half a bin (0.5 µs by default) of what
``numpy.percentile`` (linear interpolation) gives on the raw samples, for samples inside
the histogram range; samples in the overflow bin are represented by the largest value
seen, which is exact for the maximum and an upper bound otherwise.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt

__all__ = ["Histogram", "TimingStats"]

#: Percentiles every summary reports, with their key suffixes.
PERCENTILES: tuple[tuple[str, float], ...] = (("p50", 50.0), ("p99", 99.0), ("p999", 99.9))
#: Bins per block of the two-level percentile search; the range is rounded up to blocks.
BLOCK_BINS = 128


class Histogram:
    """A fixed-bin histogram of durations with exact count, sum, min and max.

    Parameters
    ----------
    bin_s
        Bin width [s].
    range_s
        Upper edge of the regular bins [s], rounded up to a whole number of
        :data:`BLOCK_BINS`-bin blocks; longer durations go to the overflow bin.
    """

    __slots__ = (
        "_inv_bin",
        "_last",
        "bin_s",
        "count",
        "counts",
        "max_s",
        "min_s",
        "range_s",
        "sum_s",
    )

    def __init__(self, bin_s: float = 1e-6, range_s: float = 0.1) -> None:
        if not (bin_s > 0.0 and range_s > bin_s):
            raise ValueError("need 0 < bin_s < range_s")
        nbins = math.ceil(range_s / bin_s - 1e-9)
        nbins = -(-nbins // BLOCK_BINS) * BLOCK_BINS
        self.bin_s = bin_s
        self.range_s = nbins * bin_s
        #: Counts per bin; the last index (``nbins``) is the overflow bin.
        self.counts: npt.NDArray[np.int64] = np.zeros(nbins + 1, dtype=np.int64)
        self._last = nbins
        self._inv_bin = 1.0 / bin_s
        self.count = 0
        self.sum_s = 0.0
        self.min_s = math.inf
        self.max_s = -math.inf

    def add(self, value_s: float) -> None:
        """Count one duration [s]; negative values count as 0."""
        if value_s < 0.0:
            value_s = 0.0
        index = int(value_s * self._inv_bin)
        if index > self._last:
            index = self._last
        self.counts[index] += 1
        self.count += 1
        self.sum_s += value_s
        if value_s > self.max_s:
            self.max_s = value_s
        if value_s < self.min_s:
            self.min_s = value_s

    def reset(self) -> None:
        """Forget everything (keeps the preallocated bins)."""
        self.counts.fill(0)
        self.count = 0
        self.sum_s = 0.0
        self.min_s = math.inf
        self.max_s = -math.inf

    def merge_from(self, other: Histogram) -> None:
        """Add ``other``'s samples to this histogram (same bins; no allocation)."""
        if other.counts.shape != self.counts.shape or other.bin_s != self.bin_s:
            raise ValueError("histograms have different bins")
        np.add(self.counts, other.counts, out=self.counts)
        self.count += other.count
        self.sum_s += other.sum_s
        self.min_s = min(self.min_s, other.min_s)
        self.max_s = max(self.max_s, other.max_s)

    def copy(self) -> Histogram:
        """An independent copy (allocates; not for the hot path)."""
        out = Histogram.__new__(Histogram)
        for name in Histogram.__slots__:
            setattr(out, name, getattr(self, name))
        out.counts = self.counts.copy()
        return out

    def percentiles(self, qs: tuple[float, ...]) -> list[float]:
        """Percentiles [s] with numpy's linear interpolation between order statistics.

        Each order statistic is taken as the centre of its bin, clamped to the exact
        min/max, so the result is within ``bin_s / 2`` of ``numpy.percentile`` on the raw
        data (overflowed samples are represented by the max).

        Parameters
        ----------
        qs
            Percentiles in [0, 100].

        Returns
        -------
        list of float
            One value per ``q``; NaN when nothing was recorded.
        """
        n = self.count
        if n == 0:
            return [math.nan] * len(qs)
        # Two-level search: a cumulative sum over 100 000 int64 bins costs ~0.4 ms on
        # the development VM, over the ~800 block sums and one 128-bin block ~0.03 ms.
        regular = self.counts[: self._last].reshape(-1, BLOCK_BINS)
        block_cumulative = np.cumsum(regular.sum(axis=1))
        out: list[float] = []
        for q in qs:
            h = (n - 1) * q / 100.0
            lo = math.floor(h)
            hi = min(lo + 1, n - 1)
            v_lo = self._order_statistic(regular, block_cumulative, lo)
            v_hi = self._order_statistic(regular, block_cumulative, hi)
            out.append(v_lo + (h - lo) * (v_hi - v_lo))
        return out

    def _order_statistic(
        self,
        regular: npt.NDArray[np.int64],
        block_cumulative: npt.NDArray[np.int64],
        k: int,
    ) -> float:
        # The k-th smallest sample (0-based) lies in the first bin whose cumulative
        # count exceeds k; find its block first, then the bin inside the block.
        block = int(np.searchsorted(block_cumulative, k + 1, side="left"))
        if block >= len(block_cumulative):
            return self.max_s  # in the overflow bin: only the max is known
        before = int(block_cumulative[block - 1]) if block else 0
        inner = np.cumsum(regular[block])
        index = block * BLOCK_BINS + int(np.searchsorted(inner, k - before + 1, side="left"))
        centre = (index + 0.5) * self.bin_s
        return min(max(centre, self.min_s), self.max_s)

    def summary(self, prefix: str) -> dict[str, float]:
        """``{prefix}_p50_s``, ``_p99_s``, ``_p999_s``, ``_max_s``, ``_min_s``, ``_mean_s``
        in seconds (NaN when empty)."""
        values = self.percentiles(tuple(q for _, q in PERCENTILES))
        out = {f"{prefix}_{name}_s": v for (name, _), v in zip(PERCENTILES, values, strict=True)}
        empty = self.count == 0
        out[f"{prefix}_max_s"] = math.nan if empty else self.max_s
        out[f"{prefix}_min_s"] = math.nan if empty else self.min_s
        out[f"{prefix}_mean_s"] = math.nan if empty else self.sum_s / self.count
        return out


class TimingStats:
    """Wake-up latency, compute time and overruns of every tick, for the whole run and
    for a window that the loop logs and restarts every N seconds.

    Parameters
    ----------
    period_s
        Tick period [s]; a compute time longer than this counts as a compute overrun.
        ``None`` disables that count.
    bin_s
        Histogram bin width [s] (1 µs).
    range_s
        Histogram range [s] (100 ms, rounded up to whole 128-bin blocks); longer samples
        land in the overflow bin.

    Notes
    -----
    :meth:`record` writes only into the window histograms (about 0.8 µs per tick on the
    development VM); :meth:`snapshot_and_reset_window` folds the window into the run
    totals. Memory: four histograms of ``range_s / bin_s + 1`` int64, 3.2 MB with the
    defaults, allocated here once. :meth:`snapshot_and_reset_window` costs about 0.3 ms
    and :meth:`summary` about 1 ms on that VM; call them in a tick's slack, after the
    command has been written, never between read and write.
    """

    __slots__ = (
        "_period_s",
        "_total_compute",
        "_total_wake",
        "compute",
        "compute_overruns",
        "longest_stall_s",
        "missed_slots",
        "overruns",
        "seq_resyncs",
        "stalled_s",
        "stalls",
        "wake",
        "window_compute_overruns",
        "window_missed_slots",
        "window_overruns",
        "window_stalls",
    )

    def __init__(
        self, period_s: float | None = None, bin_s: float = 1e-6, range_s: float = 0.1
    ) -> None:
        self._period_s = math.inf if period_s is None else period_s
        #: Current window (written per tick).
        self.wake = Histogram(bin_s, range_s)
        self.compute = Histogram(bin_s, range_s)
        # Closed windows, folded in at each snapshot.
        self._total_wake = Histogram(bin_s, range_s)
        self._total_compute = Histogram(bin_s, range_s)
        self.overruns = 0
        self.missed_slots = 0
        self.compute_overruns = 0
        self.window_overruns = 0
        self.window_missed_slots = 0
        self.window_compute_overruns = 0
        self.stalls = 0
        self.window_stalls = 0
        self.longest_stall_s = 0.0
        self.stalled_s = 0.0
        self.seq_resyncs = 0

    @property
    def ticks(self) -> int:
        """Ticks recorded over the whole run."""
        return self._total_wake.count + self.wake.count

    def record(self, wake_latency_s: float, compute_s: float, missed: int) -> None:
        """Account one tick (hot path: no allocation beyond float/int temporaries).

        Parameters
        ----------
        wake_latency_s
            Wake-up time minus deadline [s] (:attr:`TickTiming.wake_latency_s`).
        compute_s
            Time from the sensor read to the amplifier write [s].
        missed
            Slots skipped before this tick (:attr:`TickTiming.missed`); > 0 is an overrun.
        """
        self.wake.add(wake_latency_s)
        self.compute.add(compute_s)
        if missed:
            self.overruns += 1
            self.missed_slots += missed
            self.window_overruns += 1
            self.window_missed_slots += missed
        if compute_s > self._period_s:
            self.compute_overruns += 1
            self.window_compute_overruns += 1

    def record_stall(self, stall_s: float) -> None:
        """Account one stall of the loop (it ran ``stall_s`` behind its plan).

        A stall is one event with a duration, not ``stall_s / period`` missed slots: the
        tick that notices it is recorded with :meth:`record` and ``missed=0``.
        """
        self.stalls += 1
        self.window_stalls += 1
        self.stalled_s += stall_s
        if stall_s > self.longest_stall_s:
            self.longest_stall_s = stall_s

    def record_resync(self) -> None:
        """Count a sample whose sequence number jumped where no real stream could go
        (backwards, or further ahead than the time since the last one allows)."""
        self.seq_resyncs += 1

    def summary(self) -> dict[str, Any]:
        """Figures for the whole run so far (the window included; nothing is reset).

        Returns
        -------
        dict
            ``ticks``, ``overruns`` (ticks that skipped slots), ``missed_slots``,
            ``compute_overruns`` (compute longer than the period), ``stalls`` (times the
            loop fell ``watchdog.stall_periods`` behind), ``longest_stall_s`` and
            ``stalled_s`` (their longest and total duration), ``seq_resyncs`` (sequence
            jumps taken as a new start, not as missed slots), ``bin_s``, and for
            ``wake`` and ``compute`` the keys ``*_p50_s``, ``*_p99_s``, ``*_p999_s``,
            ``*_max_s``, ``*_min_s``, ``*_mean_s`` in seconds (NaN before the first tick).
        """
        wake = self._total_wake.copy()
        wake.merge_from(self.wake)
        compute = self._total_compute.copy()
        compute.merge_from(self.compute)
        out = _figures(wake, compute, self.overruns, self.missed_slots, self.compute_overruns)
        out.update(
            stalls=self.stalls,
            longest_stall_s=self.longest_stall_s,
            stalled_s=self.stalled_s,
            seq_resyncs=self.seq_resyncs,
        )
        return out

    def snapshot_and_reset_window(self) -> dict[str, Any]:
        """Figures since the previous call (the periodic log line), then restart the window.

        Returns
        -------
        dict
            The keys of :meth:`summary` but the stall durations and ``seq_resyncs``, for
            the window only.
        """
        out = _figures(
            self.wake,
            self.compute,
            self.window_overruns,
            self.window_missed_slots,
            self.window_compute_overruns,
        )
        out["stalls"] = self.window_stalls
        self.window_stalls = 0
        self._total_wake.merge_from(self.wake)
        self._total_compute.merge_from(self.compute)
        self.wake.reset()
        self.compute.reset()
        self.window_overruns = 0
        self.window_missed_slots = 0
        self.window_compute_overruns = 0
        return out

    def run_histograms(self) -> tuple[Histogram, Histogram]:
        """Copies of the whole-run wake-up and compute histograms (for plots, reports)."""
        wake = self._total_wake.copy()
        wake.merge_from(self.wake)
        compute = self._total_compute.copy()
        compute.merge_from(self.compute)
        return wake, compute


def _figures(
    wake: Histogram, compute: Histogram, overruns: int, missed_slots: int, compute_overruns: int
) -> dict[str, Any]:
    out: dict[str, Any] = {
        "ticks": wake.count,
        "overruns": overruns,
        "missed_slots": missed_slots,
        "compute_overruns": compute_overruns,
        "bin_s": wake.bin_s,
    }
    out.update(wake.summary("wake"))
    out.update(compute.summary("compute"))
    return out
