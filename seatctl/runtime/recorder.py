"""HDF5 recorder: one row per tick, written by a separate process, readable after kill -9.

The file it writes is laid out as :mod:`seatctl.io.format` describes.

Who does what: the loop copies each row into a block of a preallocated ring in shared
memory (:mod:`seatctl.runtime.recorder_ring`) and hands full blocks over by bumping a
counter, without a lock, a system call or another thread in its process; a recorder
process (:mod:`seatctl.runtime.recorder_writer`) drains the ring into the file. When h5py
ran in a writer thread of the daemon, it took the GIL for each block and the tick after
every hand-off woke late (issue 12, item 10; ``seatctl report`` shows the hand-off
aligned timing of any recording).

Crash safety: the file is in SWMR mode (``libver='latest'``), so it is consistent
after every flush; the writer flushes after each block, and a block spans half the flush
interval, so a kill -9 of the daemon loses at most ``flush_interval_s / 2`` plus the
writer's polling delay (< 1 s). The recorder process sees the daemon die (end of file on
its pipe), writes what was handed off and closes the file, not marked complete. The
flush hands data to the OS, not to the disk (no fsync): a kill loses nothing more, a
power cut may. A file whose recorder process was killed too still carries SWMR's "open
for writing" mark: :func:`read_recording` opens it; ``h5clear -s path`` clears the mark
before MATLAB opens it.

A write error (disk full, I/O error) is logged by the recorder process at once; the loop
goes on (a recording is never worth a late command), :meth:`Recorder.close` returns the
error in its :class:`RecorderStats`, and ``seatctl run`` exits 1 with the summary.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import select
import subprocess
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from hal.resource import Resource
from seatctl import __version__
from seatctl.config import Config, flatten, to_dict
from seatctl.errors import InputFileError
from seatctl.io.format import TICK_FIELD, attr_value, row_dtype
from seatctl.io.record_target import check_record_target
from seatctl.runtime.child_process import start_helper
from seatctl.runtime.recorder_ring import (
    CONSUMED,
    PUBLISHED,
    ROWS_WRITTEN,
    WRITER_DROPPED,
    Ring,
)

__all__ = [
    "Recorder",
    "RecorderStats",
    "config_attrs",
]

_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")
#: How long the recorder process may take to start and create the file [s].
START_TIMEOUT_S = 60.0
#: How long close() waits for the last blocks and the final attributes [s].
CLOSE_TIMEOUT_S = 60.0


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


@dataclass(frozen=True, slots=True)
class RecorderStats:
    """What :meth:`Recorder.close` reports.

    Attributes
    ----------
    ticks
        Rows appended by the loop.
    rows_written
        Rows in the file (flushed).
    dropped_blocks
        Blocks discarded because the writer had fallen behind (or had failed).
    writer_error
        The writer's first error, empty when none: the recording failed.
    """

    ticks: int
    rows_written: int
    dropped_blocks: int
    writer_error: str

    @property
    def failed(self) -> bool:
        """True when the recording is not what the loop appended (a write error)."""
        return bool(self.writer_error)


class Recorder(Resource):
    """Append one float64 row per tick to an HDF5 file written by a recorder process.

    The loop calls :meth:`append` with its preallocated row; the row is copied into the
    current block of a ring in shared memory, and a full block is handed off by bumping
    a counter the recorder process polls. If the writer falls behind and no free block
    is left, the filled block is dropped and counted instead of blocking the loop (a
    late command is worse than a hole in the recording; the ``tick`` field shows where
    the hole is).

    Parameters
    ----------
    path
        File to create (overwritten); checked with :func:`check_record_target`.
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
        Blocks in the ring (≥ 2): how far the writer may fall behind before drops.
    drop_when_behind
        True (real-time pacing): a full ring drops the block rather than wait. False
        (virtual clock, offline runs faster than real time): :meth:`append` waits for
        the writer, because there is no deadline to miss and a hole would be a loss.
    log
        structlog logger for the close summary (the recorder process logs a write error
        itself, when it happens).
    write_delay_s
        Fault drill for tests: the recorder process sleeps this long before each block.
    avoid_cpu
        The loop's CPU (``runtime.cpu``): the recorder process runs on the others, when
        there are others; -1 leaves it anywhere.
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
        write_delay_s: float = 0.0,
        avoid_cpu: int = -1,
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
        existed = Path(path).exists()
        self.path = check_record_target(path)
        self.channels: tuple[str, ...] = tuple(names)
        self.block_ticks = block_ticks
        self.flush_interval_s = flush_interval_s
        self._log = log
        self._width = len(names)
        self._buffers = buffers
        self._drop_when_behind = drop_when_behind
        self.dtype = row_dtype(names)
        self._ring = Ring.create(buffers, block_ticks, self.dtype)
        # Each block is viewed twice: as records for the file, and as a plain
        # (rows, 1 + channels) float64 matrix so that append is one row copy.
        self._as_f8 = [
            b.view(np.float64).reshape(block_ticks, 1 + self._width) for b in self._ring.blocks
        ]
        self._as_i8 = [
            b.view(np.int64).reshape(block_ticks, 1 + self._width) for b in self._ring.blocks
        ]
        self._header = self._ring.header
        self._published = 0
        self._rows: npt.NDArray[np.float64] = self._as_f8[0][:, 1:]
        self._ticks_col: npt.NDArray[np.int64] = self._as_i8[0][:, 0]
        self._fill = 0
        self._closed = False
        self._ready = False
        self._loop_dropped = 0
        self._final: dict[str, Any] | None = None
        self._snapshot: RecorderStats | None = None
        self._error = ""
        self.ticks = 0

        root: dict[str, Any] = {
            "seatctl_version": __version__,
            "channels": list(names),
            "block_ticks": block_ticks,
            "flush_interval_s": flush_interval_s,
            "created_utc": datetime.now(UTC).isoformat(),
            "complete": 0,
        }
        root.update({key: attr_value(value) for key, value in attrs.items()})
        if period_s is not None:
            root["period_s"] = float(period_s)
        spec = {
            "path": str(self.path),
            "channels": names,
            "block_ticks": block_ticks,
            "buffers": buffers,
            "attrs": root,
            # Polled, not woken: a wake-up of the writer right after each hand-off would
            # put its work at the same place of every block, where the loop sees it.
            "poll_s": min(0.05, flush_interval_s / 10.0),
            "write_delay_s": float(write_delay_s),
            "avoid_cpu": int(avoid_cpu),
        }
        try:
            self._proc = _start_writer(self._ring.fd)
            assert self._proc.stdin is not None and self._proc.stdout is not None
            self._control = self._proc.stdin.fileno()
            self._replies = self._proc.stdout.fileno()
            self._reply_buffer = b""
            os.write(self._control, (json.dumps(spec) + "\n").encode())
            # Nudges from append() must never block the loop.
            os.set_blocking(self._control, False)
        except BaseException:
            self._ring.close()
            if not existed:
                with contextlib.suppress(OSError):
                    self.path.unlink()
            raise
        self._created_file = not existed

    # -- the loop's side ---------------------------------------------------------------
    def append(self, row: npt.NDArray[np.float64]) -> None:
        """Record one tick (hot path: one row copy into shared memory, no system call).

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

    def _has_free_slot(self) -> bool:
        # After publishing, the loop needs one more slot to fill: published + 1 blocks
        # in flight plus the one being filled must fit in the ring.
        return self._published + 2 - int(self._header[CONSUMED]) <= self._buffers

    def _hand_off(self, rows: int) -> None:
        if not self._has_free_slot() and not self._drop_when_behind:
            self._wait_for_free_slot()
        if self._has_free_slot():
            self._publish(rows)
        else:
            # Writer behind: overwrite this block rather than wait for it.
            self._loop_dropped += 1

    def _publish(self, rows: int) -> None:
        published = self._published
        self._ring.slot_rows[published % self._buffers] = rows
        # The counter last: the writer reads a block only once the counter passed it.
        self._header[PUBLISHED] = published + 1
        self._published = published + 1
        self._select(self._published % self._buffers)
        if not self._drop_when_behind:
            self._nudge()

    def _nudge(self) -> None:
        with contextlib.suppress(BlockingIOError, BrokenPipeError, OSError):
            os.write(self._control, b"\n")

    def _wait_for_free_slot(self) -> None:
        # Only without a deadline (virtual clock, close): poll until the writer frees a
        # slot, unless it has died.
        while not self._has_free_slot() and self._proc.poll() is None:
            self._nudge()
            time.sleep(0.0005)

    def _select(self, index: int) -> None:
        self._rows = self._as_f8[index][:, 1:]
        self._ticks_col = self._as_i8[index][:, 0]

    # -- the recorder process ------------------------------------------------------------
    def _message(self, timeout_s: float) -> dict[str, Any] | None:
        deadline = time.monotonic() + timeout_s
        while b"\n" not in self._reply_buffer:
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            ready, _, _ = select.select([self._replies], [], [], left)
            if not ready:
                return None
            chunk = os.read(self._replies, 65536)
            if not chunk:
                return None  # the process ended
            self._reply_buffer += chunk
        line, self._reply_buffer = self._reply_buffer.split(b"\n", 1)
        try:
            message: dict[str, Any] = json.loads(line)
        except ValueError:
            return {"event": "garbled", "error": line.decode("utf-8", "replace")}
        return message

    def _process_ended(self) -> str:
        code = self._proc.poll()
        if code is None:
            return "still running"
        if code < 0:
            return f"killed by signal {code * -1}"
        return f"exit code {code}"

    def wait_ready(self, timeout_s: float = START_TIMEOUT_S) -> None:
        """Wait until the recorder process has created the file (before energising).

        Raises
        ------
        InputFileError
            The file could not be created, or the recorder process did not start.
        """
        if self._ready:
            return
        message = self._message(timeout_s)
        if message is not None and message.get("event") == "ready":
            self._ready = True
            return
        if message is None:
            problem = f"the recorder process did not start ({self._process_ended()})"
        else:
            problem = f"cannot create the recording: {message.get('error', message)}"
        self._abandon()
        raise InputFileError(str(self.path), f"--record: {problem}")

    def _abandon(self) -> None:
        self._closed = True
        self._error = "recording never started"
        with contextlib.suppress(OSError):
            self._proc.kill()
        self._proc.wait()
        self._snapshot = RecorderStats(self.ticks, 0, 0, self._error)
        self._release()
        if self._created_file:
            with contextlib.suppress(OSError):
                if self.path.stat().st_size == 0:
                    self.path.unlink()

    def _close_pipes(self) -> None:
        for stream in (self._proc.stdin, self._proc.stdout):
            if stream is not None:
                with contextlib.suppress(OSError):
                    stream.close()

    def close(self) -> RecorderStats:
        """Write the partial block, let the recorder process finish the file, collect.

        Never raises for a failed recording: the error is in the returned stats (and
        was logged when it happened).

        Returns
        -------
        RecorderStats
            Ticks appended, rows in the file, dropped blocks, writer error.
        """
        if self._closed:
            return self.stats()
        self._closed = True
        if self._fill:
            # The block being filled is the loop's own slot: publishing it is always
            # allowed, and nothing is filled after it.
            self._publish(self._fill)
            self._fill = 0
        final: dict[str, Any] | None = None
        if not self._ready:
            started = self._message(START_TIMEOUT_S)
            if started is not None and started.get("event") == "ready":
                self._ready = True
            else:
                self._error = (
                    f"cannot create the recording: {started.get('error')}"
                    if started is not None
                    else f"the recorder process did not start ({self._process_ended()})"
                )
        if self._ready:
            try:
                os.set_blocking(self._control, True)
                closing = {"event": "close", "ticks": self.ticks}
                closing["dropped_blocks"] = self._loop_dropped
                os.write(self._control, (json.dumps(closing) + "\n").encode())
            except OSError:
                pass  # the process is gone; reading its reply says how
            final = self._message(CLOSE_TIMEOUT_S)
            if final is None or final.get("event") != "closed":
                self._error = (
                    "the recorder process ended without closing the recording "
                    f"({self._process_ended()}); rows after the last flush are lost"
                )
                final = None
        if final is None and self._proc.poll() is None:
            with contextlib.suppress(OSError):
                self._proc.kill()
        try:
            self._proc.wait(timeout=CLOSE_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait()
        self._final = final
        stats = self._snapshot = self._live_stats()
        self._release()
        self._log_close(stats)
        return stats

    def _release(self) -> None:
        # Views into the shared memory go first, or the mapping cannot be closed.
        self._as_f8, self._as_i8 = [], []
        self._rows = np.zeros((0, self._width))
        self._ticks_col = np.zeros(0, dtype=np.int64)
        self._header = np.zeros(0, dtype=np.int64)
        self._close_pipes()
        self._ring.close()

    def _log_close(self, stats: RecorderStats) -> None:
        if self._log is None:
            return
        if stats.failed:
            self._log.error(
                "recording failed",
                path=str(self.path),
                error=stats.writer_error,
                ticks=stats.ticks,
                rows_written=stats.rows_written,
                rows_lost=stats.ticks - stats.rows_written,
            )
        else:
            self._log.info(
                "recording closed",
                path=str(self.path),
                ticks=stats.ticks,
                rows_written=stats.rows_written,
                dropped_blocks=stats.dropped_blocks,
            )

    def _live_stats(self) -> RecorderStats:
        final = self._final
        if final is not None:
            rows = int(final["rows_written"])
            writer_dropped = int(final["writer_dropped"])
            error = str(final.get("error") or self._error)
        else:
            header = self._header
            rows = int(header[ROWS_WRITTEN]) if header.size else 0
            writer_dropped = int(header[WRITER_DROPPED]) if header.size else 0
            error = self._error or (self._ring.error() if header.size else "")
        return RecorderStats(self.ticks, rows, self._loop_dropped + writer_dropped, error)

    def stats(self) -> RecorderStats:
        """Counters so far (final once closed)."""
        return self._snapshot if self._snapshot is not None else self._live_stats()

    @property
    def rows_written(self) -> int:
        """Rows flushed to the file so far."""
        return self.stats().rows_written

    @property
    def dropped_blocks(self) -> int:
        """Blocks lost so far: the loop's (writer behind) plus the writer's (failed)."""
        return self.stats().dropped_blocks

    @property
    def writer_error(self) -> str:
        """The first error of the recording, empty while none."""
        return self.stats().writer_error


def _start_writer(fd: int) -> subprocess.Popen[bytes]:
    return start_helper("seatctl.runtime.recorder_writer", fd, read_stdout=True)
