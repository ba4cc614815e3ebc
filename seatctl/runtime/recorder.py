"""HDF5 recorder: one row per tick, written off the loop thread, readable after kill -9.

File layout (chosen so MATLAB's ``h5read`` and pandas need no glue):

- ``/data``: one resizable, chunked, 1-D dataset of a **compound** type, one row per
  tick: field ``tick`` (int64, the append count, so gaps from dropped blocks show) and
  one float64 field per channel, in the order given. MATLAB:
  ``d = h5read('run.h5', '/data'); plot(d.tick, d.acc_seat)`` (a struct of column
  vectors). Python: ``pandas.DataFrame(h5py.File('run.h5')['data'][()])`` gives one
  column per channel, or :func:`read_recording`.
- Root attributes: ``seatctl_version``, ``channels`` (names, in order), ``period_s``,
  ``block_ticks``, ``flush_interval_s``, ``created_utc``, the caller's ``attrs`` (for a
  config: ``config_json`` plus one flat attribute per dotted key, see
  :func:`config_attrs`), and, written by :meth:`Recorder.close`, ``ticks``,
  ``rows_written``, ``dropped_blocks``, ``complete`` (1), ``closed_utc``. Booleans are
  stored as 0/1 integers, which every HDF5 reader understands alike.

One compound dataset rather than a dataset per channel because the writer thread shares
the GIL with the loop: one resize and one write per block cost ~0.25 ms on the
development VM against ~1 ms for twenty per-channel datasets.

Crash safety: the file is in SWMR mode (``libver='latest'``), so it is consistent
after every flush; the writer flushes after each block, and a block spans half the flush
interval, so a kill -9 loses at most ``flush_interval_s / 2`` plus the writer's latency
(≤ 1 s). The flush hands data to the OS, not to the disk (no fsync): a kill loses
nothing more, a power cut may. A killed file still carries SWMR's "open for writing"
mark: open it with ``h5py.File(path, 'r', swmr=True)`` (what :func:`read_recording`
does) or clear the mark with ``h5clear -s path`` before MATLAB opens it.
"""

from __future__ import annotations

import collections
import json
import re
import threading
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import numpy.typing as npt

from seatctl import __version__
from seatctl.config import Config, flatten, to_dict
from seatctl.runtime.recording import DATASET, TICK_FIELD, Recording, read_recording

__all__ = [
    "Recorder",
    "RecorderStats",
    "Recording",
    "config_attrs",
    "read_recording",
]

_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")


def config_attrs(config: Config) -> dict[str, Any]:
    """Attributes describing a resolved config: ``config_json``, flat keys, ``period_s``.

    Parameters
    ----------
    config
        The resolved configuration of the run.

    Returns
    -------
    dict
        ``config_json`` (the whole config as JSON), one entry per dotted key
        (``plant.mass_kg`` ...), and ``period_s`` from ``runtime.period_s``.
    """
    out: dict[str, Any] = {"config_json": json.dumps(to_dict(config), sort_keys=True)}
    out.update(flatten(config))
    out["period_s"] = config.runtime.period_s
    return out


def _attr_value(value: Any) -> Any:
    # HDF5 has no portable boolean (h5py writes an enum that MATLAB shows oddly), and
    # nested values have no attribute type at all: 0/1 integers and JSON text instead.
    if isinstance(value, bool | np.bool_):
        return int(value)
    if value is None:
        return "null"
    if isinstance(value, Mapping | list | tuple):
        return json.dumps(value, default=str)
    return value


@dataclass(frozen=True, slots=True)
class RecorderStats:
    """What :meth:`Recorder.close` reports.

    Attributes
    ----------
    ticks
        Rows appended by the loop.
    rows_written
        Rows in the file.
    dropped_blocks
        Blocks discarded because the writer had fallen behind (or had failed).
    writer_error
        The writer's first error, empty when none.
    """

    ticks: int
    rows_written: int
    dropped_blocks: int
    writer_error: str


