"""The latency test (LinuxCNC's ``latency-test`` as a library function).

Runs the scheduler alone, with a trivial compute, for a while, optionally next to N
busy-loop processes, and reports how late the loop thread woke: the figure that says
whether a machine can hold a 1 kHz loop before any hardware is attached. ``seatctl bench
--latency`` prints it; run it on the rig with the same ``runtime.*`` settings as the
daemon (priority, CPU, spin) and under the load the rig will see.
"""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
import threading
import time
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from seatctl.runtime.clock import MonotonicClock
from seatctl.runtime.realtime import apply_realtime, frozen_gc
from seatctl.runtime.scheduler import Scheduler
from seatctl.runtime.timing import TimingStats

__all__ = ["HISTOGRAM_EDGES_S", "LatencyResult", "run_latency_test"]

#: Upper edges [s] of the coarse histogram in :attr:`LatencyResult.histogram_counts`
#: (the last bin, above 10 ms, is open).
HISTOGRAM_EDGES_S: tuple[float, ...] = (
    10e-6,
    20e-6,
    50e-6,
    100e-6,
    200e-6,
    500e-6,
    1e-3,
    2e-3,
    5e-3,
    10e-3,
)

#: A busy loop that ends once its parent is gone (re-parented: getppid changes), so a
#: latency test killed with SIGKILL leaves no CPU burners behind. The parent's pid comes
#: as an argument: read with getppid at start, it would already be the new parent's if
#: the test died while the burner was starting.
_BURNER = (
    "import os, sys\n"
    "parent = int(sys.argv[1])\n"
    "while os.getppid() == parent:\n"
    "    for _ in range(200000):\n"
    "        pass\n"
)


@dataclass(frozen=True, slots=True)
class LatencyResult:
    """Figures of one latency test.

    Attributes
    ----------
    duration_s, period_s
        Requested run time and tick period [s].
    ticks
        Wake-ups served.
    overruns, missed_slots
        Wake-ups later than the following deadline, and the slots they skipped.
    wake_p50_s, wake_p99_s, wake_p999_s, wake_max_s, wake_mean_s
        Wake-up latency figures [s] (resolution ``bin_s``).
    compute_max_s
        Longest trivial compute [s] (interference from outside the loop shows here too).
    bin_s
        Histogram resolution [s].
    histogram_edges_s, histogram_counts
        Coarse histogram of wake-up latency: ``counts[i]`` wake-ups at or below
        ``edges[i]`` and above ``edges[i-1]``; the extra last count is above the last edge.
    load_processes, rt_priority, cpu
        Test conditions.
    refused
        Real-time settings the kernel refused (see :func:`apply_realtime`).
    """

    duration_s: float
    period_s: float
    ticks: int
    overruns: int
    missed_slots: int
    wake_p50_s: float
    wake_p99_s: float
    wake_p999_s: float
    wake_max_s: float
    wake_mean_s: float
    compute_max_s: float
    bin_s: float
    histogram_edges_s: tuple[float, ...]
    histogram_counts: tuple[int, ...]
    load_processes: int
    rt_priority: int
    cpu: int
    refused: tuple[str, ...]

    def as_dict(self) -> dict[str, Any]:
        """Plain dict for ``--json`` output."""
        out = asdict(self)
        out["histogram_edges_s"] = list(self.histogram_edges_s)
        out["histogram_counts"] = list(self.histogram_counts)
        out["refused"] = list(self.refused)
        return out


