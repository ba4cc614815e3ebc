"""Loading force tests: CSV with a header, the provided dataset, and refusing bad files."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from identify_helpers import FIXTURES

from seatctl.cli import main
from seatctl.errors import InputFileError
from seatctl.identify.datasets import (
    derive_velocity,
    load_csv,
    load_tests,
    parse_dataset_name,
)


def test_dataset_name_encodes_amplitude_frequency_current_with_x_as_point() -> None:
    assert parse_dataset_name("25mm0x25Hz0x5A.txt") == pytest.approx((0.025, 0.25, 0.5))
    assert parse_dataset_name("2mm5Hz1A.txt") == pytest.approx((0.002, 5.0, 1.0))
    assert parse_dataset_name("notes.txt") is None


def test_provided_folder_loads_thirty_tests_in_si(real_tests: list) -> None:
    assert len(real_tests) == 30
    by_name = {t.name: t for t in real_tests}
    test = by_name["25mm0x25Hz0x5A.txt"]
    assert test.nominal_current_a == 0.5
    assert test.frequency_hz == 0.25
    # 25 mm nominal stroke, read in mm and stored in m.
    assert 0.020 < np.max(np.abs(test.x_m)) < 0.030
    # v = A omega = 25 mm x 2 pi x 0.25 Hz = 39.3 mm/s, the dataset's velocity column.
    assert np.max(np.abs(test.v_m_s)) == pytest.approx(0.025 * 2 * math.pi * 0.25, rel=0.01)
    assert not test.velocity_derived


def test_derived_velocity_matches_the_machines_velocity_channel(real_tests: list) -> None:
    # The dataset's own velocity column is an independent measurement of what the
    # Savitzky-Golay derivative of its displacement should give. They agree to 0.1-0.3 %
    # of peak-to-peak on most tests and 2.7 % on the 5 Hz ones sampled at 5 ms, whatever
    # the window (10-40 ms), so there the difference is in the machine's channel.
    for test in real_tests:
        derived = derive_velocity(test.t_s, test.x_m)
        rms = np.sqrt(np.mean((derived - test.v_m_s) ** 2))
        assert rms < 0.03 * np.ptp(test.v_m_s), test.name


def test_derived_velocity_of_a_sine_is_its_closed_form_derivative() -> None:
    t = np.arange(0.0, 2.0, 1e-3)
    x = 0.008 * np.sin(2 * math.pi * 2.0 * t)
    v = derive_velocity(t, x)
    exact = 0.008 * 2 * math.pi * 2.0 * np.cos(2 * math.pi * 2.0 * t)
    assert np.max(np.abs(v - exact)) < 1e-3 * np.max(np.abs(exact))


def test_csv_units_in_brackets_convert_to_si_and_v_is_derived() -> None:
    test = load_csv(FIXTURES / "damper_8mm_2hz.csv")
    assert np.max(np.abs(test.x_m)) == pytest.approx(0.008, rel=1e-3)
    assert test.velocity_derived
    assert np.max(np.abs(test.v_m_s)) == pytest.approx(0.008 * 2 * math.pi * 2.0, rel=0.01)
    assert sorted(set(test.current_a)) == [0.0, 1.0, 2.0]


def test_current_option_fills_a_file_without_current_column(tmp_path: Path) -> None:
    path = tmp_path / "one.csv"
    path.write_text("t,x,v,force\n" + "".join(f"{i * 1e-3},0,0.1,{i}\n" for i in range(20)))
    assert load_csv(path, current_a=0.75).nominal_current_a == 0.75


def test_a_directory_without_test_files_is_refused(tmp_path: Path) -> None:
    with pytest.raises(InputFileError, match="no test files"):
        load_tests([tmp_path])


_GOOD_ROWS = "".join(f"{i * 1e-3},{i * 1e-4},{i * 2.0},0.5\n" for i in range(20))

BAD_FILES = {
    "missing column": (
        "t,x,current\n" + "".join(f"{i},0,0\n" for i in range(20)),
        "missing column(s) 'force'",
    ),
    "nan": (
        "t,x,force,current\n" + _GOOD_ROWS + "0.5,nan,1,0.5\n",
        "non-finite value (NaN or inf) in column 'x' at data row 21",
    ),
    "time backwards": (
        "t,x,force,current\n" + _GOOD_ROWS + "0.005,0,0,0.5\n",
        "time is not strictly increasing",
    ),
    "unknown unit": (
        "t [s],x [inch],force [N],current [A]\n" + _GOOD_ROWS,
        "unknown unit 'inch' for column 'x'",
    ),
    "not numbers": ("t,x,force,current\n" + _GOOD_ROWS + "a,b,c,d\n", "unreadable data"),
    "no current": (
        "t,x,force\n" + "".join(f"{i * 1e-3},0,1\n" for i in range(20)),
        "no 'current' column",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_bad_file_raises_naming_file_and_problem(tmp_path: Path, case: str) -> None:
    text, problem = BAD_FILES[case]
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(InputFileError) as info:
        load_tests([path])
    assert info.value.path == str(path)
    assert problem in info.value.problem


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_bad_file_exits_2_with_message(
    tmp_path: Path, case: str, capsys: pytest.CaptureFixture[str]
) -> None:
    text, problem = BAD_FILES[case]
    path = tmp_path / "bad.csv"
    path.write_text(text)
    assert main(["identify", "damper", str(path)]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and problem in err


def test_unreadable_and_missing_files_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    binary = tmp_path / "binary.csv"
    binary.write_bytes(b"\xff\xfe\x00\x81garbage")
    assert main(["identify", "damper", str(binary)]) == 2
    assert f"{binary}: is not UTF-8 text" in capsys.readouterr().err
    missing = tmp_path / "absent.csv"
    assert main(["identify", "spring", str(missing)]) == 2
    assert f"{missing}: no such file" in capsys.readouterr().err


def test_dataset_file_with_wrong_column_count_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "2mm5Hz1A.txt"
    path.write_text("".join(f"{i * 1e-3} 0 0\n" for i in range(20)))
    with pytest.raises(InputFileError, match="expected 4 columns, found 3"):
        load_tests([path])


def test_a_short_row_is_reported_with_its_line_number(tmp_path: Path) -> None:
    from seatctl.errors import InputFileError
    from seatctl.identify.datasets import load_csv

    path = tmp_path / "ragged.csv"
    path.write_text("t,x,force\n0,0,1\n0.001,0.1\n", encoding="utf-8")
    with pytest.raises(InputFileError, match=r"line 3: 2 values, expected 3"):
        load_csv(path, current_a=0.5)
