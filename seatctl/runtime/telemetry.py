"""Live telemetry: every tick's row in a shared-memory ring that local subscribers map.

The loop's side is :meth:`Telemetry.append`: one copy of the tick's row (the recording's
columns plus the watchdog state) into a preallocated circular buffer in a memfd, then one
counter store. No system call, no lock, no thread in the daemon. A separate process
(:mod:`seatctl.runtime.telemetry_server`) holds the memfd and serves it on a Unix socket:
each subscriber receives a JSON header (columns, period, layout, the watchdog's reason
names) and the memfd itself (SCM_RIGHTS), maps it read-only and polls the counter. The
daemon never writes to a subscriber and never waits for one, so a slow, stalled or killed
subscriber (or server) cannot change a tick.

Ring layout: :class:`seatctl.runtime.recorder_ring.Ring` with one block of
``capacity`` rows; ``PUBLISHED`` is the number of rows written so far, and row ``n``
lives at index ``n % capacity``. A reader copies rows, then re-reads ``PUBLISHED``; rows
older than ``PUBLISHED - capacity`` at that moment may have been overwritten while it
copied and are discarded. ``FAILED`` is set to 1 when the daemon stops normally. The
ring's text area carries the backend's link counters as JSON, rewritten at each status
report (not per tick) under a sequence word that is odd while it is being written.
"""

from __future__ import annotations

import contextlib
import json
import os
import subprocess
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from seatctl.io.format import row_dtype
from seatctl.kernels.watchdog import REASON_NAMES, STATE_SIZE
from seatctl.runtime.child_process import start_helper
from seatctl.runtime.recorder_ring import (
    ERROR_BYTES,
    ERROR_TEXT_BYTES,
    FAILED,
    PUBLISHED,
    Ring,
)

__all__ = [
    "COUNTERS_BYTES",
    "COUNTERS_SEQ",
    "STOPPED",
    "WATCHDOG_COLUMNS",
    "Telemetry",
    "default_socket_path",
    "resolve_socket_path",
    "telemetry_dtype",
]

#: Header word set to 1 when the daemon stopped normally (kill -9 leaves it at 0).
STOPPED = FAILED
#: Header words of the counters' text: its length, and its sequence (odd while written).
COUNTERS_BYTES = ERROR_BYTES
COUNTERS_SEQ = 6
#: Names of the watchdog state vector's entries (``seatctl.kernels.watchdog`` layout).
WATCHDOG_COLUMNS: tuple[str, ...] = (
    "wd_sample_age",
    "wd_clean",
    "wd_overruns",
    "wd_latched",
    "wd_last_command",
    "wd_reset",
    "wd_active_reason",
    *(f"wd_trips_{name}" for name in REASON_NAMES),
)
assert len(WATCHDOG_COLUMNS) == STATE_SIZE
#: Rows kept: 65.5 s at 1 kHz, more than the scope's 30 s spectrum window.
DEFAULT_CAPACITY = 65536
SOCKET_NAME = "telemetry.sock"


def telemetry_dtype(channels: Sequence[str]) -> np.dtype[np.void]:
    """Row type of the ring: ``tick`` (int64) then one float64 per channel."""
    return row_dtype(channels)


def default_socket_path() -> Path:
    """Where the daemon serves telemetry when ``runtime.telemetry_socket`` is ``auto``.

    ``$RUNTIME_DIRECTORY`` (systemd's ``RuntimeDirectory=``), else ``/run/seatctl`` when
    it exists and is writable, else ``$XDG_RUNTIME_DIR``, else ``/tmp/seatctl-UID``.
    """
    runtime_dir = os.environ.get("RUNTIME_DIRECTORY", "").split(":")[0]
    if runtime_dir:
        return Path(runtime_dir) / SOCKET_NAME
    run = Path("/run/seatctl")
    if run.is_dir() and os.access(run, os.W_OK | os.X_OK):
        return run / SOCKET_NAME
    xdg = os.environ.get("XDG_RUNTIME_DIR", "")
    if xdg and Path(xdg).is_dir():
        return Path(xdg) / f"seatctl-{SOCKET_NAME}"
    return Path(f"/tmp/seatctl-{os.getuid()}") / SOCKET_NAME


def resolve_socket_path(setting: str) -> Path | None:
    """The socket of a ``runtime.telemetry_socket`` value; ``None`` when disabled."""
    if not setting:
        return None
    if setting == "auto":
        return default_socket_path()
    return Path(setting).expanduser()


