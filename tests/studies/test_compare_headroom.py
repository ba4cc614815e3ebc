"""The clairvoyant bound and each law's share of the headroom in ``seatctl compare``."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from seatctl.config import load_config
from seatctl.studies.comparison import (
    COMPARED,
    EM_CLASSES,
    HEAVY_MASS_KG,
    bound_cases,
    headroom_share,
    plan,
)


def test_headroom_share_is_one_at_the_bound_zero_at_the_constant_negative_above() -> None:
    assert headroom_share(0.9, 1.0, 0.9) == pytest.approx(1.0)
    assert headroom_share(1.0, 1.0, 0.9) == pytest.approx(0.0)
    assert headroom_share(0.95, 1.0, 0.9) == pytest.approx(0.5)
    assert headroom_share(1.05, 1.0, 0.9) == pytest.approx(-0.5)
    # A bound at the constant leaves no headroom to share.
    assert math.isnan(headroom_share(0.95, 1.0, 1.0))


def test_every_em_class_has_every_law_and_the_constants_at_both_masses() -> None:
    config = load_config(None)
    mass = config.plant.mass_kg
    runs = plan(config)
    assert len(runs) == len(set(runs)), "a run is planned twice"
    pairs = bound_cases(config)
    expected = {
        (c, m) for m in (mass, HEAVY_MASS_KG) for c in ["random", *EM_CLASSES[:2], *EM_CLASSES[3:]]
    }
    assert set(pairs) == expected and len(pairs) == 18
    for case, m in pairs:
        for controller in COMPARED:
            assert (case, controller, m, None) in runs, (case, controller, m)
        assert (case, "passive", m, 0.0) in runs and (case, "passive", m, 2.0) in runs
    assert bound_cases(config, quick=True) == [("random", mass)]


@pytest.mark.slow
def test_compare_reports_the_bound_below_every_law_and_each_share(tmp_path: Path) -> None:
    out = tmp_path / "report"
    proc = subprocess.run(
        [sys.executable, "-m", "seatctl.cli", "compare", "--quick", "--no-plots", "--json",
         "--out", str(out)],
        capture_output=True, text=True, timeout=900,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    payload = json.loads(proc.stdout)
    (bound,) = payload["bounds"]
    assert bound["case"] == "random" and bound["mass_kg"] == 60.0
    runs = [r for r in payload["runs"] if r["case"] == "random" and r["mass_kg"] == 60.0]
    constants = [r for r in runs if r["current_a"] is not None]
    best = min(r["fw_rms"] for r in constants)
    assert bound["best_constant_fw_rms"] == pytest.approx(best, rel=1e-12)
    # The bound is a bound: at or below every law, and well below the best constant.
    laws = {r["controller"]: r for r in runs if r["current_a"] is None}
    assert set(laws) == set(COMPARED)
    assert all(bound["fw_rms"] <= r["fw_rms"] for r in laws.values())
    assert bound["fw_rms"] < 0.97 * best
    for name, r in laws.items():
        expected = (best - r["fw_rms"]) / (best - bound["fw_rms"])
        assert r["headroom_share"] == pytest.approx(expected, rel=1e-9), name
        assert r["headroom_share"] <= 1.0
    assert all(r["headroom_share"] is None for r in constants)
    report = (out / "report.md").read_text(encoding="utf-8")
    assert "## Against what is possible: the clairvoyant bound" in report
    row = next(line for line in report.splitlines() if line.startswith("| em3 | 60 kg |"))
    assert f"{100 * laws['abcc']['headroom_share']:+.0f} %" in row
