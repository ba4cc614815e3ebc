"""Latency test: structure of the result, load processes always cleaned up.

No wall-clock bounds are asserted: on a shared VM any latency is possible.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import pytest

import seatctl.runtime.latency as latency
from seatctl.runtime.latency import HISTOGRAM_EDGES_S, run_latency_test


def _children() -> set[int]:
    pids: set[int] = set()
    for task in Path(f"/proc/{os.getpid()}/task").iterdir():
        text = (task / "children").read_text().split()
        pids.update(int(p) for p in text)
    return pids


def test_result_accounts_for_every_slot_and_is_ordered() -> None:
    before = _children()
    result = run_latency_test(0.3, period_s=0.001, spin_s=0.0002, load_processes=1)
    wanted = round(0.3 / 0.001)
    # Served plus skipped slots cover the run (the last wake may skip past the end).
    assert result.ticks + result.missed_slots >= wanted
    assert result.ticks >= 1
    assert sum(result.histogram_counts) == result.ticks
    assert len(result.histogram_counts) == len(HISTOGRAM_EDGES_S) + 1
    assert 0.0 <= result.wake_p50_s <= result.wake_p99_s <= result.wake_p999_s
    assert result.wake_p999_s <= result.wake_max_s
    assert result.overruns <= result.missed_slots
    assert result.bin_s == 1e-6
    assert result.load_processes == 1
    assert _children() <= before  # the load process is gone
    payload = result.as_dict()
    assert payload["histogram_counts"] == list(result.histogram_counts)
    assert all(not isinstance(v, float) or math.isfinite(v) for v in payload.values())


def test_load_processes_are_terminated_when_the_loop_fails(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    class Broken:
        def __init__(self, *args: object) -> None:
            raise RuntimeError("scheduler exploded")

    monkeypatch.setattr(latency, "Scheduler", Broken)
    before = _children()
    with pytest.raises(RuntimeError, match="exploded"):
        run_latency_test(0.1, load_processes=2)
    assert _children() <= before


def test_refused_priority_is_reported_not_raised() -> None:
    # An impossible CPU is refused everywhere, privileged or not.
    result = run_latency_test(0.05, cpu=4095)
    assert result.refused == ("cpu",)
    assert result.ticks >= 1


def test_bad_arguments_are_refused() -> None:
    with pytest.raises(ValueError):
        run_latency_test(0.0)
