"""One run → one row: the row's numbers are the simulate command's numbers for that case."""

from __future__ import annotations

import json
import math

from campaign_helpers import seatctl, small_spec

from seatctl.studies.campaign.runner import run_one, tasks_for
from seatctl.studies.campaign.spec import parse_campaign


def test_row_matches_seatctl_simulate_for_the_same_case() -> None:
    spec = parse_campaign(small_spec())
    run = spec.runs()[3]
    row = run_one(tasks_for(spec, [run])[0])
    assert row["error"] == "" and row["watchdog_trips"] == 0
    args = ["simulate", "--json"]
    for key, value in run.overrides:
        args += ["--set", f"{key}={value}"]
    done = seatctl(*args)
    assert done.returncode == 0, done.stderr
    reference = json.loads(done.stdout)
    for metric in spec.metrics:
        assert row[metric] == reference[metric]
    assert row["controller"] == run.controller
    assert row["plant.mass_kg"] == dict(run.overrides)["plant.mass_kg"]


def test_run_that_cannot_be_configured_returns_an_error_row() -> None:
    # Each value is valid alone; together they break the controller's mass bounds, which
    # the spec's per-value dry run cannot see: the run records the error instead.
    spec = parse_campaign(
        small_spec(
            axes={
                "set": {
                    "controller.mass_min_kg": [50.0, 70.0],
                    "controller.mass_init_kg": [60.0, 100.0],
                }
            }
        )
    )
    rows = [run_one(t) for t in tasks_for(spec, spec.runs())]
    bad = [r for r in rows if r["error"]]
    assert bad and all("mass" in r["error"] for r in bad)
    assert all(math.isnan(r["fw_rms"]) and r["watchdog_trips"] == -1 for r in bad)
    assert any(not r["error"] and math.isfinite(r["fw_rms"]) for r in rows)
