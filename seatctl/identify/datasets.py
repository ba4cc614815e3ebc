"""Loaders for force tests from a test machine: CSV with a header, or the provided dataset.

Two formats are understood, both converted to SI on the way in:

- **CSV** with a header row naming the columns ``t``, ``x``, ``force`` and optionally
  ``v`` and ``current`` (aliases: ``time``, ``disp``/``displacement``,
  ``f``, ``vel``/``velocity``, ``i``). A unit may follow in brackets,
  ``x [mm]`` or ``x (mm)``; without one the column is SI. Known units: ``s``/``ms``,
  ``m``/``mm``, ``m/s``/``mm/s``, ``N``/``kN``, ``A``/``mA``. Columns are separated by
  commas, semicolons, tabs or spaces (whichever the header uses); other columns are
  ignored.
- **The provided MR-damper test dataset**: files named ``<amp>mm<freq>Hz<current>A.txt``
  (``x`` for the decimal point, ``25mm0x25Hz0x5A.txt`` = 25 mm, 0.25 Hz, 0.5 A), no
  header, whitespace-separated columns time [s], displacement [mm], velocity [mm/s],
  force [N]. The current comes from the name.

When a file has no velocity column the velocity is derived from the displacement with a
Savitzky-Golay differentiating filter (cubic, window ``velocity_window_s``, default 20 ms):
it differentiates and low-passes in one zero-phase step, so the force-velocity loop is not
shifted in time and displacement-sensor noise is not amplified the way a plain difference
would amplify it.

Every problem with a file raises :class:`~seatctl.errors.InputFileError` naming the file.
"""

from __future__ import annotations

import io
import re
import warnings
from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from scipy.signal import savgol_filter

from seatctl.errors import InputFileError
from seatctl.io.textfile import read_user_text

#: Default window of the velocity-deriving filter [s].
VELOCITY_WINDOW_S = 0.02

#: Fewer samples than this cannot describe even one loop.
MIN_SAMPLES = 8

#: Largest magnitude of each column (SI, after unit conversion) that any force test of a
#: seat damper or spring could hold, with margin: a 10 m stroke, 100 m/s, 10 MN, 100 A,
#: 30 years of record. Beyond these the file holds garbage or a unit slip (micrometres
#: read as metres), and the fits' squares would overflow.
PHYSICAL_LIMITS: dict[str, float] = {
    "t": 1e9,
    "x": 10.0,
    "v": 100.0,
    "force": 1e7,
    "current": 100.0,
}

#: Below these a test has no motion (m, m/s) or no force (N) to fit.
MOTION_FLOOR_M = 1e-9
VELOCITY_FLOOR_M_S = 1e-9
FORCE_FLOOR_N = 1e-6

DATASET_NAME = re.compile(
    r"^(?P<amp>[0-9]+(?:x[0-9]+)?)mm(?P<freq>[0-9]+(?:x[0-9]+)?)Hz"
    r"(?P<cur>[0-9]+(?:x[0-9]+)?)A\.txt$"
)

_ALIASES: dict[str, str] = {
    "t": "t",
    "time": "t",
    "x": "x",
    "disp": "x",
    "displacement": "x",
    "v": "v",
    "vel": "v",
    "velocity": "v",
    "force": "force",
    "f": "force",
    "current": "current",
    "i": "current",
}

#: Units as a user would write them, for error messages.
_UNIT_SPELLING: dict[str, tuple[str, ...]] = {
    "t": ("s", "ms"),
    "x": ("m", "mm"),
    "v": ("m/s", "mm/s"),
    "force": ("N", "kN"),
    "current": ("A", "mA"),
}

#: Factor to SI for each column's accepted units (lower-case spelling).
_UNITS: dict[str, dict[str, float]] = {
    "t": {"s": 1.0, "ms": 1e-3},
    "x": {"m": 1.0, "mm": 1e-3},
    "v": {"m/s": 1.0, "mm/s": 1e-3},
    "force": {"n": 1.0, "kn": 1e3},
    "current": {"a": 1.0, "ma": 1e-3},
}

_HEADER_TOKEN = re.compile(
    r"^\s*(?P<name>[A-Za-z_]+)\s*(?:[\[(]\s*(?P<unit>[^\])]*?)\s*[\])])?\s*$"
)


