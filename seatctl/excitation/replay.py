"""The drive-signal CSV format: replay of a user file (``file:PATH``) and writing one.

This is the one module of :mod:`seatctl.excitation` that touches files: the format is one
concept, so reading and writing it live together.

Format: comma separated, one header row naming the columns, then numbers. Required: ``t``
[s] and either ``z`` [m] or ``acc`` [m/s^2]. Optional with ``z``: ``zd`` [m/s], and
``zdd`` (or ``acc``) [m/s^2] — taken as given instead of derived. Other columns are
ignored; blank lines and lines starting with ``#`` are skipped. The files written by
:func:`write_drive_csv` (``t,z,zd,zdd``) read back unchanged.

Timing: the step must be uniform within 1 % and equal the control period within 1 %.
A file sampled exactly ``m`` times slower (``m`` an integer >= 2, within 1 %) is accepted
and linearly interpolated onto the control grid — after deriving velocity and
acceleration at the file's own rate, so interpolation does not turn a piecewise-linear
displacement into impulsive acceleration. Any other rate is refused: resampling by a
non-integer ratio would need an anti-aliasing choice the file's author should make.
Time is re-based so the first row is t = 0.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from seatctl.errors import InputFileError
from seatctl.excitation.signal import (
    BaseMotion,
    FloatArray,
    from_acceleration,
    from_displacement,
    sample_count,
)

#: Relative tolerance on step uniformity and on matching the control period.
STEP_TOLERANCE = 0.01

_KNOWN = ("t", "z", "zd", "zdd", "acc")


def read_drive_csv(path: str | Path) -> dict[str, FloatArray]:
    """Read and check a drive CSV; return its known columns as float arrays.

    Parameters
    ----------
    path
        The CSV file.

    Returns
    -------
    dict
        ``t`` and whichever of ``z``, ``zd``, ``zdd``, ``acc`` the file has, each a float64
        array; ``t`` is strictly increasing and finite.

    Raises
    ------
    InputFileError
        Naming the file and the problem: missing or unreadable file, no header, missing
        ``t``, neither ``z`` nor ``acc``, a non-numeric or non-finite cell (with its row
        and column), too few rows, non-increasing or non-uniform time.
    """
    where = str(path)
    p = Path(path)
    if not p.is_file():
        raise InputFileError(where, "no such file" if not p.exists() else "not a regular file")
    try:
        text = p.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputFileError(where, f"cannot read: {exc}") from exc
    lines = [
        (number, line)
        for number, line in enumerate(text.splitlines(), start=1)
        if line.strip() and not line.lstrip().startswith("#")
    ]
    if not lines:
        raise InputFileError(where, "empty file; expected a header row such as 't,z'")
    header_line, header_text = lines[0]
    header = [name.strip().lower() for name in next(csv.reader([header_text]))]
    duplicates = sorted({h for h in header if h in _KNOWN and header.count(h) > 1})
    if duplicates:
        raise InputFileError(where, f"duplicate column(s) {', '.join(duplicates)} in header")
    if "t" not in header:
        raise InputFileError(
            where, f"no 't' column in header (line {header_line}: {header_text.strip()!r})"
        )
    if "z" not in header and "acc" not in header and "zdd" not in header:
        raise InputFileError(where, "neither a 'z' [m] nor an 'acc' [m/s^2] column in header")
    if "zdd" in header and "acc" in header:
        raise InputFileError(where, "both 'zdd' and 'acc' columns; give one acceleration")
    if "zd" in header and "z" not in header:
        raise InputFileError(
            where, "a 'zd' column needs a 'z' column (acceleration-only files are integrated)"
        )
    index = {name: header.index(name) for name in _KNOWN if name in header}
    rows: list[list[float]] = []
    for number, line in lines[1:]:
        cells = next(csv.reader([line]))
        if len(cells) < len(header):
            raise InputFileError(
                where, f"line {number}: {len(cells)} cells, header has {len(header)}"
            )
        values = []
        for name, col in index.items():
            cell = cells[col].strip()
            try:
                value = float(cell)
            except ValueError:
                raise InputFileError(
                    where, f"line {number}, column '{name}': {cell!r} is not a number"
                ) from None
            if not math.isfinite(value):
                raise InputFileError(
                    where, f"line {number}, column '{name}': {cell!r} is not finite"
                )
            values.append(value)
        rows.append(values)
    if len(rows) < 3:
        raise InputFileError(where, f"{len(rows)} data row(s); need at least 3")
    data = np.array(rows, dtype=np.float64)
    columns = {name: data[:, i].copy() for i, name in enumerate(index)}
    _check_time(where, columns["t"])
    return columns


def _check_time(where: str, t: FloatArray) -> None:
    steps = np.diff(t)
    bad = np.flatnonzero(steps <= 0.0)
    if bad.size:
        k = int(bad[0])
        raise InputFileError(
            where,
            f"time is not strictly increasing (data rows {k + 1} and {k + 2}: "
            f"t = {t[k]:g} then {t[k + 1]:g})",
        )
    step = float(np.median(steps))
    worst = int(np.argmax(np.abs(steps - step)))
    if abs(steps[worst] - step) > STEP_TOLERANCE * step:
        raise InputFileError(
            where,
            f"time step is not uniform: {steps[worst]:g} s between data rows {worst + 1} and "
            f"{worst + 2}, typical {step:g} s (tolerance {STEP_TOLERANCE:.0%})",
        )


def replay(path: str | Path, period_s: float, duration_s: float | None = None) -> BaseMotion:
    """Base motion replayed from a drive CSV at the control period.

    Parameters
    ----------
    path
        The CSV file (format in the module docstring).
    period_s
        Control period T [s].
    duration_s
        Length to use [s]; ``None`` takes the whole file. Shorter than the file cuts it;
        longer is refused.

    Returns
    -------
    BaseMotion
        Named ``file:PATH``, on ``t = k * T`` from 0. From ``z``: ``zd`` and ``zdd`` by
        finite differences unless the file gives them. From ``acc`` alone: double
        integration with bias, trend and content below 0.5 Hz removed
        (:func:`~seatctl.excitation.signal.from_acceleration`), the acceleration then
        re-derived from that displacement so the three stay consistent.

    Raises
    ------
    InputFileError
        For every problem of :func:`read_drive_csv`, a sample rate that is neither the
        control rate nor an integer fraction of it, or a requested duration longer than
        the file.
    """
    where = str(path)
    columns = read_drive_csv(path)
    t = columns["t"]
    step = (t[-1] - t[0]) / (t.size - 1)
    ratio = step / period_s
    factor = round(ratio)
    if factor < 1 or abs(ratio - factor) > STEP_TOLERANCE * factor:
        raise InputFileError(
            where,
            f"sample rate {1.0 / step:g} Hz (step {step:g} s) does not match the control "
            f"rate {1.0 / period_s:g} Hz (period {period_s:g} s); give the control rate or "
            "an integer fraction of it",
        )
    file_duration = (t.size - 1) * factor * period_s
    if duration_s is None:
        steps = (t.size - 1) * factor
    else:
        steps = sample_count(duration_s, period_s)
        if steps > (t.size - 1) * factor:
            raise InputFileError(
                where,
                f"asked for {duration_s:g} s but the file holds only {file_duration:g} s",
            )
    name = f"file:{where}"
    # Derive at the file's own (uniform) step: the grid is k * (factor * T) from t = 0.
    coarse_period = factor * period_s
    acc_given = columns.get("zdd", columns.get("acc"))
    if "z" in columns:
        coarse = from_displacement(columns["z"], coarse_period, name, zd=columns.get("zd"))
        z, zd = coarse.z, coarse.zd
        zdd = coarse.zdd if acc_given is None else acc_given
    else:
        assert acc_given is not None  # read_drive_csv guarantees z or an acceleration
        coarse = from_acceleration(acc_given, coarse_period, name)
        z, zd, zdd = coarse.z, coarse.zd, coarse.zdd
    fine_t = np.arange(steps + 1, dtype=np.float64) * period_s
    if factor == 1:
        z, zd, zdd = z[: steps + 1], zd[: steps + 1], zdd[: steps + 1]
    else:
        coarse_t = np.arange(t.size, dtype=np.float64) * coarse_period
        z, zd, zdd = (np.interp(fine_t, coarse_t, x) for x in (z, zd, zdd))
    return BaseMotion(t=fine_t, z=z, zd=zd, zdd=zdd, name=name, period_s=period_s)


def write_drive_csv(motion: BaseMotion, path: str | Path) -> None:
    """Write a base motion as CSV with header ``t,z,zd,zdd`` (s, m, m/s, m/s^2).

    Numbers are written with 17 significant digits, so a replay reads back the same
    float64 values.

    Parameters
    ----------
    motion
        The motion to write.
    path
        Output file; its folder must exist.

    Raises
    ------
    InputFileError
        If the folder does not exist or the file cannot be written.
    """
    p = Path(path)
    folder = p.parent if str(p.parent) else Path(".")
    if not folder.is_dir():
        raise InputFileError(str(path), f"output folder '{folder}' does not exist")
    table = np.column_stack((motion.t, motion.z, motion.zd, motion.zdd))
    try:
        with p.open("w", encoding="utf-8", newline="") as handle:
            handle.write("t,z,zd,zdd\n")
            np.savetxt(handle, table, delimiter=",", fmt="%.17g")
    except OSError as exc:
        raise InputFileError(str(path), f"cannot write: {exc.strerror or exc}") from exc
