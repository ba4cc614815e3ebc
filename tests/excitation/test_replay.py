"""Replay of user drive CSVs (file:PATH): accepted files and every refusal."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from seatctl.cli import main
from seatctl.config import ExcitationConfig
from seatctl.errors import ConfigError, InputFileError, UsageError
from seatctl.excitation import make_excitation, replay, write_drive_csv
from seatctl.excitation.harmonic import harmonic

T = 0.001


def write(path: Path, header: str, rows: list[list[object]]) -> Path:
    path.write_text(header + "\n" + "".join(",".join(map(str, r)) + "\n" for r in rows))
    return path


def sine_rows(step: float, n: int, column: str = "z") -> list[list[object]]:
    w = 2 * np.pi * 2.0
    rows: list[list[object]] = []
    for k in range(n):
        t = k * step
        value = 0.008 * np.sin(w * t) if column == "z" else -0.008 * w * w * np.sin(w * t)
        rows.append([repr(float(t)), repr(float(value))])
    return rows


def test_displacement_file_replays_with_derived_velocity_and_acceleration(
    tmp_path: Path,
) -> None:
    path = write(tmp_path / "drive.csv", "t,z", sine_rows(T, 2001))
    m = replay(path, T)
    w = 2 * np.pi * 2.0
    assert m.n_samples == 2001
    assert m.name == f"file:{path}"
    np.testing.assert_allclose(m.zd[5:-5], 0.008 * w * np.cos(w * m.t[5:-5]), atol=1e-5)
    np.testing.assert_allclose(m.zdd[5:-5], -0.008 * w * w * np.sin(w * m.t[5:-5]), atol=1e-3)


def test_acceleration_file_is_integrated_without_drift(tmp_path: Path) -> None:
    # 20.3 s, not a whole number of cycles, with a 0.05 m/s^2 bias that would
    # otherwise grow into a 10 m parabola.
    rows = sine_rows(T, 20301, column="acc")
    rows = [[t, repr(float(a) + 0.05)] for t, a in rows]
    m = replay(write(tmp_path / "acc.csv", "t,acc", rows), T)
    truth = 0.008 * np.sin(2 * np.pi * 2.0 * m.t)
    middle = slice(2000, -2000)
    assert np.max(np.abs(m.z[middle] - truth[middle])) < 0.5e-3
    assert np.max(np.abs(m.z - truth)) < 2e-3


def test_file_at_an_integer_fraction_of_the_rate_is_interpolated(tmp_path: Path) -> None:
    m = replay(write(tmp_path / "slow.csv", "t,z", sine_rows(0.004, 501)), T)
    assert m.n_samples == 2001
    truth = 0.008 * np.sin(2 * np.pi * 2.0 * m.t)
    assert np.max(np.abs(m.z - truth)) < 0.008 * (2 * np.pi * 2.0 * 0.004) ** 2 / 8 + 1e-9


def test_written_drive_csv_reads_back_identically(tmp_path: Path) -> None:
    original = harmonic(0.01, 1.5, 2.0, T)
    path = tmp_path / "out.csv"
    write_drive_csv(original, path)
    table = np.loadtxt(path, delimiter=",", skiprows=1)
    assert path.read_text().splitlines()[0] == "t,z,zd,zdd"
    np.testing.assert_array_equal(table[:, 1], original.z)
    back = replay(path, T)
    for name in ("t", "z", "zd", "zdd"):
        np.testing.assert_array_equal(getattr(back, name), getattr(original, name))


def test_shorter_duration_cuts_and_longer_is_refused(tmp_path: Path) -> None:
    path = write(tmp_path / "d.csv", "t,z", sine_rows(T, 2001))
    cfg = ExcitationConfig(name=f"file:{path}")
    assert make_excitation(cfg, T).n_samples == 2001  # the whole file, not duration_s
    assert make_excitation(cfg, T, duration_s=1.0).n_samples == 1001
    with pytest.raises(InputFileError, match=r"asked for 5 s .* only 2 s"):
        make_excitation(cfg, T, duration_s=5.0)


BAD_FILES = {
    "no_t": ("z,acc", [[0, 0], [1, 1], [2, 2]], "no 't' column"),
    "no_signal": ("t,zd", [[0, 0], [0.001, 0], [0.002, 0]], "neither a 'z'"),
    "text_cell": ("t,z", [[0, 0], [0.001, "abc"], [0.002, 0]], "line 3, column 'z': 'abc'"),
    "nan": ("t,z", [[0, 0], [0.001, "nan"], [0.002, 0]], "'nan' is not finite"),
    "inf": ("t,z", [[0, 0], [0.001, "inf"], [0.002, 0]], "'inf' is not finite"),
    "backwards": ("t,z", [[0, 0], [0.002, 0], [0.001, 0], [0.003, 0]], "not strictly increasing"),
    "repeated_t": ("t,z", [[0, 0], [0.001, 0], [0.001, 0], [0.002, 0]], "not strictly increasing"),
    "uneven": (
        "t,z",
        [[0, 0], [0.001, 0], [0.002, 0], [0.00305, 0], [0.004, 0]],
        "not uniform",
    ),
    "wrong_rate": ("t,z", [[k * 0.0025, 0] for k in range(10)], "400 Hz .* 1000 Hz"),
    "too_fast": ("t,z", [[k * 0.0005, 0] for k in range(10)], "2000 Hz .* 1000 Hz"),
    "too_short": ("t,z", [[0, 0], [0.001, 0]], "need at least 3"),
    "short_row": ("t,z", [[0, 0], [0.001], [0.002, 0]], "line 3: 1 cells"),
    "header_only": ("t,z", [], "0 data row"),
    "zd_without_z": ("t,acc,zd", [[0, 0, 0], [0.001, 0, 0], [0.002, 0, 0]], "'zd' .* needs"),
}


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_bad_file_is_refused_naming_file_and_problem(
    case: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    header, rows, problem = BAD_FILES[case]
    path = write(tmp_path / f"{case}.csv", header, rows)
    with pytest.raises(InputFileError, match=problem) as info:
        replay(path, T)
    assert str(path) in str(info.value)
    assert isinstance(info.value, UsageError)
    code = main(["excitation", f"file:{path}", "--out", str(tmp_path / "o.csv")])
    assert code == 2
    err = capsys.readouterr().err
    assert str(path) in err


def test_missing_and_empty_files_are_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    missing = tmp_path / "nope.csv"
    with pytest.raises(InputFileError, match="no such file"):
        replay(missing, T)
    empty = tmp_path / "empty.csv"
    empty.write_text("")
    with pytest.raises(InputFileError, match="empty file"):
        replay(empty, T)
    with pytest.raises(InputFileError, match="not a regular file"):
        replay(tmp_path, T)
    assert main(["excitation", f"file:{missing}", "--out", str(tmp_path / "o.csv")]) == 2
    assert "nope.csv: no such file" in capsys.readouterr().err


def test_unknown_name_is_a_config_error_listing_names() -> None:
    # The constructor does not validate (load_config does), so this reaches the dispatcher.
    with pytest.raises(ConfigError, match=r"unknown excitation 'em10'.*harmonic.*sweep"):
        make_excitation(ExcitationConfig(name="em10"), T)
    with pytest.raises(ConfigError, match="file:PATH"):
        make_excitation(ExcitationConfig(name="file:"), T)