@dataclass(frozen=True, slots=True, eq=False)
class ForceTest:
    """One force test, in SI units.

    Attributes
    ----------
    name
        File name (the key of every per-test result).
    path
        Where it was read from.
    t_s, x_m, v_m_s, force_n, current_a
        Time [s], displacement [m], velocity [m/s], force [N] and coil current [A],
        one value per sample.
    velocity_derived
        True when ``v_m_s`` was derived from ``x_m`` (no velocity column).
    amplitude_m, frequency_hz
        Nominal amplitude and frequency when the file name encodes them, else ``None``.
    """

    name: str
    path: str
    t_s: NDArray[np.float64]
    x_m: NDArray[np.float64]
    v_m_s: NDArray[np.float64]
    force_n: NDArray[np.float64]
    current_a: NDArray[np.float64]
    velocity_derived: bool = False
    amplitude_m: float | None = None
    frequency_hz: float | None = None

    @property
    def n_samples(self) -> int:
        """Number of samples."""
        return int(self.t_s.shape[0])

    @property
    def nominal_current_a(self) -> float:
        """The test's current [A] (median, so a logged current with ripple works too)."""
        return float(np.median(self.current_a))

    @property
    def force_pp_n(self) -> float:
        """Peak-to-peak force [N], the NRMSE denominator."""
        return float(np.ptp(self.force_n))


def derive_velocity(
    t_s: NDArray[np.float64], x_m: NDArray[np.float64], window_s: float = VELOCITY_WINDOW_S
) -> NDArray[np.float64]:
    """Velocity from displacement by a zero-phase Savitzky-Golay derivative.

    Parameters
    ----------
    t_s
        Strictly increasing sample times [s].
    x_m
        Displacement [m].
    window_s
        Filter window [s]; rounded to an odd number of samples, at least 5.

    Returns
    -------
    numpy.ndarray
        Velocity [m/s].
    """
    dt = np.diff(t_s)
    dt_s = float(np.median(dt))
    n = x_m.shape[0]
    largest_odd = n if n % 2 else n - 1
    samples = min(max(5, round(window_s / dt_s) | 1), largest_odd)
    polyorder = min(3, samples - 2)
    if float(np.ptp(dt)) <= 0.01 * dt_s:
        return np.asarray(savgol_filter(x_m, samples, polyorder, deriv=1, delta=dt_s))
    # Uneven sampling: difference against the real times, then smooth with the same window.
    raw = np.gradient(x_m, t_s)
    return np.asarray(savgol_filter(raw, samples, polyorder))


def parse_dataset_name(name: str) -> tuple[float, float, float] | None:
    """Amplitude [m], frequency [Hz] and current [A] from a dataset file name, or None."""
    match = DATASET_NAME.match(name)
    if match is None:
        return None
    amp, freq, cur = (float(match[g].replace("x", ".")) for g in ("amp", "freq", "cur"))
    return amp * 1e-3, freq, cur


def _read_text(path: Path) -> str:
    # No size limit: a long test at a high rate is a big file, and it is what was asked for.
    return read_user_text(path, what="a force-test text file (CSV or dataset .txt)")


def first_data_line(text: str, first_line: int = 1) -> int:
    """Line number of the first row that is neither blank nor a comment."""
    for number, line in enumerate(text.splitlines(), start=first_line):
        stripped = line.strip()
        if stripped and not stripped.startswith("#"):
            return number
    return first_line


def _parse_numbers(
    path: Path, text: str, delimiter: str | None, n_columns: int, first_line: int = 1
) -> NDArray[np.float64]:
    # Checked row by row first, so that a short or long row is reported with its line
    # number rather than as numpy's parser message.
    for number, line in enumerate(text.splitlines(), start=first_line):
        stripped = line.strip()
        if not stripped or stripped.startswith("#"):
            continue
        cells = stripped.split(delimiter) if delimiter else stripped.split()
        if len(cells) != n_columns:
            if number == first_data_line(text, first_line):
                raise InputFileError(str(path), f"expected {n_columns} columns, found {len(cells)}")
            raise InputFileError(
                str(path), f"line {number}: {len(cells)} values, expected {n_columns}"
            )
    try:
        with warnings.catch_warnings():
            # An empty body is reported below as "no data rows", not as numpy's warning.
            warnings.simplefilter("ignore", UserWarning)
            data = np.loadtxt(io.StringIO(text), delimiter=delimiter, ndmin=2, dtype=np.float64)
    except ValueError as exc:
        raise InputFileError(str(path), f"unreadable data: {exc}") from exc
    if data.shape[0] == 0:
        raise InputFileError(str(path), "no data rows")
    if data.shape[1] != n_columns:
        raise InputFileError(str(path), f"expected {n_columns} columns, found {data.shape[1]}")
    return data


