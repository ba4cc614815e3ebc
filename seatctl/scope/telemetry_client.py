"""Subscriber to the daemon's telemetry: maps its ring read-only and polls for new rows.

See :mod:`seatctl.runtime.telemetry` for the protocol. Nothing here writes to the
daemon: the one socket carries the header and the memfd towards us, the mapping is
read-only.
"""

from __future__ import annotations

import contextlib
import json
import socket
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from seatctl.runtime.recorder_ring import PUBLISHED, Ring
from seatctl.runtime.telemetry import COUNTERS_BYTES, COUNTERS_SEQ, STOPPED


@dataclass(eq=False)
class Subscription:
    """One connection to a running daemon.

    Attributes
    ----------
    header
        The daemon's JSON header (channels, period, limits, reason names, pid).
    lost_rows
        Rows that were overwritten before this subscriber read them.
    """

    sock: socket.socket
    ring: Ring
    header: dict[str, Any]
    capacity: int
    next_row: int = 0
    lost_rows: int = 0
    _closed: bool = field(default=False)

    @property
    def published(self) -> int:
        """Rows the daemon has written so far."""
        return int(self.ring.header[PUBLISHED])

    @property
    def stopped(self) -> bool:
        """The daemon stopped normally."""
        return bool(self.ring.header[STOPPED])

    def counters(self) -> dict[str, int]:
        """The daemon's link counters at its last status report (empty before one)."""
        header = self.ring.header
        for _ in range(3):
            seq = int(header[COUNTERS_SEQ])
            if seq % 2:
                continue  # being written just now
            n = int(header[COUNTERS_BYTES])
            data = bytes(self.ring.error_text[:n])
            if int(header[COUNTERS_SEQ]) == seq:
                try:
                    value = json.loads(data) if n else {}
                except ValueError:
                    return {}
                return {str(k): int(v) for k, v in value.items()}
        return {}

    def is_alive(self) -> bool:
        """False once the daemon's server closed the connection (daemon gone)."""
        if self._closed:
            return False
        try:
            data = self.sock.recv(1, socket.MSG_PEEK | socket.MSG_DONTWAIT)
        except BlockingIOError:
            return True
        except OSError:
            return False
        return bool(data)

    def poll(self, start_at_oldest: bool = True) -> npt.NDArray[np.void]:
        """New rows since the last poll, oldest first (a structured array copy).

        Parameters
        ----------
        start_at_oldest
            On the first poll, begin at the oldest row still in the ring (else: now).
        """
        block = self.ring.blocks[0]
        end = self.published
        start = self.next_row
        oldest = max(0, end - self.capacity)
        if start < oldest:
            if start or not start_at_oldest:
                self.lost_rows += oldest - start
            start = oldest
        if end <= start:
            return block[:0].copy()
        index = np.arange(start, end) % self.capacity
        rows = block[index]  # fancy indexing copies
        # Rows the daemon may have overwritten while we copied are not trusted.
        safe_from = self.published - self.capacity
        if safe_from > start:
            keep = np.arange(start, end) >= safe_from
            self.lost_rows += int(np.count_nonzero(~keep))
            rows = rows[keep]
        self.next_row = end
        return rows

    def close(self) -> None:
        """Unmap and disconnect."""
        if self._closed:
            return
        self._closed = True
        with contextlib.suppress(OSError):
            self.sock.close()
        self.ring.close()


def subscribe(path: Path, timeout_s: float = 2.0) -> Subscription | None:
    """Connect to the daemon serving ``path``; ``None`` when none is running there."""
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    sock.settimeout(timeout_s)
    try:
        sock.connect(str(path))
        message, fds, _, _ = socket.recv_fds(sock, 1 << 20, 4)
    except OSError:
        sock.close()
        return None
    if not fds:
        sock.close()
        return None
    for extra in fds[1:]:
        with contextlib.suppress(OSError):
            socket.close(extra)
    try:
        header = json.loads(message.decode())
        dtype = np.dtype([(str(name), str(fmt)) for name, fmt in header["dtype"]])
        capacity = int(header["capacity"])
        ring = Ring.attach(fds[0], 1, capacity, dtype, readonly=True)
    except (ValueError, KeyError, TypeError, OSError):
        with contextlib.suppress(OSError):
            socket.close(fds[0])
        sock.close()
        return None
    sock.setblocking(False)
    return Subscription(sock, ring, header, capacity)
