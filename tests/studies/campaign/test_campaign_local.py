"""A small campaign on the local process pool, end to end through the command line."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import pytest
from campaign_helpers import small_spec

from seatctl.cli import main
from seatctl.studies.campaign.results import read_results


def _summary(out: Path) -> dict[str, object]:
    return json.loads((out / "summary.json").read_text())


def test_campaign_writes_rows_report_and_resumes(
    write_spec: Callable[..., Path], tmp_path: Path
) -> None:
    spec = write_spec(small_spec())
    out = tmp_path / "out"
    assert main(["campaign", str(spec), "--out", str(out), "--workers", "2"]) == 0
    table = read_results(out)
    assert table.num_rows == 16
    assert set(table.column("controller").to_pylist()) == {"passive", "abcc"}
    assert table.column("error").to_pylist() == [""] * 16
    summary = _summary(out)
    assert summary["status"] == "complete"
    assert summary["runs_computed"] == 16 and summary["runs_skipped"] == 0
    report = (out / "report.md").read_text()
    assert "runs/s" in report and "Worst cases" in report and "Sensitivity" in report
    for png in ("distributions.png", "sensitivity.png"):
        assert (out / png).stat().st_size > 1000
    # Rerunning without --resume would overwrite: refused before anything runs.
    assert main(["campaign", str(spec), "--out", str(out)]) == 2
    # Resuming a finished campaign computes nothing.
    assert main(["campaign", str(spec), "--out", str(out), "--resume"]) == 0
    assert _summary(out)["runs_computed"] == 0
    assert _summary(out)["runs_skipped"] == 16
    assert read_results(out).equals(table)


def test_grown_grid_computes_only_the_new_runs(
    write_spec: Callable[..., Path], tmp_path: Path
) -> None:
    out = tmp_path / "out"
    first = write_spec(small_spec(axes={"excitation": ["em3"], "seed": [1, 2]}), "first")
    assert main(["campaign", str(first), "--out", str(out), "--workers", "1", "--no-report"]) == 0
    before = {r["run_id"]: r for r in read_results(out).to_pylist()}
    grown = write_spec(small_spec(axes={"excitation": ["em3"], "seed": [1, 2, 3]}), "grown")
    assert (
        main(
            ["campaign", str(grown), "--out", str(out), "--workers", "1", "--resume", "--no-report"]
        )
        == 0
    )
    summary = _summary(out)
    assert summary["runs_skipped"] == 4 and summary["runs_computed"] == 2
    after = {r["run_id"]: r for r in read_results(out).to_pylist()}
    assert len(after) == 6
    assert all(after[k] == v for k, v in before.items())
    # Shrinking the grid under existing rows is refused, not silently mixed.
    assert main(["campaign", str(first), "--out", str(out), "--resume"]) == 2


def test_check_counts_runs_without_running(
    write_spec: Callable[..., Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    spec = write_spec(small_spec())
    assert main(["campaign", str(spec), "--check", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["runs"] == 16


def test_example_spec_is_valid(capsys: pytest.CaptureFixture[str]) -> None:
    root = Path(__file__).resolve().parents[3]
    assert main(["campaign", str(root / "configs" / "campaign-example.yaml"), "--check"]) == 0
    assert main(["tune", str(root / "configs" / "tune-example.yaml"), "--check"]) == 0
