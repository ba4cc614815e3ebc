"""The ``seatctl excitation`` subcommand through ``seatctl.cli.main``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from seatctl.cli import main


def test_writes_csv_that_reads_back_with_summary(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "harmonic.csv"
    code = main(
        [
            "excitation",
            "harmonic",
            "--duration",
            "2",
            "--out",
            str(out),
            "--json",
            "--set",
            "excitation.amplitude_m=0.01",
        ]
    )
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    with out.open() as handle:
        assert handle.readline().strip() == "t,z,zd,zdd"
    table = np.loadtxt(out, delimiter=",", skiprows=1)
    assert table.shape == (2001, 4)
    t = np.arange(2001) * 0.001
    np.testing.assert_allclose(table[:, 0], t)
    np.testing.assert_allclose(table[:, 1], 0.01 * np.sin(4 * np.pi * t), atol=1e-15)
    assert summary["samples"] == 2001
    assert summary["duration_s"] == pytest.approx(2.0)
    # Closed forms of a whole number of sine cycles: rms = A / sqrt(2), peak = A w^2.
    assert summary["z_rms_m"] == pytest.approx(0.01 / np.sqrt(2), rel=1e-3)
    assert summary["acc_rms_m_s2"] == pytest.approx(0.01 * (4 * np.pi) ** 2 / np.sqrt(2), rel=1e-3)
    assert summary["acc_peak_m_s2"] == pytest.approx(0.01 * (4 * np.pi) ** 2, rel=1e-6)
    # The file it wrote is itself a valid replay input.
    again = tmp_path / "again.csv"
    assert main(["excitation", f"file:{out}", "--out", str(again)]) == 0
    np.testing.assert_array_equal(np.loadtxt(again, delimiter=",", skiprows=1), table)


def test_seed_option_changes_random_signal(tmp_path: Path) -> None:
    paths = [tmp_path / f"{i}.csv" for i in range(3)]
    for path, seed in zip(paths, ("1", "1", "2"), strict=True):
        assert (
            main(["excitation", "em3", "--duration", "5", "--seed", seed, "--out", str(path)]) == 0
        )
    a, b, c = (np.loadtxt(p, delimiter=",", skiprows=1) for p in paths)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_unknown_name_exits_2_listing_allowed_names(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["excitation", "em10", "--out", str(tmp_path / "x.csv")]) == 2
    err = capsys.readouterr().err
    assert "excitation.name" in err
    for name in ("harmonic", "sweep", "bump", "em1", "em9", "file:PATH"):
        assert name in err
    assert not (tmp_path / "x.csv").exists()


def test_missing_output_folder_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "no" / "such" / "x.csv"
    assert main(["excitation", "bump", "--out", str(out)]) == 2
    assert "output folder" in capsys.readouterr().err


def test_bad_duration_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["excitation", "bump", "--duration", "-1", "--out", str(tmp_path / "x.csv")]) == 2
    assert "excitation.duration_s" in capsys.readouterr().err