class Telemetry:
    """The daemon's telemetry ring and its server process.

    Parameters
    ----------
    socket_path
        Unix socket the server process listens on.
    channels
        Columns of the rows :meth:`append` receives (``RECORD_CHANNELS``).
    header
        Extra header entries for subscribers (period, config figures, ...).
    capacity
        Rows in the circular buffer.
    """

    def __init__(
        self,
        socket_path: Path,
        channels: Sequence[str],
        header: Mapping[str, Any],
        capacity: int = DEFAULT_CAPACITY,
    ) -> None:
        self.channels = (*channels, *WATCHDOG_COLUMNS)
        self.capacity = capacity
        self.dtype = telemetry_dtype(self.channels)
        self._ring = Ring.create(1, capacity, self.dtype, name="telemetry")
        block = self._ring.blocks[0]
        width = 1 + len(self.channels)
        matrix_f8 = block.view(np.float64).reshape(capacity, width)
        matrix_i8 = block.view(np.int64).reshape(capacity, width)
        n_row = len(channels)
        self._row_part: npt.NDArray[np.float64] = matrix_f8[:, 1 : 1 + n_row]
        self._wd_part: npt.NDArray[np.float64] = matrix_f8[:, 1 + n_row :]
        self._ticks: npt.NDArray[np.int64] = matrix_i8[:, 0]
        self._header = self._ring.header
        self.rows = 0
        self.socket_path = socket_path
        spec = {
            "socket": str(socket_path),
            "header": {
                **header,
                "channels": list(self.channels),
                "capacity": capacity,
                "buffers": 1,
                "dtype": [[name, fmt] for name, (fmt, _) in _fields(self.dtype)],
                "reason_names": list(REASON_NAMES),
                "pid": os.getpid(),
            },
        }
        try:
            self._proc = _start_server(self._ring.fd)
            assert self._proc.stdin is not None
            self._proc.stdin.write((json.dumps(spec) + "\n").encode())
            self._proc.stdin.flush()
        except BaseException:
            self._ring.close()
            raise

    def append(self, row: npt.NDArray[np.float64], watchdog_state: npt.NDArray[np.float64]) -> None:
        """Publish one tick (hot path: two slice copies and a counter store).

        Parameters
        ----------
        row
            The tick's row, one value per ``RECORD_CHANNELS`` column.
        watchdog_state
            The watchdog's state vector after the tick.
        """
        n = self.rows
        i = n % self.capacity
        self._row_part[i] = row
        self._wd_part[i] = watchdog_state
        self._ticks[i] = n
        n += 1
        # The counter last: a reader trusts only rows below it.
        self._header[PUBLISHED] = n
        self.rows = n

    def publish_counters(self, counters: Mapping[str, int]) -> None:
        """Store the link counters for subscribers (at a status report, not per tick)."""
        header = self._header
        if not header.size:
            return
        data = json.dumps(dict(counters), separators=(",", ":")).encode()[:ERROR_TEXT_BYTES]
        seq = int(header[COUNTERS_SEQ])
        header[COUNTERS_SEQ] = seq + 1
        self._ring.error_text[: len(data)] = np.frombuffer(data, dtype=np.uint8)
        header[COUNTERS_BYTES] = len(data)
        header[COUNTERS_SEQ] = seq + 2

    def close(self) -> None:
        """Mark the run stopped, end the server process (it removes the socket)."""
        if not self._header.size:
            return
        self._header[STOPPED] = 1
        self._header = np.zeros(0, dtype=np.int64)
        if self._proc.stdin is not None:
            with contextlib.suppress(OSError):
                self._proc.stdin.close()
        try:
            self._proc.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait()
        self._row_part = self._wd_part = np.zeros((0, 0))
        self._ticks = np.zeros(0, dtype=np.int64)
        self._ring.close()


def _fields(dtype: np.dtype[np.void]) -> list[tuple[str, tuple[str, int]]]:
    assert dtype.fields is not None
    return [
        (name, (dtype.fields[name][0].str, dtype.fields[name][1])) for name in dtype.names or ()
    ]


def _start_server(fd: int) -> subprocess.Popen[bytes]:
    return start_helper("seatctl.runtime.telemetry_server", fd, read_stdout=False)
