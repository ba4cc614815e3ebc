"""Metrics that overflow are refused naming the channel, never printed as null or 0."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from seatctl.cli import main
from seatctl.metrics.comfort import crest_factor
from seatctl.metrics.summary import NonFiniteMetricError, compute_metrics

FS_HZ = 1000.0


def _sine(scale: float, n: int = 5000) -> np.ndarray:
    t = np.arange(n) / FS_HZ
    return scale * np.sin(2 * math.pi * 4.0 * t)


@pytest.mark.parametrize(
    ("channel", "kwargs"),
    [
        ("acc_seat", {"acc_seat": _sine(1e200)}),
        ("acc_seat", {"acc_seat": _sine(1e80)}),  # only the fourth power (VDV) overflows
        ("acc_base", {"acc_seat": _sine(1.0), "acc_base": _sine(1e200)}),
        ("rel_disp", {"acc_seat": _sine(1.0), "rel_disp": _sine(1e200)}),
        ("current", {"acc_seat": _sine(1.0), "current": np.full(5000, 1.7e308)}),
    ],
)
def test_an_overflowing_channel_is_named(channel: str, kwargs: dict[str, np.ndarray]) -> None:
    with pytest.raises(NonFiniteMetricError) as info:
        compute_metrics(fs_hz=FS_HZ, refuse_overflow=True, **kwargs)
    assert info.value.channel == channel


def test_physical_values_give_the_same_numbers_either_way() -> None:
    seat, base = _sine(0.8), _sine(1.3) + 0.1
    lax = compute_metrics(seat, FS_HZ, acc_base=base, rel_disp=seat * 1e-3, current=seat**2)
    strict = compute_metrics(
        seat, FS_HZ, acc_base=base, rel_disp=seat * 1e-3, current=seat**2, refuse_overflow=True
    )
    assert strict == lax
    assert all(math.isfinite(v) for v in strict.to_dict().values())


def test_the_crest_factor_of_an_overflowed_signal_is_not_zero() -> None:
    with np.errstate(over="ignore"):
        assert math.isnan(crest_factor(_sine(1e200)))


def _csv(path: Path, column: str, values: np.ndarray) -> Path:
    t = np.arange(values.size) / FS_HZ
    rows = "".join(f"{ti:.17g},{vi:.17g}\n" for ti, vi in zip(t, values, strict=True))
    path.write_text(f"t,{column}\n{rows}")
    return path


@pytest.mark.parametrize("json_flag", [[], ["--json"]])
def test_metrics_of_1e300_values_exit_2_naming_file_and_column(
    json_flag: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _csv(tmp_path / "huge.csv", "acc", _sine(1e300))
    code = main(["metrics", str(path), *json_flag])
    out, err = capsys.readouterr()
    assert code == 2
    assert f"{path}: column 'acc': values too large" in err and "non-finite" in err
    assert out == "" and "Traceback" not in err


@pytest.mark.parametrize("cell", ["inf", "-inf", "nan", "1e309"])
def test_non_finite_cells_are_refused_with_their_line(
    cell: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    lines = [f"{i / FS_HZ:.6f},{cell if i == 3000 else '0.1'}" for i in range(5000)]
    path = tmp_path / "cells.csv"
    path.write_text("t,acc_seat\n" + "\n".join(lines) + "\n")
    assert main(["metrics", str(path)]) == 2
    assert "line 3002" in capsys.readouterr().err
