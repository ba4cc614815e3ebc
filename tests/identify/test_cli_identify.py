"""``seatctl identify`` end to end: JSON keys, fragment, plots, check-inverse."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from identify_helpers import DATA_DIR, FIXTURES

from seatctl.cli import main
from seatctl.config import DamperConfig, load_config, to_dict

FIXTURE = FIXTURES / "damper_8mm_2hz.csv"
PARAMS = ("b1", "k1", "b2", "k2", "alpha3", "k", "f0")


def test_damper_json_fragment_and_plots(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "damper.yaml"
    plots = tmp_path / "plots"
    argv = [
        "identify",
        "damper",
        str(FIXTURE),
        "--json",
        "--out",
        str(out),
        "--plot",
        str(plots),
        "--starts",
        "2",
    ]
    assert main(argv) == 0
    payload = json.loads(capsys.readouterr().out)
    defaults = DamperConfig()
    for name in PARAMS:
        # The fixture is the default damper at 0, 1 and 2 A plus 2 N noise.
        assert payload[name] == pytest.approx(getattr(defaults, name), rel=0.1), name
    assert set(payload["nrmse"]) == {FIXTURE.name}
    fragment = yaml.safe_load(out.read_text())
    assert list(fragment) == ["plant"] and list(fragment["plant"]) == ["damper"]
    assert set(fragment["plant"]["damper"]) == set(to_dict(DamperConfig()))
    merged = load_config(out)
    assert merged.plant.damper.alpha3 == pytest.approx(payload["alpha3"])
    assert (plots / "damper_8mm_2hz.png").stat().st_size > 10_000


def test_current_option_needs_a_single_file(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["identify", "damper", str(FIXTURE), str(FIXTURE), "--current", "1"]) == 2
    assert "single file" in capsys.readouterr().err


def test_check_inverse_reads_a_fitted_fragment(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    params = tmp_path / "p.yaml"
    params.write_text("plant:\n  damper:\n    b1: 125.0\n    k1: 843.0\n    alpha3: 117.0\n")
    assert (
        main(["identify", "check-inverse", "--params", str(params), "--i-max", "1", "--json"]) == 0
    )
    payload = json.loads(capsys.readouterr().out)
    assert payload["current_max_error_outside_guard_a"] < 1e-9
    assert payload["force_max_error_n"] < 1e-6
    assert 0.0 <= payload["guard_fraction"] <= 1.0
    bad = tmp_path / "bad.yaml"
    bad.write_text("plant:\n  spring: {}\n")
    assert main(["identify", "check-inverse", "--params", str(bad)]) == 2


def test_identify_without_target_is_a_usage_error(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["identify"]) == 2
    assert "damper, spring or check-inverse" in capsys.readouterr().err


@pytest.mark.slow
def test_full_real_fit_through_the_console_script(tmp_path: Path) -> None:
    if not DATA_DIR.is_dir():
        pytest.skip("provided MR-damper dataset not beside the clone")
    out = tmp_path / "damper.yaml"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "seatctl.cli",
            "identify",
            "damper",
            str(DATA_DIR),
            "--json",
            "--out",
            str(out),
            "--progress",
        ],
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    payload = json.loads(proc.stdout)
    assert payload["median_nrmse"] <= 0.08 and payload["max_nrmse"] <= 0.15
    assert payload["n_starts_agreeing"] == 6
    assert "identify damper" in proc.stderr and "6/6" in proc.stderr  # the forced bar
    check = subprocess.run(
        [
            sys.executable,
            "-m",
            "seatctl.cli",
            "identify",
            "check-inverse",
            "--params",
            str(out),
            "--i-max",
            "1",
            "--json",
        ],
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    )
    assert json.loads(check.stdout)["current_max_error_outside_guard_a"] < 1e-9