def _start_load(count: int, cpu: int) -> list[subprocess.Popen[bytes]]:
    procs: list[subprocess.Popen[bytes]] = []
    for _ in range(count):
        proc = subprocess.Popen(
            [sys.executable, "-c", _BURNER, str(os.getpid())],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        procs.append(proc)
        if cpu >= 0:
            # Load on the loop's own CPU is the case that matters for a FIFO thread.
            with contextlib.suppress(OSError):
                os.sched_setaffinity(proc.pid, {cpu})
    return procs


def _stop_load(procs: list[subprocess.Popen[bytes]]) -> None:
    for proc in procs:
        if proc.poll() is None:
            proc.terminate()
    for proc in procs:
        try:
            proc.wait(timeout=2.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def _coarse_histogram(counts: np.ndarray, bin_s: float) -> tuple[int, ...]:
    cumulative = np.cumsum(counts)
    out: list[int] = []
    previous = 0
    for edge in HISTOGRAM_EDGES_S:
        # Bin i covers [i*bin_s, (i+1)*bin_s); count the bins wholly at or below edge.
        index = min(round(edge / bin_s), len(counts) - 1)
        upto = int(cumulative[index - 1]) if index > 0 else 0
        out.append(upto - previous)
        previous = upto
    out.append(int(cumulative[-1]) - previous)
    return tuple(out)


def run_latency_test(
    duration_s: float,
    period_s: float = 0.001,
    spin_s: float = 0.0002,
    load_processes: int = 0,
    rt_priority: int = 0,
    cpu: int = -1,
    log: Any = None,
) -> LatencyResult:
    """Measure wake-up latency of the scheduler on this machine.

    The loop runs in a dedicated thread, so the real-time settings end with it and the
    caller's thread keeps its policy. The load processes are always terminated, also
    when the test fails or is interrupted.

    Parameters
    ----------
    duration_s
        How long to run [s].
    period_s
        Tick period [s] (``runtime.period_s``).
    spin_s
        Busy-wait tail [s] (``runtime.spin_s``).
    load_processes
        Busy-loop processes to run alongside (pinned to ``cpu`` when one is given).
    rt_priority, cpu
        SCHED_FIFO priority and CPU for the loop thread (0 / -1 leave them alone).
    log
        structlog logger for refused privileges; ``None`` uses ``seatctl.latency``.

    Returns
    -------
    LatencyResult
    """
    if duration_s <= 0 or period_s <= 0:
        raise ValueError("duration_s and period_s must be > 0")
    if log is None:
        from seatctl.runtime.log import get_logger

        log = get_logger("seatctl.latency")
    stats = TimingStats(period_s)
    refused: list[str] = []
    failure: list[BaseException] = []
    ticks_wanted = max(1, round(duration_s / period_s))

    def loop() -> None:
        try:
            refused.extend(apply_realtime(rt_priority, cpu, False, log))
            scheduler = Scheduler(period_s, MonotonicClock(spin_s))
            perf = time.perf_counter
            acc = 0.0
            with frozen_gc():
                scheduler.start()
                slots = 0
                while slots < ticks_wanted:
                    timing = scheduler.wait()
                    t0 = perf()
                    acc = acc * 0.5 + 1.0  # the trivial compute
                    stats.record(timing.wake_latency_s, perf() - t0, timing.missed)
                    slots += 1 + timing.missed
        except BaseException as exc:  # reported in the caller's thread
            failure.append(exc)

    procs = _start_load(load_processes, cpu)
    try:
        if procs:
            time.sleep(0.2)  # let the load get going before measuring
        thread = threading.Thread(target=loop, name="seatctl-latency", daemon=True)
        thread.start()
        thread.join()
    finally:
        _stop_load(procs)
    if failure:
        raise failure[0]
    summary = stats.summary()
    wake_hist, _compute_hist = stats.run_histograms()
    return LatencyResult(
        duration_s=duration_s,
        period_s=period_s,
        ticks=summary["ticks"],
        overruns=summary["overruns"],
        missed_slots=summary["missed_slots"],
        wake_p50_s=summary["wake_p50_s"],
        wake_p99_s=summary["wake_p99_s"],
        wake_p999_s=summary["wake_p999_s"],
        wake_max_s=summary["wake_max_s"],
        wake_mean_s=summary["wake_mean_s"],
        compute_max_s=summary["compute_max_s"],
        bin_s=summary["bin_s"],
        histogram_edges_s=HISTOGRAM_EDGES_S,
        histogram_counts=_coarse_histogram(wake_hist.counts, wake_hist.bin_s),
        load_processes=load_processes,
        rt_priority=rt_priority,
        cpu=cpu,
        refused=tuple(refused),
    )
