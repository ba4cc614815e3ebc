"""Loading recordings for ``seatctl metrics``: column choice, time, dispatch."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from seatctl.errors import InputFileError
from seatctl.io.loaders import LOADERS, load_recording


def _write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


def test_loader_returns_the_file_numbers_row_for_row(tmp_path: Path) -> None:
    rng = np.random.default_rng(5)
    data = np.column_stack([10.0 + np.arange(50) / 200.0, rng.standard_normal((50, 3))])
    path = tmp_path / "rec.csv"
    np.savetxt(path, data, delimiter=",", header="t,acc_seat,acc_base,current", comments="")
    rec = load_recording(path)
    reference = np.loadtxt(path, delimiter=",", skiprows=1)
    assert rec.fs_hz == pytest.approx(200.0)
    assert rec.t0_s == pytest.approx(10.0)
    np.testing.assert_array_equal(rec.acc_seat, reference[:, 1])
    np.testing.assert_array_equal(rec.acc_base, reference[:, 2])
    np.testing.assert_array_equal(rec.current, reference[:, 3])
    assert rec.rel_disp is None
    assert rec.duration_s == pytest.approx(0.25)


def test_command_current_is_preferred_and_comments_are_skipped(tmp_path: Path) -> None:
    text = "# recorded on the rig\nt,acc_seat,current,i_cmd\n0,1,9,0.5\n\n0.001,2,9,0.5\n"
    rec = load_recording(_write(tmp_path / "c.csv", text))
    assert rec.current_column == "i_cmd"
    np.testing.assert_array_equal(rec.current, [0.5, 0.5])


def test_acc_fallback_only_when_it_is_the_only_acceleration(tmp_path: Path) -> None:
    path = _write(tmp_path / "two.csv", "t,acc,acc_x\n0,1,1\n0.001,1,1\n")
    with pytest.raises(InputFileError, match="no column 'acc_seat'"):
        load_recording(path)
    assert load_recording(path, column="acc_x").seat_column == "acc_x"


def test_base_defaults_to_acc_base_only_when_present(tmp_path: Path) -> None:
    path = _write(tmp_path / "s.csv", "t,acc_seat\n0,1\n0.001,1\n")
    assert load_recording(path).acc_base is None


def test_other_suffixes_are_refused_with_the_supported_list(tmp_path: Path) -> None:
    path = _write(tmp_path / "rec.mat", "not a recording")
    with pytest.raises(
        InputFileError, match=r"unsupported file type '\.mat' \(supported: \.csv, \.h5, \.hdf5\)"
    ):
        load_recording(path)
    assert set(LOADERS) == {".csv", ".h5", ".hdf5"}


def test_unused_columns_may_hold_text(tmp_path: Path) -> None:
    path = _write(tmp_path / "l.csv", "t,acc_seat,label\n0,1,start\n0.001,2,run\n")
    np.testing.assert_array_equal(load_recording(path).acc_seat, [1.0, 2.0])
