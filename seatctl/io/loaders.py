"""Load the seat's signals from a recording file, the reader chosen by the file's suffix.

:func:`load_recording` dispatches on the file suffix through :data:`LOADERS` (as
python-can keys its log readers); each loader returns :class:`SeatSignals` with uniformly
sampled, finite channels or refuses the file with an
:class:`~seatctl.errors.InputFileError` naming the file and the problem.

CSV layout: one header row of column names (blank lines and lines starting with ``#``
before or between rows are ignored), then one row per sample. Columns used:

- the seat acceleration, m/s²: ``--column NAME``, default ``acc_seat``; a file whose only
  acceleration column (name starting with ``acc``) is ``acc`` may use that instead;
- the base acceleration, m/s²: ``--base-column NAME``, default ``acc_base`` if present;
- ``rel_disp`` (m) and the commanded current ``i_cmd`` or ``current`` (A), if present;
- ``t`` (s), uniformly spaced; without it the rate must be given (``--fs``).

Other columns may hold anything; only the columns used must be numbers.

HDF5 (``.h5``, ``.hdf5``): a ``seatctl run --record`` file, its channels used by the same
names (see :func:`load_h5`).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from seatctl.errors import InputFileError
from seatctl.io.textfile import require_recording_path

DEFAULT_SEAT_COLUMN = "acc_seat"
FALLBACK_SEAT_COLUMN = "acc"
DEFAULT_BASE_COLUMN = "acc_base"
TIME_COLUMN = "t"
REL_DISP_COLUMN = "rel_disp"
#: Current columns in order of preference: the command is what ``i_mean`` reports.
CURRENT_COLUMNS = ("i_cmd", "current")

#: Largest step deviation from the mean step, as a fraction, still called uniform.
UNIFORM_TOLERANCE = 0.01


@dataclass(frozen=True, slots=True, eq=False)
class SeatSignals:
    """The seat's signals from one recording file, uniformly sampled and finite (what
    ``seatctl metrics`` computes from; the daemon's own file as written is
    :class:`seatctl.io.recording.Recording`).

    Attributes
    ----------
    path
        The file, as given.
    fs_hz
        Sample rate in Hz.
    t0_s
        Time of the first sample in s (0 when the file has no time column).
    acc_seat, seat_column
        Seat acceleration in m/s² and the column it came from.
    acc_base, base_column
        Base acceleration in m/s² and its column, or None.
    rel_disp
        Relative displacement in m, or None.
    current, current_column
        Commanded current in A and its column, or None.
    columns
        Every column the file has.
    """

    path: str
    fs_hz: float
    t0_s: float
    acc_seat: NDArray[np.float64]
    seat_column: str
    acc_base: NDArray[np.float64] | None
    base_column: str | None
    rel_disp: NDArray[np.float64] | None
    current: NDArray[np.float64] | None
    current_column: str | None
    columns: tuple[str, ...]

    @property
    def duration_s(self) -> float:
        """Length of the record in s (samples / rate)."""
        return self.acc_seat.size / self.fs_hz


#: Loader signature: (path, seat column, base column, sample rate) -> SeatSignals.
Loader = Callable[[Path, str | None, str | None, float | None], SeatSignals]


def load_recording(
    path: str | Path,
    column: str | None = None,
    base_column: str | None = None,
    fs: float | None = None,
) -> SeatSignals:
    """Load a recording, choosing the reader by the file's suffix.

    Parameters
    ----------
    path
        File to read; its suffix must be one of :data:`LOADERS`.
    column
        Seat acceleration column (default ``acc_seat``, see the module docstring).
    base_column
        Base acceleration column (default ``acc_base`` when the file has it).
    fs
        Sample rate in Hz, required when the file carries no time; checked against the
        time column when both are present.

    Returns
    -------
    SeatSignals

    Raises
    ------
    InputFileError
        When the file is missing, of an unsupported type, or unusable.
    """
    require_recording_path(path)
    p = Path(path)
    loader = LOADERS.get(p.suffix.lower())
    if loader is None:
        supported = ", ".join(sorted(LOADERS))
        raise InputFileError(
            str(path), f"unsupported file type '{p.suffix or '(none)'}' (supported: {supported})"
        )
    return loader(p, column, base_column, fs)


def _read_rows(path: Path) -> tuple[list[str], list[tuple[int, list[str]]]]:
    try:
        with path.open(newline="", encoding="utf-8-sig") as handle:
            reader = csv.reader(handle)
            header: list[str] | None = None
            rows: list[tuple[int, list[str]]] = []
            for fields in reader:
                if not fields or not "".join(fields).strip() or fields[0].lstrip()[:1] == "#":
                    continue
                if header is None:
                    header = [name.strip() for name in fields]
                else:
                    rows.append((reader.line_num, fields))
    except OSError as exc:
        raise InputFileError(str(path), f"cannot read: {exc.strerror or exc}") from exc
    except (UnicodeDecodeError, csv.Error) as exc:
        raise InputFileError(str(path), f"not a readable CSV text file ({exc})") from exc
    if header is None:
        raise InputFileError(str(path), "empty file: expected a header row of column names")
    return header, rows


def _check_header(path: Path, header: list[str]) -> None:
    if any(not name for name in header):
        raise InputFileError(str(path), f"header row has an empty column name: {header}")
    seen: set[str] = set()
    for name in header:
        if name in seen:
            raise InputFileError(str(path), f"column '{name}' appears twice in the header")
        seen.add(name)


def _column(
    path: Path, header: list[str], rows: list[tuple[int, list[str]]], name: str
) -> NDArray[np.float64]:
    index = header.index(name)
    values = np.empty(len(rows))
    for i, (line, fields) in enumerate(rows):
        text = fields[index].strip()
        try:
            value = float(text)
        except ValueError:
            shown = repr(text) if text else "an empty field"
            raise InputFileError(
                str(path), f"column '{name}', line {line}: {shown} is not a number"
            ) from None
        if not math.isfinite(value):
            raise InputFileError(
                str(path),
                f"column '{name}', line {line}: {text} (metrics need finite samples)",
            )
        values[i] = value
    return values


def _missing(path: Path, name: str, header: list[str], option: str) -> InputFileError:
    return InputFileError(
        str(path), f"no column '{name}' ({option}); the file has: {', '.join(header)}"
    )


def _seat_column(path: Path, header: list[str], column: str | None) -> str:
    if column is not None:
        if column not in header:
            raise _missing(path, column, header, "--column")
        return column
    if DEFAULT_SEAT_COLUMN in header:
        return DEFAULT_SEAT_COLUMN
    accelerations = [name for name in header if name.startswith("acc")]
    if accelerations == [FALLBACK_SEAT_COLUMN]:
        return FALLBACK_SEAT_COLUMN
    raise _missing(path, DEFAULT_SEAT_COLUMN, header, "the default; choose one with --column")


def _sample_rate(
    path: Path, header: list[str], rows: list[tuple[int, list[str]]], fs: float | None
) -> tuple[float, float]:
    if fs is not None and not (math.isfinite(fs) and fs > 0.0):
        raise InputFileError(str(path), f"sample rate --fs must be positive, got {fs}")
    if TIME_COLUMN not in header:
        if fs is None:
            raise InputFileError(
                str(path),
                f"no '{TIME_COLUMN}' column and no --fs given: the sample rate is unknown "
                f"(the file has: {', '.join(header)})",
            )
        return fs, 0.0
    t = _column(path, header, rows, TIME_COLUMN)
    if t.size < 2:
        raise InputFileError(str(path), "needs at least two samples to know the sample rate")
    dt = np.diff(t)
    bad = np.flatnonzero(dt <= 0.0)
    if bad.size:
        k = int(bad[0])
        raise InputFileError(
            str(path),
            f"time '{TIME_COLUMN}' is not increasing at line {rows[k + 1][0]} "
            f"({t[k]:.9g} s, then {t[k + 1]:.9g} s)",
        )
    step = (t[-1] - t[0]) / (t.size - 1)
    worst = int(np.argmax(np.abs(dt - step)))
    if abs(dt[worst] - step) > UNIFORM_TOLERANCE * step:
        raise InputFileError(
            str(path),
            f"time '{TIME_COLUMN}' is not uniformly sampled: step {dt[worst]:.6g} s at line "
            f"{rows[worst + 1][0]} against a mean of {step:.6g} s (resample it first)",
        )
    fs_t = 1.0 / step
    if fs is not None and abs(fs - fs_t) > UNIFORM_TOLERANCE * fs_t:
        raise InputFileError(
            str(path), f"--fs {fs:g} Hz contradicts the time column ({fs_t:.6g} Hz)"
        )
    return (fs if fs is not None else fs_t), float(t[0])


def load_csv(
    path: Path, column: str | None, base_column: str | None, fs: float | None
) -> SeatSignals:
    """Read a CSV recording (layout in the module docstring).

    Parameters and errors as in :func:`load_recording`.
    """
    header, rows = _read_rows(path)
    _check_header(path, header)
    if not rows:
        raise InputFileError(str(path), "has a header but no data rows")
    for line, fields in rows:
        if len(fields) != len(header):
            raise InputFileError(
                str(path), f"line {line} has {len(fields)} fields, the header {len(header)}"
            )
    seat_name = _seat_column(path, header, column)
    if base_column is not None and base_column not in header:
        raise _missing(path, base_column, header, "--base-column")
    if base_column is None and DEFAULT_BASE_COLUMN in header and seat_name != DEFAULT_BASE_COLUMN:
        base_column = DEFAULT_BASE_COLUMN
    fs_hz, t0_s = _sample_rate(path, header, rows, fs)
    current_name = next((name for name in CURRENT_COLUMNS if name in header), None)
    return SeatSignals(
        path=str(path),
        fs_hz=fs_hz,
        t0_s=t0_s,
        acc_seat=_column(path, header, rows, seat_name),
        seat_column=seat_name,
        acc_base=_column(path, header, rows, base_column) if base_column else None,
        base_column=base_column,
        rel_disp=(
            _column(path, header, rows, REL_DISP_COLUMN) if REL_DISP_COLUMN in header else None
        ),
        current=_column(path, header, rows, current_name) if current_name else None,
        current_column=current_name,
        columns=tuple(header),
    )


#: The daemon-recording channel that says a tick had a new sample (1) or not (0, channels NaN).
FRESH_CHANNEL = "fresh"


def load_h5(
    path: Path, column: str | None, base_column: str | None, fs: float | None
) -> SeatSignals:
    """Read a daemon recording (HDF5, :mod:`seatctl.io.format`).

    The rate is the recording's ``period_s``. Only ticks that received a fresh sample are
    used (``fresh`` = 1; the others carry NaN channels), exactly the samples the daemon
    computes its own end-of-run metrics from; ticks lost to dropped blocks or to a kill
    are simply absent. Parameters and errors as in :func:`load_recording`.
    """
    from seatctl.io.recording import read_recording

    rec = read_recording(path)
    names = tuple(rec.channels)
    seat_name = _seat_column(path, list(names), column)
    if base_column is not None and base_column not in names:
        raise _missing(path, base_column, list(names), "--base-column")
    if base_column is None and DEFAULT_BASE_COLUMN in names and seat_name != DEFAULT_BASE_COLUMN:
        base_column = DEFAULT_BASE_COLUMN
    fs_rec = 1.0 / rec.period_s
    if fs is not None and abs(fs - fs_rec) > UNIFORM_TOLERANCE * fs_rec:
        raise InputFileError(
            str(path), f"--fs {fs:g} Hz contradicts the recording's period ({fs_rec:.6g} Hz)"
        )
    keep = np.ones(len(rec), dtype=bool)
    if FRESH_CHANNEL in rec.channels:
        keep = rec.channels[FRESH_CHANNEL] == 1.0
    if not keep.any():
        raise InputFileError(str(path), "no tick of the recording received a sensor sample")

    def channel(name: str) -> NDArray[np.float64]:
        values = rec.channels[name][keep]
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            raise InputFileError(
                str(path),
                f"channel '{name}' is {values[bad[0]]} at row {int(np.flatnonzero(keep)[bad[0]])}"
                " (metrics need finite samples)",
            )
        return np.ascontiguousarray(values)

    current_name = next((name for name in CURRENT_COLUMNS if name in names), None)
    return SeatSignals(
        path=str(path),
        fs_hz=fs if fs is not None else fs_rec,
        t0_s=float(rec.time_s[keep][0]),
        acc_seat=channel(seat_name),
        seat_column=seat_name,
        acc_base=channel(base_column) if base_column else None,
        base_column=base_column,
        rel_disp=channel(REL_DISP_COLUMN) if REL_DISP_COLUMN in names else None,
        current=channel(current_name) if current_name else None,
        current_column=current_name,
        columns=names,
    )


#: File suffix -> loader, each a function with the :data:`Loader` signature.
LOADERS: dict[str, Loader] = {".csv": load_csv, ".h5": load_h5, ".hdf5": load_h5}
