"""``seatctl bench`` reports what a simulated second costs the whole simulation beside
the closed-loop kernel's figure (reported, never asserted against a time limit)."""

from __future__ import annotations

import json
import math
import subprocess

import pytest
from seatctl_children import child_env, seatctl_command

from seatctl.studies.bench import MarginalCost


def test_marginal_cost_is_the_wall_difference_per_extra_simulated_second() -> None:
    cost = MarginalCost(
        what="x",
        short_s=10.0,
        long_s=310.0,
        repeats=1,
        median_short_wall_s=0.25,
        median_long_wall_s=0.61,
    )
    # (0.61 s - 0.25 s) / 300 s = 1.2 ms per simulated second.
    assert cost.ms_per_simulated_s == pytest.approx(1.2)


@pytest.mark.slow
def test_bench_json_has_the_whole_simulate_row_beside_the_closed_loop() -> None:
    done = subprocess.run(
        [*seatctl_command(), "bench", "--json", "--repeats", "1"],
        env=child_env(),
        capture_output=True,
        text=True,
        timeout=900,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    payload = json.loads(done.stdout)
    loop, whole = payload["closed_loop"], payload["whole_simulate"]
    assert loop["ms_per_simulated_s"] == pytest.approx(1e3 / loop["realtime_factor"])
    assert (whole["short_s"], whole["long_s"]) == (10.0, 310.0)
    extra_wall_s = whole["median_long_wall_s"] - whole["median_short_wall_s"]
    assert whole["ms_per_simulated_s"] == pytest.approx(1e3 * extra_wall_s / 300.0)
    assert whole["ratio_to_closed_loop"] == pytest.approx(
        whole["ms_per_simulated_s"] / loop["ms_per_simulated_s"]
    )
    assert all(math.isfinite(whole[k]) for k in ("median_short_wall_s", "median_long_wall_s"))