def _check_samples(path: Path, columns: dict[str, NDArray[np.float64]]) -> None:
    for name, values in columns.items():
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            raise InputFileError(
                str(path),
                f"non-finite value (NaN or inf) in column '{name}' at data row {int(bad[0]) + 1}",
            )
    for name, values in columns.items():
        _check_magnitude(path, name, values)
    t = columns["t"]
    if t.shape[0] < MIN_SAMPLES:
        raise InputFileError(str(path), f"only {t.shape[0]} samples, need at least {MIN_SAMPLES}")
    steps = np.diff(t)
    bad = np.flatnonzero(~(steps > 0.0))
    if bad.size:
        raise InputFileError(
            str(path), f"time is not strictly increasing at data row {int(bad[0]) + 2}"
        )


def _check_magnitude(path: Path, name: str, values: NDArray[np.float64]) -> None:
    limit = PHYSICAL_LIMITS.get(name)
    if limit is None or values.size == 0:
        return
    worst = int(np.argmax(np.abs(values)))
    if abs(values[worst]) > limit:
        unit = _UNIT_SPELLING[name][0]
        raise InputFileError(
            str(path),
            f"column '{name}' holds {values[worst]:.6g} {unit} at data row {worst + 1}, beyond "
            f"any force test (|{name}| <= {limit:g} {unit}); check the column's unit "
            f"(e.g. '{name} [{_UNIT_SPELLING[name][-1]}]')",
        )


def _check_test(test: ForceTest) -> ForceTest:
    """Refuse a test that a fit cannot use: no force variation, or no motion at all."""
    # A derived velocity, and a current from --current or the file name, as well.
    for name, values in (("v", test.v_m_s), ("current", test.current_a)):
        if not np.all(np.isfinite(values)):
            raise InputFileError(test.path, f"non-finite {name} (NaN or inf)")
        _check_magnitude(Path(test.path), name, values)
    if not test.force_pp_n > FORCE_FLOOR_N:
        raise InputFileError(
            test.path,
            f"the force is constant ({float(test.force_n[0]):g} N throughout): nothing to fit "
            "(and no peak-to-peak force to score a fit against); check the force column",
        )
    moving = float(np.ptp(test.x_m)) > MOTION_FLOOR_M or (
        float(np.max(np.abs(test.v_m_s))) > VELOCITY_FLOOR_M_S
    )
    if not moving:
        raise InputFileError(
            test.path,
            f"no motion: displacement varies by less than {MOTION_FLOOR_M:g} m and velocity "
            f"stays below {VELOCITY_FLOOR_M_S:g} m/s; nothing to fit",
        )
    return test


def _delimiter(header: str) -> str | None:
    for candidate in (",", ";", "\t"):
        if candidate in header:
            return candidate
    return None  # whitespace


def load_csv(
    path: str | Path,
    *,
    current_a: float | None = None,
    require_current: bool = True,
    velocity_window_s: float = VELOCITY_WINDOW_S,
) -> ForceTest:
    """Read one force test from a CSV file with a header (see the module docstring).

    Parameters
    ----------
    path
        The file.
    current_a
        Coil current [A] for a file without a ``current`` column.
    require_current
        Refuse a file with neither a current column nor ``current_a`` (damper tests);
        spring tests pass False and get 0 A.
    velocity_window_s
        Window of the velocity-deriving filter [s] when there is no ``v`` column.

    Returns
    -------
    ForceTest

    Raises
    ------
    InputFileError
        Unreadable file, missing column, unknown unit, NaN, non-monotonic time.
    """
    path = Path(path)
    text = _read_text(path)
    lines = text.splitlines()
    first = next((i for i, line in enumerate(lines) if line.strip()), None)
    if first is None:
        raise InputFileError(str(path), "empty file")
    header = lines[first]
    delimiter = _delimiter(header)
    tokens = header.split(delimiter) if delimiter else header.split()
    index: dict[str, tuple[int, float]] = {}
    for position, token in enumerate(tokens):
        match = _HEADER_TOKEN.match(token)
        if match is None:
            continue
        column = _ALIASES.get(match["name"].lower())
        if column is None:
            continue
        unit = match["unit"]
        scale = 1.0
        if unit is not None:
            factors = _UNITS[column]
            if unit.lower() not in factors:
                allowed = ", ".join(_UNIT_SPELLING[column])
                raise InputFileError(
                    str(path), f"unknown unit '{unit}' for column '{column}' (known: {allowed})"
                )
            scale = factors[unit.lower()]
        if column in index:
            raise InputFileError(str(path), f"column '{column}' appears twice in the header")
        index[column] = (position, scale)
    missing = [c for c in ("t", "x", "force") if c not in index]
    if missing:
        names = ", ".join(f"'{c}'" for c in missing)
        raise InputFileError(
            str(path),
            f"missing column(s) {names} in header '{header.strip()}' "
            "(needs t, x, force; optional v, current)",
        )
    if "current" not in index and current_a is None and require_current:
        raise InputFileError(
            str(path), "no 'current' column; add one or give the current with --current A"
        )
    data = _parse_numbers(path, "\n".join(lines[first + 1 :]), delimiter, len(tokens), first + 2)
    columns = {name: data[:, pos] * scale for name, (pos, scale) in index.items()}
    _check_samples(path, columns)
    if "current" in columns:
        current = columns["current"]
    else:
        current = np.full(data.shape[0], 0.0 if current_a is None else float(current_a))
    derived = "v" not in columns
    velocity = (
        derive_velocity(columns["t"], columns["x"], velocity_window_s) if derived else columns["v"]
    )
    return _check_test(
        ForceTest(
            name=path.name,
            path=str(path),
            t_s=columns["t"],
            x_m=columns["x"],
            v_m_s=velocity,
            force_n=columns["force"],
            current_a=current,
            velocity_derived=derived,
        )
    )


