"""Force tests a fit cannot use are refused naming the file, never a traceback or an overflow.

Each case ran into numpy or scipy before (1e300 values: ValueError from least_squares or
LinAlgError from lstsq; a test with zero force: ZeroDivisionError in the weights) or
fitted something meaningless (a constant displacement).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from seatctl.cli import main


def _write(path: Path, x_m: np.ndarray, force_n: np.ndarray, current_a: float = 1.0) -> Path:
    t = np.arange(x_m.size) * 1e-3
    rows = "".join(
        f"{ti:.17g},{xi:.17g},{fi:.17g},{current_a:.17g}\n"
        for ti, xi, fi in zip(t, x_m, force_n, strict=True)
    )
    path.write_text("t,x,force,current\n" + rows)
    return path


def _harmonic(n: int = 2000) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(n) * 1e-3
    x = 0.008 * np.sin(2 * math.pi * 2.0 * t)
    force = 400.0 * np.tanh(30.0 * np.gradient(x, t)) + 1000.0 * np.gradient(x, t)
    return x, force


def _run(args: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    code = main(args)
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return code, err


@pytest.mark.parametrize("target", ["damper", "spring"])
def test_values_of_1e300_are_refused_naming_the_column(
    target: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    x, force = _harmonic()
    path = _write(tmp_path / "huge.csv", x * 1e300, force * 1e300)
    code, err = _run(["identify", target, str(path)], capsys)
    assert code == 2
    assert str(path) in err and "column 'x'" in err and "unit" in err


@pytest.mark.parametrize("target", ["damper", "spring"])
def test_a_test_with_zero_force_beside_a_good_one_is_refused_naming_it(
    target: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    x, force = _harmonic()
    good = _write(tmp_path / "good.csv", x, force)
    zero = _write(tmp_path / "zero.csv", x, np.zeros_like(force))
    code, err = _run(["identify", target, str(good), str(zero)], capsys)
    assert code == 2
    assert f"{zero}: the force is constant" in err


@pytest.mark.parametrize("target", ["damper", "spring"])
def test_a_constant_displacement_is_no_motion(
    target: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _, force = _harmonic()
    path = _write(tmp_path / "still.csv", np.full(force.size, 0.01), force)
    code, err = _run(["identify", target, str(path)], capsys)
    assert code == 2
    assert f"{path}: no motion" in err


def test_a_tiny_but_moving_test_fits_without_overflow(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # A stroke of 8 nm and a current of 1 nA: the bounds divide by these scales and
    # must stay finite.
    x, force = _harmonic()
    path = _write(tmp_path / "tiny.csv", x * 1e-6, force * 1e-3, current_a=1e-9)
    with np.errstate(all="raise"):
        code, err = _run(["identify", "damper", str(path), "--starts", "1", "--json"], capsys)
    assert code in (0, 2), err
    if code == 2:
        assert str(path) in err or "plant.damper" in err


@pytest.mark.parametrize(
    ("option", "value"),
    [
        ("--current", "nan"),
        ("--current", "-1"),
        ("--velocity-window", "nan"),
        ("--velocity-window", "inf"),
        ("--starts", "0"),
        ("--seed", "-1"),
    ],
)
def test_numeric_options_of_identify_damper_are_range_checked(
    option: str, value: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    x, force = _harmonic()
    path = _write(tmp_path / "good.csv", x, force)
    code, err = _run(["identify", "damper", str(path), option, value], capsys)
    assert code == 2
    assert option in err


@pytest.mark.parametrize(
    ("option", "value"),
    [
        ("--frequency", "inf"),
        ("--frequency", "1e6"),
        ("--amplitude", "nan"),
        ("--duration", "1e9"),
        ("--i-max", "5"),
        ("--velocity-noise", "inf"),
    ],
)
def test_numeric_options_of_check_inverse_are_range_checked(
    option: str, value: str, capsys: pytest.CaptureFixture[str]
) -> None:
    code, err = _run(["identify", "check-inverse", option, value], capsys)
    assert code == 2
    assert option in err and "must be from" in err


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        (b"\x89PNG\r\n\x1a\n\x00\xff\xfe", "not UTF-8 text"),
        (b"- 1\n- 2\n", "mapping at the top level"),
        (b"plant:\n  damper:\n    b1: 100\n    bogus: 3\n", "plant.damper.bogus"),
        (b"plant:\n  damper:\n    k1: .inf\n", "plant.damper.k1"),
        (b"plant:\n  damper:\n    b1: .nan\n", "plant.damper.b1"),
        (b"plant:\n  damper:\n    b1: 100\n    b1: 200\n", "duplicate key"),
    ],
    ids=["binary", "list", "unknown-key", "inf", "nan", "duplicate"],
)
def test_bad_params_files_are_refused(
    text: bytes, needle: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "params.yaml"
    path.write_bytes(text)
    code, err = _run(["identify", "check-inverse", "--params", str(path)], capsys)
    assert code == 2
    assert needle in err
