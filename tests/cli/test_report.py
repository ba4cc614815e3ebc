"""``seatctl report RUN.h5`` and ``seatctl metrics RUN.h5`` on real daemon recordings.

The recordings are written by :func:`run_daemon` (virtual clock, sim backend). The
daemon computes its own metrics from the samples it kept in memory and its own timing
percentiles from fixed-bin histograms; reading the file back must give the same figures
by a second path (the recorder, HDF5, the loader).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pytest

from drivers.sim import SimBackend
from seatctl.cli import main
from seatctl.config import load_config
from seatctl.metrics.summary import METRIC_KEYS
from seatctl.runtime.backends import context_for
from seatctl.runtime.loop import RunResult, run_daemon

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _record(path: Path, duration_s: float, stale: tuple[int, int] | None = None) -> RunResult:
    config = load_config(
        None,
        [
            "controller.name=abcc",
            "excitation.name=em3",
            f"excitation.duration_s={duration_s}",
            "runtime.clock=virtual",
        ],
    )
    backend = SimBackend.from_context(context_for(SimBackend, config))

    def hook(tick: int) -> None:
        if stale is not None and tick == stale[0]:
            backend.stop_sensors()
        elif stale is not None and tick == stale[1]:
            backend.resume_sensors()

    return run_daemon(
        config,
        duration_s=duration_s,
        record=path,
        backend=backend,
        tick_hook=hook,
        handle_signals=False,
    )


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, RunResult]:
    path = tmp_path_factory.mktemp("rec") / "run.h5"
    return path, _record(path, 5.0)


@pytest.fixture(scope="module")
def recorded_with_stale_stretch(
    tmp_path_factory: pytest.TempPathFactory,
) -> tuple[Path, RunResult]:
    path = tmp_path_factory.mktemp("rec") / "stale.h5"
    return path, _record(path, 5.0, stale=(2500, 2600))


def _json(capsys: pytest.CaptureFixture[str], argv: list[str]) -> dict[str, Any]:
    code = main(argv)
    out, err = capsys.readouterr()
    assert code == 0, err
    payload: dict[str, Any] = json.loads(out)
    return payload


def _same(a: float | None, b: float) -> bool:
    if a is None:
        return math.isnan(b)
    return abs(a - b) <= 1e-12 * max(abs(b), 1e-300)


# -- seatctl metrics RUN.h5 -----------------------------------------------------------


def test_metrics_of_a_recording_equal_the_daemons_own(
    recorded: tuple[Path, RunResult], capsys: pytest.CaptureFixture[str]
) -> None:
    path, result = recorded
    payload = _json(capsys, ["metrics", str(path), "--json"])
    assert payload["column"] == "acc_seat"
    assert payload["base_column"] == "acc_base"
    assert payload["fs_hz"] == pytest.approx(1000.0)
    for key in METRIC_KEYS:
        assert _same(payload[key], result.metrics[key]), key


def test_metrics_skip_stale_ticks_as_the_daemon_does(
    recorded_with_stale_stretch: tuple[Path, RunResult], capsys: pytest.CaptureFixture[str]
) -> None:
    path, result = recorded_with_stale_stretch
    assert result.watchdog_trips["stale"] == 1
    payload = _json(capsys, ["metrics", str(path), "--json"])
    for key in METRIC_KEYS:
        assert _same(payload[key], result.metrics[key]), key


def test_metrics_columns_are_chosen_by_name(
    recorded: tuple[Path, RunResult], capsys: pytest.CaptureFixture[str]
) -> None:
    path, _ = recorded
    # Seat against itself: SEAT is exactly 1.
    same = _json(capsys, ["metrics", str(path), "--json", "--base-column", "acc_seat"])
    assert same["base_column"] == "acc_seat"
    assert same["seat"] == pytest.approx(1.0, rel=1e-12)
    base = _json(capsys, ["metrics", str(path), "--json", "--column", "acc_base"])
    default = _json(capsys, ["metrics", str(path), "--json"])
    assert base["column"] == "acc_base"
    assert base["base_column"] is None
    assert base["seat"] is None
    # The base's own FW-RMS, times SEAT, is the seat's: a_w(seat) = SEAT * a_w(base).
    assert default["fw_rms"] == pytest.approx(default["seat"] * base["fw_rms"], rel=1e-12)


def test_metrics_unknown_channel_exits_2_listing_the_channels(
    recorded: tuple[Path, RunResult], capsys: pytest.CaptureFixture[str]
) -> None:
    path, _ = recorded
    assert main(["metrics", str(path), "--column", "acc_cabin"]) == 2
    err = capsys.readouterr().err
    assert "acc_cabin" in err and "--column" in err and "rel_disp" in err


# -- seatctl report RUN.h5 ------------------------------------------------------------


def test_report_writes_markdown_and_figures_with_the_daemons_figures(
    recorded: tuple[Path, RunResult], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path, result = recorded
    out = tmp_path / "report"
    payload = _json(capsys, ["report", str(path), "--out", str(out), "--json"])

    for key in METRIC_KEYS:
        assert _same(payload[key], result.metrics[key]), key
    # The daemon's percentiles come from 1 us bins; numpy's on the file are exact.
    for name in ("compute_p50_s", "compute_p99_s", "compute_p999_s", "wake_p99_s"):
        assert payload["timing"][name.replace("wake_", "wake_latency_")] == pytest.approx(
            result.timing[name], abs=1.01e-6
        ), name
    assert payload["timing"]["compute_max_s"] == pytest.approx(
        result.timing["compute_max_s"], abs=1.01e-6
    )
    assert payload["rows"] == result.ticks
    assert payload["complete"] is True
    assert payload["latch_episodes"] == 0

    names = sorted(Path(p).name for p in payload["plots"])
    assert names == ["handoff.png", "spectrum.png", "time.png", "timing.png"]
    for name in names:
        assert (out / name).read_bytes()[:8] == PNG_SIGNATURE
    text = (out / "report.md").read_text()
    assert "| `controller.name` | abcc |" in text
    assert "| `metrics.skip_s` | 2.0 |" in text
    assert f"| fw_rms | {result.metrics['fw_rms']:.4g} | m/s^2 |" in text
    assert "| compute (read to write) |" in text
    for name in names:
        assert f"]({name})" in text


def test_report_counts_watchdog_latches(
    recorded_with_stale_stretch: tuple[Path, RunResult],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    path, _ = recorded_with_stale_stretch
    payload = _json(capsys, ["report", str(path), "--out", str(tmp_path), "--json"])
    assert payload["latch_episodes"] == 1
    assert payload["stale_ticks"] == 100
    # 0 A from the 5th stale tick to the 19th fresh one; the 20th re-arms. The channel holds
    # the state each tick started in, one tick behind the output, but counts the same.
    assert payload["latched_ticks"] == (100 - 4) + 19
    assert "latched 1 times" in (tmp_path / "report.md").read_text()


def test_report_of_a_run_shorter_than_the_skip_still_writes(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "short.h5"
    _record(path, 1.0)
    capsys.readouterr()  # the daemon's log lines
    payload = _json(capsys, ["report", str(path), "--out", str(tmp_path / "r"), "--json"])
    assert "fw_rms" not in payload
    assert "metrics.skip_s" in payload["note"]
    assert (tmp_path / "r" / "report.md").exists()


def _not_a_recording(tmp_path: Path, kind: str) -> Path:
    path = tmp_path / f"{kind}.h5"
    if kind == "text":
        path.write_text("t,acc_seat\n0,1\n")
    elif kind == "other-hdf5":
        with h5py.File(path, "w") as f:
            f["signal"] = np.zeros(10)
    elif kind == "other-table":
        with h5py.File(path, "w") as f:
            f["data"] = np.zeros(10, dtype=[("tick", "<i8"), ("acc_seat", "<f8")])
            f.attrs["period_s"] = 0.001
    return path


@pytest.mark.parametrize(
    ("kind", "message"),
    [
        ("missing", "no such recording file"),
        ("text", "not a readable HDF5 file"),
        ("other-hdf5", "not a seatctl recording"),
        ("other-table", "no channel acc_base, rel_disp, i_cmd"),
    ],
)
def test_report_refuses_what_is_not_a_recording(
    kind: str, message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _not_a_recording(tmp_path, kind)
    assert main(["report", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert str(path) in err
    assert message in err
    assert not (tmp_path / "out").exists()


def test_report_out_must_be_a_directory(
    recorded: tuple[Path, RunResult], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path, _ = recorded
    target = tmp_path / "file"
    target.write_text("x")
    assert main(["report", str(path), "--out", str(target)]) == 2
    assert "not a directory" in capsys.readouterr().err
