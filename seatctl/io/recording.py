"""Read a daemon recording (:mod:`seatctl.io.format`) back from disk: the one Recording.

Whatever the file, the answer is a :class:`Recording` or an
:class:`~seatctl.errors.InputFileError` naming the file and what is wrong, within a
fraction of a second: a truncated file (refused from its superblock before HDF5 reads
it, :mod:`seatctl.io.hdf5_open`), a corrupted one (the data chunks carry Fletcher-32
checksums, the metadata HDF5's own), a file with attributes of the wrong kind. The table
is read in slices, so Ctrl-C is served between them however large the file.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import numpy.typing as npt

from seatctl.errors import InputFileError
from seatctl.io.format import DATASET, TICK_FIELD
from seatctl.io.hdf5_open import is_checksum_error, open_for_reading
from seatctl.io.textfile import require_recording_path

__all__ = ["DATASET", "TICK_FIELD", "Recording", "read_recording"]

#: Rows per read: small enough that a signal is served within milliseconds.
READ_SLICE_ROWS = 65536
#: A file still marked open for writing may be closing right now (the recorder process
#: finishes its last blocks after a killed daemon): a failed read is tried this often,
#: this far apart, before the file is called corrupt.
LIVE_RETRIES = 4
LIVE_RETRY_S = 0.25
#: Channels that only ever hold 0 or 1: anything else there is damage, not data.
FLAG_CHANNELS = ("fresh", "latched")


@dataclass(frozen=True, slots=True)
class Recording:
    """A recording read back from disk.

    Attributes
    ----------
    channels
        Channel name → float64 array, one value per recorded tick.
    attrs
        Root attributes (strings decoded, numpy scalars as Python values).
    period_s
        Tick period [s].
    tick
        Tick index of each row (gaps where blocks were dropped).
    config
        The resolved config as nested dicts (empty when the file has none).
    checksummed
        True when the data chunks carry checksums (every recording of this version).
    """

    channels: dict[str, npt.NDArray[np.float64]]
    attrs: dict[str, Any]
    period_s: float
    tick: npt.NDArray[np.int64]
    config: dict[str, Any] = field(default_factory=dict)
    checksummed: bool = False

    @property
    def complete(self) -> bool:
        """True when the recorder closed the file (False after a crash or kill)."""
        return bool(self.attrs.get("complete", 0))

    @property
    def time_s(self) -> npt.NDArray[np.float64]:
        """Nominal time of each row [s] (``tick * period_s``)."""
        return self.tick.astype(np.float64) * self.period_s

    def __len__(self) -> int:
        return len(self.tick)


def _plain(value: Any) -> Any:
    if isinstance(value, bytes):
        return value.decode("utf-8", "replace")
    if isinstance(value, np.ndarray):
        return [_plain(v) for v in value.tolist()]
    if isinstance(value, np.generic):
        return value.item()
    return value


def read_recording(path: str | Path) -> Recording:
    """Read a recording written by the recorder, complete or cut short by a kill.

    Parameters
    ----------
    path
        The HDF5 file.

    Returns
    -------
    Recording

    Raises
    ------
    InputFileError
        When the file is missing, not HDF5, truncated, corrupt, or not a seatctl
        recording, or an attribute the rows need (``period_s``, ``config_json``) is
        unusable.
    """
    path = Path(path)
    require_recording_path(path, missing="no such recording file")
    for attempt in range(LIVE_RETRIES):
        f = open_for_reading(path)
        live = f.id.get_intent() & h5py.h5f.ACC_SWMR_READ
        try:
            with f:
                data, attrs, checksummed = _read_file(path, f)
            break
        except _DamagedError as exc:
            if not live or attempt == LIVE_RETRIES - 1:
                raise InputFileError(str(path), exc.problem) from exc.__cause__
            time.sleep(LIVE_RETRY_S)
    return _recording(path, data, attrs, checksummed)


class _DamagedError(Exception):
    def __init__(self, problem: str) -> None:
        super().__init__(problem)
        self.problem = problem


def _read_file(path: Path, f: h5py.File) -> tuple[npt.NDArray[np.void], dict[str, Any], bool]:
    try:
        dataset = f.get(DATASET)
    except (OSError, RuntimeError, KeyError) as exc:
        raise _DamagedError(_corrupt("the file's index", exc)) from exc
    if not isinstance(dataset, h5py.Dataset) or dataset.dtype.names is None:
        raise InputFileError(str(path), f"no '/{DATASET}' table; not a seatctl recording")
    if dataset.ndim != 1:
        raise InputFileError(str(path), f"'/{DATASET}' is not a one-dimensional table")
    try:
        complete = bool(f.attrs.get("complete", 0))
        rows = dataset.shape[0] if complete else _rows_on_disk(dataset)
    except (OSError, RuntimeError, KeyError, TypeError) as exc:
        raise _DamagedError(_corrupt(f"'/{DATASET}'", exc)) from exc
    data = np.empty(rows, dtype=dataset.dtype)
    try:
        for start in range(0, len(data), READ_SLICE_ROWS):
            stop = min(start + READ_SLICE_ROWS, len(data))
            dataset.read_direct(data, np.s_[start:stop], np.s_[start:stop])
    except (OSError, RuntimeError) as exc:
        # Fletcher-32 is the table's only filter: a filter failure is a checksum mismatch.
        checksum = dataset.fletcher32 and "filter returned failure" in str(exc)
        raise _DamagedError(_corrupt(f"'/{DATASET}'", exc, checksum)) from exc
    try:
        attrs = {key: _plain(value) for key, value in f.attrs.items()}
    except (OSError, RuntimeError, KeyError, TypeError) as exc:
        raise _DamagedError(_corrupt("the root attributes", exc)) from exc
    return data, attrs, dataset.fletcher32


def _rows_on_disk(dataset: h5py.Dataset) -> int:
    # A recording cut short by a failed write (a full disk) may have grown its table
    # before the chunk's data reached the disk: those rows were never written and read
    # back as zeros. Only a file not closed by the recorder can be in that state.
    rows = int(dataset.shape[0])
    chunk = dataset.chunks[0] if dataset.chunks else 0
    if not chunk or not rows:
        return rows
    allocated = int(dataset.id.get_num_chunks())
    covered = min(rows, allocated * chunk)
    if covered < rows and (
        allocated == 0
        or dataset.id.get_chunk_info_by_coord(((allocated - 1) * chunk,)).byte_offset is not None
    ):
        return covered
    return rows


def _corrupt(where: str, exc: BaseException, checksum: bool = False) -> str:
    lines = str(exc).strip().splitlines()
    reason = lines[0] if lines else type(exc).__name__
    if checksum or is_checksum_error(exc):
        return f"corrupt: {where} failed its checksum ({reason}); the data is not used"
    return f"corrupt or unreadable: {where} cannot be read ({reason})"


def _recording(
    path: Path, data: npt.NDArray[np.void], attrs: dict[str, Any], checksummed: bool
) -> Recording:
    names = [n for n in data.dtype.names or () if n != TICK_FIELD]
    channels: dict[str, npt.NDArray[np.float64]] = {}
    for n in names:
        try:
            channels[n] = np.ascontiguousarray(data[n], dtype=np.float64)
        except (TypeError, ValueError):
            raise InputFileError(
                str(path), f"channel '{n}' of '/{DATASET}' is not numeric ({data.dtype[n]})"
            ) from None
    if TICK_FIELD in (data.dtype.names or ()):
        tick = np.ascontiguousarray(data[TICK_FIELD], dtype=np.int64)
    else:
        tick = np.arange(len(data), dtype=np.int64)
    if "seatctl_version" in attrs:  # a table of some other tool may hold anything
        _check_plausible(path, tick, channels)
    config = _config(path, attrs)
    period = _period(path, attrs, config)
    return Recording(
        channels=channels,
        attrs=attrs,
        period_s=period,
        tick=tick,
        config=config,
        checksummed=bool(checksummed),
    )


def _check_plausible(
    path: Path, tick: npt.NDArray[np.int64], channels: dict[str, npt.NDArray[np.float64]]
) -> None:
    # Files without chunk checksums (older recordings) can still betray damage: the
    # tick count only ever grows, and flag channels hold 0 or 1.
    if tick.size and (tick[0] < 0 or np.any(np.diff(tick) <= 0)):
        bad = int(np.flatnonzero(np.diff(tick) <= 0)[0] + 1) if tick[0] >= 0 else 0
        raise InputFileError(
            str(path),
            f"corrupt: the '{TICK_FIELD}' column does not increase at row {bad} "
            f"(value {int(tick[bad])}); the data is not used",
        )
    for name in FLAG_CHANNELS:
        values = channels.get(name)
        if values is None:
            continue
        bad_rows = np.flatnonzero((values != 0.0) & (values != 1.0))
        if bad_rows.size:
            row = int(bad_rows[0])
            raise InputFileError(
                str(path),
                f"corrupt: channel '{name}' is {values[row]!r} at row {row} (only 0 or 1 "
                "are recorded); the data is not used",
            )


def _config(path: Path, attrs: dict[str, Any]) -> dict[str, Any]:
    text = attrs.get("config_json")
    if text is None:
        return {}
    if not isinstance(text, str):
        raise InputFileError(
            str(path), f"attribute 'config_json' is a {type(text).__name__}, not JSON text"
        )
    try:
        config = json.loads(text)
    except ValueError as exc:
        raise InputFileError(
            str(path), f"attribute 'config_json' is not valid JSON ({exc})"
        ) from None
    if not isinstance(config, dict):
        raise InputFileError(
            str(path), f"attribute 'config_json' holds a {type(config).__name__}, not an object"
        )
    return config


def _period(path: Path, attrs: dict[str, Any], config: dict[str, Any]) -> float:
    where = "attribute 'period_s'"
    period = attrs.get("period_s")
    if period is None:
        runtime = config.get("runtime")
        period = runtime.get("period_s") if isinstance(runtime, dict) else None
        where = "runtime.period_s of attribute 'config_json'"
    if period is None:
        raise InputFileError(str(path), "no period_s attribute; cannot time the rows")
    if isinstance(period, bool) or not isinstance(period, int | float):
        raise InputFileError(
            str(path), f"{where} is {period!r}, not a number of seconds (allowed: > 0, finite)"
        )
    if not (math.isfinite(period) and period > 0.0):
        raise InputFileError(
            str(path), f"{where} is {period!r} (allowed: a finite number of seconds > 0)"
        )
    return float(period)
