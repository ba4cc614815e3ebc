"""Throughput with 1 and 2 local workers: measured and reported, never asserted against a clock."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import pytest
from campaign_helpers import seatctl, small_spec

#: 2 controllers x 9 classes x 5 seeds x 2 masses = 180 runs of 10 s.
SPEC = small_spec(
    name="throughput",
    set={"excitation.duration_s": 10.0},
    axes={
        "excitation": [f"em{i}" for i in range(1, 10)],
        "seed": {"range": [1, 6]},
        "mass": [60, 100],
    },
)


@pytest.mark.slow
def test_runs_per_second_with_one_and_two_workers(
    write_spec: Callable[..., Path], tmp_path: Path
) -> None:
    path = write_spec(SPEC)
    rates = {}
    for workers in (1, 2):
        out = tmp_path / f"w{workers}"
        done = seatctl("campaign", str(path), "--out", str(out), "--workers", str(workers))
        assert done.returncode == 0, done.stderr
        summary = json.loads((out / "summary.json").read_text())
        assert summary["runs_computed"] == 180 and summary["workers"] == workers
        assert f"{summary['runs_per_s']:.3g} runs/s" in (out / "report.md").read_text()
        rates[workers] = summary["runs_per_s"]
    print(
        f"\nruns/s: 1 worker {rates[1]:.1f}, 2 workers {rates[2]:.1f}, "
        f"speed-up {rates[2] / rates[1]:.2f}"
    )
    assert rates[1] > 0 and rates[2] > 0