def load_dataset_file(path: str | Path) -> ForceTest:
    """Read one file of the provided MR-damper test dataset (see the module docstring).

    Parameters
    ----------
    path
        A ``<amp>mm<freq>Hz<current>A.txt`` file: time [s], displacement [mm],
        velocity [mm/s], force [N], whitespace separated, no header.

    Returns
    -------
    ForceTest
        In SI units, with the current, amplitude and frequency from the name.
    """
    path = Path(path)
    parsed = parse_dataset_name(path.name)
    if parsed is None:
        raise InputFileError(str(path), "name does not follow <amp>mm<freq>Hz<current>A.txt")
    amplitude_m, frequency_hz, current_a = parsed
    data = _parse_numbers(path, _read_text(path), None, 4)
    columns = {
        "t": data[:, 0],
        "x": data[:, 1] * 1e-3,
        "v": data[:, 2] * 1e-3,
        "force": data[:, 3],
    }
    _check_samples(path, columns)
    return _check_test(
        ForceTest(
            name=path.name,
            path=str(path),
            t_s=columns["t"],
            x_m=columns["x"],
            v_m_s=columns["v"],
            force_n=columns["force"],
            current_a=np.full(data.shape[0], current_a),
            amplitude_m=amplitude_m,
            frequency_hz=frequency_hz,
        )
    )


def _is_test_file(path: Path) -> bool:
    return path.is_file() and (
        path.suffix.lower() == ".csv" or DATASET_NAME.match(path.name) is not None
    )


def expand_paths(paths: Iterable[str | Path]) -> list[Path]:
    """Files to read: each file as given, each directory as its test files, sorted.

    A directory contributes its ``*.csv`` files and its dataset-named ``*.txt`` files
    (so a user can point the tool at the provided dataset's folder).
    """
    out: list[Path] = []
    for item in paths:
        path = Path(item)
        if path.is_dir():
            found = sorted(p for p in path.iterdir() if _is_test_file(p))
            if not found:
                raise InputFileError(
                    str(path),
                    "directory holds no test files (*.csv or <amp>mm<freq>Hz<current>A.txt)",
                )
            out.extend(found)
        else:
            out.append(path)
    return out


def load_test(
    path: str | Path,
    *,
    current_a: float | None = None,
    require_current: bool = True,
    velocity_window_s: float = VELOCITY_WINDOW_S,
) -> ForceTest:
    """Read one test file in whichever format it is in (dataset name, else CSV)."""
    path = Path(path)
    if DATASET_NAME.match(path.name) is not None:
        return load_dataset_file(path)
    return load_csv(
        path,
        current_a=current_a,
        require_current=require_current,
        velocity_window_s=velocity_window_s,
    )


def load_tests(
    paths: Sequence[str | Path],
    *,
    current_a: float | None = None,
    require_current: bool = True,
    velocity_window_s: float = VELOCITY_WINDOW_S,
) -> list[ForceTest]:
    """Read every test named by ``paths`` (files or directories).

    Parameters
    ----------
    paths
        Files and/or directories (see :func:`expand_paths`).
    current_a, require_current, velocity_window_s
        As for :func:`load_csv`.

    Returns
    -------
    list of ForceTest
        In the order given; names are unique (a repeated file name is keyed by its path).
    """
    tests = [
        load_test(
            p,
            current_a=current_a,
            require_current=require_current,
            velocity_window_s=velocity_window_s,
        )
        for p in expand_paths(paths)
    ]
    counts = Counter(test.name for test in tests)
    # A name is the key of every per-test result, so two "0A.csv" from two folders
    # are told apart by their paths.
    return [replace(t, name=t.path) if counts[t.name] > 1 else t for t in tests]