class Recorder:
    """Append one float64 row per tick to an HDF5 file from a background writer thread.

    The loop calls :meth:`append` with its preallocated row; the row is copied into the
    current block of a small preallocated pool, and full blocks are handed to the writer
    thread. If the writer falls behind and no free block is left, the filled block is
    dropped and counted instead of blocking the loop (a late command is worse than a
    hole in the recording; the ``tick`` field shows where the hole is).

    Parameters
    ----------
    path
        File to create (overwritten).
    channels
        Channel names, identifiers (MATLAB struct fields): letters, digits, underscore.
    attrs
        Extra root attributes, e.g. :func:`config_attrs`.
    flush_interval_s
        Longest time data may stay unflushed [s], at most 1 (``recorder.flush_interval_s``).
    block_ticks
        Rows per block; default: half the flush interval at ``period_s`` (250 at 1 kHz and
        0.5 s), or 100 without a period.
    period_s
        Tick period [s], stored as the ``period_s`` attribute (default: ``attrs``'s).
    buffers
        Blocks in the pool (≥ 2): how far the writer may fall behind before drops.
    drop_when_behind
        True (real-time pacing): a full pool drops the block rather than wait. False
        (virtual clock, offline runs faster than real time): :meth:`append` waits for
        the writer, because there is no deadline to miss and a hole would be a loss.
    log
        structlog logger for the writer's first error and the close summary.
    """

    def __init__(
        self,
        path: str | Path,
        channels: Sequence[str],
        attrs: Mapping[str, Any],
        flush_interval_s: float = 0.5,
        block_ticks: int | None = None,
        *,
        period_s: float | None = None,
        buffers: int = 4,
        drop_when_behind: bool = True,
        log: Any = None,
    ) -> None:
        names = list(channels)
        bad = [n for n in names if not _NAME.match(n) or n == TICK_FIELD]
        if bad or not names or len(set(names)) != len(names):
            raise ValueError(
                f"channel names must be unique identifiers other than '{TICK_FIELD}': "
                f"{bad or names}"
            )
        if not 0.0 < flush_interval_s <= 1.0:
            raise ValueError(f"flush_interval_s must be in (0, 1], got {flush_interval_s}")
        if buffers < 2:
            raise ValueError("need at least two buffers to double-buffer")
        if period_s is None and "period_s" in attrs:
            period_s = float(attrs["period_s"])
        if block_ticks is None:
            block_ticks = (
                100 if period_s is None else max(1, int(flush_interval_s / 2.0 / period_s))
            )
        if block_ticks < 1:
            raise ValueError("block_ticks must be >= 1")
        self.path = Path(path)
        self.channels: tuple[str, ...] = tuple(names)
        self.block_ticks = block_ticks
        self.flush_interval_s = flush_interval_s
        self._log = log
        self._width = len(names)
        self.dtype = np.dtype([(TICK_FIELD, "<i8")] + [(name, "<f8") for name in names])

        # Preallocated pool. Each block is viewed twice: as records for h5py, and as a
        # plain (rows, 1 + channels) float64 matrix so that append is one row copy.
        self._blocks = [np.zeros(block_ticks, dtype=self.dtype) for _ in range(buffers)]
        self._as_f8 = [
            b.view(np.float64).reshape(block_ticks, 1 + self._width) for b in self._blocks
        ]
        self._as_i8 = [b.view(np.int64).reshape(block_ticks, 1 + self._width) for b in self._blocks]
        self._current = 0
        self._rows: npt.NDArray[np.float64] = self._as_f8[0][:, 1:]
        self._ticks_col: npt.NDArray[np.int64] = self._as_i8[0][:, 0]
        self._fill = 0
        # Single producer (loop) / single consumer (writer) per deque; CPython's deque
        # append/popleft are atomic, so no lock is taken on the loop side.
        self._free: collections.deque[int] = collections.deque(range(1, buffers))
        self._full: collections.deque[tuple[int, int]] = collections.deque()
        self._wake = threading.Event()
        self._freed = threading.Event()
        self._drop_when_behind = drop_when_behind
        self._stop = False
        self._closed = False
        self.ticks = 0
        self.dropped_blocks = 0
        self.rows_written = 0
        self.writer_error = ""

        self._file = h5py.File(self.path, "w", libver="latest")
        try:
            self._dataset = self._file.create_dataset(
                DATASET,
                shape=(0,),
                maxshape=(None,),
                chunks=(block_ticks,),
                dtype=self.dtype,
                # A checksum per chunk: a damaged file is refused on reading, not used.
                fletcher32=True,
            )
            root = self._file.attrs
            root["seatctl_version"] = __version__
            root["channels"] = list(names)
            root["block_ticks"] = block_ticks
            root["flush_interval_s"] = flush_interval_s
            root["created_utc"] = datetime.now(UTC).isoformat()
            root["complete"] = 0
            for key, value in attrs.items():
                root[key] = _attr_value(value)
            if period_s is not None:
                root["period_s"] = float(period_s)
            # SWMR must be switched on after every object and attribute exists: from
            # here on the file only grows, and stays readable if we are killed.
            self._file.swmr_mode = True
        except BaseException:
            self._file.close()
            raise
        self._thread = threading.Thread(target=self._writer, name="seatctl-recorder", daemon=True)
        self._thread.start()

    def append(self, row: npt.NDArray[np.float64]) -> None:
        """Record one tick (hot path: one row copy, no allocation beyond numpy's view).

        Parameters
        ----------
        row
            float64 array with one value per channel, in channel order.
        """
        fill = self._fill
        self._rows[fill] = row
        self._ticks_col[fill] = self.ticks
        self.ticks += 1
        fill += 1
        if fill == self.block_ticks:
            self._hand_off(fill)
            fill = 0
        self._fill = fill

    def _hand_off(self, rows: int) -> None:
        if not self._free and not self._drop_when_behind:
            self._wait_for_free_block()
        if self._free:
            self._full.append((self._current, rows))
            self._select(self._free.popleft())
            self._wake.set()
        else:
            # Writer behind: overwrite this block rather than wait for it.
            self.dropped_blocks += 1

    def _wait_for_free_block(self) -> None:
        while not self._free and self._thread.is_alive():
            self._freed.clear()
            if self._free:  # freed between the check and the clear
                return
            self._wake.set()
            self._freed.wait(0.05)

    def _select(self, index: int) -> None:
        self._current = index
        self._rows = self._as_f8[index][:, 1:]
        self._ticks_col = self._as_i8[index][:, 0]

    def _writer(self) -> None:
        # Wakes on every handed-off block and at least every half flush interval.
        while True:
            self._wake.wait(self.flush_interval_s / 2.0)
            self._wake.clear()
            wrote = False
            while self._full:
                index, rows = self._full.popleft()
                if not self.writer_error:
                    try:
                        self._write(self._blocks[index][:rows])
                        wrote = True
                    except Exception as exc:  # disk full, I/O error: keep the loop alive
                        self._writer_failed(exc)
                if self.writer_error:
                    self.dropped_blocks += 1
                self._free.append(index)
                self._freed.set()
            if wrote:
                try:
                    self._file.flush()
                except Exception as exc:
                    self._writer_failed(exc)
            if self._stop and not self._full:
                return

    def _write(self, block: npt.NDArray[np.void]) -> None:
        start = self.rows_written
        end = start + len(block)
        self._dataset.resize((end,))
        self._dataset[start:end] = block
        self.rows_written = end

    def _writer_failed(self, exc: BaseException) -> None:
        if not self.writer_error:
            self.writer_error = f"{type(exc).__name__}: {exc}"
            if self._log is not None:
                self._log.error(
                    "recorder writer failed; further blocks dropped",
                    path=str(self.path),
                    error=self.writer_error,
                )

    def close(self) -> RecorderStats:
        """Write the partial block, stop the writer, stamp the final attributes, close.

        Returns
        -------
        RecorderStats
            Ticks appended, rows in the file, dropped blocks, writer error.
        """
        if self._closed:
            return self.stats()
        self._closed = True
        if self._fill:
            # Off the hot path now: waiting for the writer to free a block is allowed.
            self._wait_for_free_block()
            self._hand_off(self._fill)
            self._fill = 0
        self._stop = True
        self._wake.set()
        self._thread.join()
        self._file.close()
        # Final attributes cannot be written in SWMR mode; reopen normally. This also
        # clears the "open for writing" mark, so a complete file opens anywhere.
        with h5py.File(self.path, "r+", libver="latest") as f:
            f.attrs["ticks"] = self.ticks
            f.attrs["rows_written"] = self.rows_written
            f.attrs["dropped_blocks"] = self.dropped_blocks
            f.attrs["writer_error"] = self.writer_error
            f.attrs["closed_utc"] = datetime.now(UTC).isoformat()
            f.attrs["complete"] = 1
        stats = self.stats()
        if self._log is not None:
            self._log.info(
                "recording closed",
                path=str(self.path),
                ticks=stats.ticks,
                rows_written=stats.rows_written,
                dropped_blocks=stats.dropped_blocks,
            )
        return stats

    def stats(self) -> RecorderStats:
        """Counters so far."""
        return RecorderStats(self.ticks, self.rows_written, self.dropped_blocks, self.writer_error)

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
