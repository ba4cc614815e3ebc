"""Fitting the air spring's Kelvin-Voigt model (seatctl/identify/spring_fit.py)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from identify_helpers import DATA_DIR

from seatctl.cli import main
from seatctl.config import SpringConfig, load_config
from seatctl.identify.datasets import ForceTest
from seatctl.identify.spring_fit import SPRING_KEYS, fit_spring
from seatctl.kernels.model.spring import spring_params

TRUE = SpringConfig()


def _spring_tests(seed: int = 0) -> list[ForceTest]:
    rng = np.random.default_rng(seed)
    p = spring_params(TRUE)
    tests = []
    for amp_m, freq_hz in ((0.004, 2.0), (0.008, 2.0), (0.015, 1.0), (0.008, 4.0)):
        t = np.arange(0.0, 2.0 / freq_hz, 1e-3)
        omega = 2 * np.pi * freq_hz
        x = amp_m * np.sin(omega * t)
        v = amp_m * omega * np.cos(omega * t)
        # The closed form of paper eq. 9 with the preload, written out independently.
        force = p.k1 * x + p.k2 * x**2 + p.k3 * x**3 + TRUE.k4_n + p.c_r * v
        force = force + rng.normal(0.0, 0.002 * np.ptp(force), t.shape)
        name = f"spring_{amp_m * 1e3:g}mm_{freq_hz:g}Hz.csv"
        tests.append(ForceTest(name, name, t, x, v, force, np.zeros_like(t)))
    return tests


def test_recovers_stiffness_preload_and_damping() -> None:
    fit = fit_spring(_spring_tests())
    got = fit.parameters()
    assert got["k1_n_m"] == pytest.approx(TRUE.k1_n_m, rel=0.01)
    assert got["k3_n_m3"] == pytest.approx(TRUE.k3_n_m3, rel=0.05)
    assert got["k4_n"] == pytest.approx(TRUE.k4_n, rel=0.05)
    assert got["c_r_ns_m"] == pytest.approx(TRUE.c_r_ns_m, rel=0.05)
    # K2 moves the force by ~0.3 N over these strokes: only its order is identifiable.
    assert 0.0 < got["k2_n_m2"] < 3.0 * TRUE.k2_n_m2
    assert fit.max_nrmse < 0.003
    assert isinstance(fit.to_config(), SpringConfig)


def test_hold_out_scores_the_held_tests() -> None:
    fit = fit_spring(_spring_tests(), holdout=["*4Hz*"])
    assert list(fit.holdout_nrmse) == ["spring_8mm_4Hz.csv"]
    assert fit.holdout_median_nrmse < 0.003


def test_cli_writes_a_mergeable_spring_fragment(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    paths = []
    for test in _spring_tests():
        path = tmp_path / test.name
        rows = "".join(
            f"{a:.6f},{b * 1e3:.6f},{c:.4f}\n"
            for a, b, c in zip(test.t_s, test.x_m, test.force_n, strict=True)
        )
        path.write_text("t [s],x [mm],force [N]\n" + rows)
        paths.append(str(path))
    out = tmp_path / "spring.yaml"
    assert main(["identify", "spring", *paths, "--json", "--out", str(out)]) == 0
    payload = json.loads(capsys.readouterr().out)
    for key in SPRING_KEYS:
        assert key in payload
    assert set(payload["nrmse"]) == {Path(p).name for p in paths}
    # v derived from x by the documented filter: still a close fit.
    assert payload["median_nrmse"] < 0.01
    merged = load_config(out)
    assert merged.plant.spring.k1_n_m == pytest.approx(TRUE.k1_n_m, rel=0.02)
    assert payload["notes"] == []


@pytest.mark.skipif(not DATA_DIR.is_dir(), reason=f"provided damper tests not at {DATA_DIR}")
def test_damper_tests_fitted_as_a_spring_are_warned_about(
    capsys: pytest.CaptureFixture[str],
) -> None:
    files = sorted(str(p) for p in DATA_DIR.glob("10mm1Hz*.txt"))
    assert main(["identify", "spring", *files, "--json"]) == 0
    notes = json.loads(capsys.readouterr().out)["notes"]
    assert len(notes) == 2
    assert "look like damper tests" in notes[0] and "identify damper" in notes[0]
    assert "above 15 %" in notes[1]
    assert main(["identify", "spring", *files]) == 0
    printed = [line for line in capsys.readouterr().out.splitlines() if line.startswith("note:")]
    assert printed == [f"note: {note}" for note in notes]
