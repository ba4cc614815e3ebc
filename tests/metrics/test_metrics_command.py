"""``seatctl metrics`` on real CSV files: good files give numbers, bad files exit 2."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from seatctl.cli import main
from seatctl.metrics.weighting import wk_magnitude

FS = 1000.0
DESIGN_KEYS = (
    "fw_rms", "vdv", "mtvv", "crest", "rms_rd", "acc_pp", "rd_pp", "acc_peak", "seat", "i_mean",
)  # fmt: skip


def _write(path: Path, header: str, rows: list[str]) -> Path:
    path.write_text("\n".join([header, *rows]) + "\n", encoding="utf-8")
    return path


def _sine_rows(duration_s: float, with_time: bool = True) -> list[str]:
    rows = []
    for k in range(round(duration_s * FS)):
        t = k / FS
        base = math.sin(2 * math.pi * 2.0 * t)
        cells = [f"{0.5 * base:.9g}", f"{base:.9g}", f"{0.004 * base:.9g}", "0.25"]
        rows.append(",".join([f"{t:.3f}", *cells] if with_time else cells))
    return rows


@pytest.fixture
def good_csv(tmp_path: Path) -> Path:
    return _write(tmp_path / "run.csv", "t,acc_seat,acc_base,rel_disp,i_cmd", _sine_rows(12.0))


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(["metrics", *argv])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_good_file_prints_design_keys_at_top_level(
    good_csv: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, out, _ = _run(capsys, str(good_csv), "--json", "--skip", "4")
    assert code == 0
    result = json.loads(out)
    assert set(DESIGN_KEYS) <= set(result)
    a_w = 0.5 * float(wk_magnitude(2.0)) / math.sqrt(2)
    assert result["fw_rms"] == pytest.approx(a_w, rel=2e-3)
    assert result["seat"] == pytest.approx(0.5, rel=1e-6)
    assert result["acc_peak"] == pytest.approx(0.5, rel=1e-4)
    assert result["rd_pp"] == pytest.approx(0.008, rel=1e-4)
    assert result["i_mean"] == pytest.approx(0.25)
    assert result["window_start_s"] == pytest.approx(4.0)
    assert result["window_end_s"] == pytest.approx(12.0)
    assert result["fs_hz"] == pytest.approx(FS)


def test_text_table_names_the_window(good_csv: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = _run(capsys, str(good_csv))
    assert code == 0
    assert "window 2-12 s" in out
    assert "fw_rms" in out and "vdv" in out


def test_file_without_time_uses_fs_and_acc_fallback(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rows = [r.split(",")[0] for r in _sine_rows(6.0, with_time=False)]
    path = _write(tmp_path / "acc.csv", "acc", rows)
    code, out, _ = _run(capsys, str(path), "--fs", "1000", "--json")
    assert code == 0
    result = json.loads(out)
    assert result["column"] == "acc"
    assert result["acc_peak"] == pytest.approx(0.5, rel=1e-4)
    assert result["seat"] is None  # no base column: NaN, printed as null


def test_explicit_columns_are_used(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rows = _sine_rows(6.0)
    path = _write(tmp_path / "named.csv", "t,upper,lower,rel_disp,i_cmd", rows)
    code, out, _ = _run(capsys, str(path), "--column", "upper", "--base-column", "lower", "--json")
    assert code == 0
    assert json.loads(out)["seat"] == pytest.approx(0.5, rel=1e-6)


def _bad_files(tmp_path: Path) -> dict[str, tuple[Path, list[str], str]]:
    ok = _sine_rows(4.0)
    nan_rows = list(ok)
    nan_rows[10] = "0.010,nan,0,0,0"
    text_rows = list(ok)
    text_rows[7] = "0.007,abc,0,0,0"
    back_rows = list(ok)
    back_rows[20] = "0.005,0,0,0,0"
    jitter_rows = list(ok)
    jitter_rows[30] = "0.0305,0,0,0,0"
    header = "t,acc_seat,acc_base,rel_disp,i_cmd"
    return {
        "missing": (tmp_path / "nope.csv", [], "no such file"),
        "suffix": (_write(tmp_path / "run.txt", header, ok), [], "supported: .csv"),
        "column": (
            _write(tmp_path / "col.csv", "t,x,y", [r.rsplit(",", 3)[0] + ",1" for r in ok]),
            [],
            "no column 'acc_seat'",
        ),
        "named column": (_write(tmp_path / "c2.csv", header, ok), ["--column", "q"], "'q'"),
        "base column": (
            _write(tmp_path / "c3.csv", header, ok),
            ["--base-column", "floor"],
            "no column 'floor'",
        ),
        "text": (_write(tmp_path / "text.csv", header, text_rows), [], "'abc' is not a number"),
        "nan": (_write(tmp_path / "nan.csv", header, nan_rows), [], "finite"),
        "backwards": (_write(tmp_path / "back.csv", header, back_rows), [], "not increasing"),
        "jitter": (_write(tmp_path / "jit.csv", header, jitter_rows), [], "not uniformly"),
        "no rate": (
            _write(tmp_path / "norate.csv", "acc_seat", [r.split(",")[1] for r in ok]),
            [],
            "no --fs",
        ),
        "empty": (_write(tmp_path / "empty.csv", "", []), [], "empty file"),
        "no rows": (_write(tmp_path / "hdr.csv", header, []), [], "no data rows"),
        "ragged": (_write(tmp_path / "rag.csv", header, [*ok[:5], "0.005,1"]), [], "fields"),
        "short": (_write(tmp_path / "short.csv", header, ok[:1500]), [], "nothing is left"),
        "fs conflict": (_write(tmp_path / "fs.csv", header, ok), ["--fs", "500"], "contradicts"),
        "bad fs": (_write(tmp_path / "fs2.csv", header, ok), ["--fs", "-3"], "positive"),
    }


@pytest.mark.parametrize(
    "case",
    [
        "missing", "suffix", "column", "named column", "base column", "text", "nan",
        "backwards", "jitter", "no rate", "empty", "no rows", "ragged", "short",
        "fs conflict", "bad fs",
    ],
)  # fmt: skip
def test_bad_file_exits_2_and_names_the_problem(
    case: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path, extra, problem = _bad_files(tmp_path)[case]
    code, out, err = _run(capsys, str(path), *extra)
    assert code == 2
    assert problem in err
    assert out == ""


def test_missing_column_message_lists_the_columns(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _write(tmp_path / "cols.csv", "t,upper,lower", ["0,1,2", "0.001,1,2"])
    _, _, err = _run(capsys, str(path))
    assert "the file has: t, upper, lower" in err


def test_negative_skip_is_a_config_error(
    good_csv: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, _, err = _run(capsys, str(good_csv), "--skip", "-1")
    assert code == 2
    assert "metrics.skip_s" in err
