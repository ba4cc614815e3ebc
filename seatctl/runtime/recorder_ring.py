"""The block ring the loop shares with another process: one memfd, no locks.

Two users: the recorder (many blocks, handed off one by one) and the telemetry (one
block used as a circular buffer of rows, ``PUBLISHED`` counting rows; see
:mod:`seatctl.runtime.telemetry`).

Layout of the shared memory (all little-endian, the loop's and the writer's views of
the same pages):

- a header of :data:`HEADER_WORDS` int64 counters, each written by one side only:
  ``PUBLISHED`` (blocks handed off, by the loop), ``CONSUMED`` (blocks the writer is done
  with, by the writer), ``ROWS_WRITTEN`` (rows flushed to the file), ``WRITER_DROPPED``
  (blocks the writer discarded after a failure), ``FAILED`` (1 once the writer failed),
  ``ERROR_BYTES`` (length of the error text);
- one int64 per block: rows in it (the last block of a run is partial);
- :data:`ERROR_TEXT_BYTES` of UTF-8 error text;
- ``buffers`` blocks of ``block_ticks`` rows of the recording's compound row type.

Block ``n`` (counting hand-offs) lives in slot ``n % buffers``. The loop fills slot
``PUBLISHED % buffers``; it may publish a block only while the writer has a slot left
for the next one, so the writer never reads a slot being filled. Each counter is one
aligned 8-byte store (never torn), and the writer reads a block only after reading
``PUBLISHED`` past it, so no lock is needed: on x86-64 stores become visible in program
order, so the rows are there before the counter that publishes them. A weakly ordered
CPU (AArch64) gives no such promise without a barrier; there the last rows of a block
could in principle be read a moment early. That would cost recorded values, never the
loop or the seat.
"""

from __future__ import annotations

import contextlib
import mmap
import os
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

__all__ = ["HEADER_WORDS", "Ring", "ring_bytes"]

HEADER_WORDS = 16
PUBLISHED = 0
CONSUMED = 1
ROWS_WRITTEN = 2
WRITER_DROPPED = 3
FAILED = 4
ERROR_BYTES = 5
ERROR_TEXT_BYTES = 1024
_ALIGN = 64


def _aligned(n: int) -> int:
    return (n + _ALIGN - 1) // _ALIGN * _ALIGN


def _offsets(buffers: int) -> tuple[int, int, int]:
    slots = HEADER_WORDS * 8
    text = _aligned(slots + 8 * buffers)
    blocks = _aligned(text + ERROR_TEXT_BYTES)
    return slots, text, blocks


def ring_bytes(buffers: int, block_ticks: int, dtype: np.dtype[np.void]) -> int:
    """Size of the shared memory for ``buffers`` blocks of ``block_ticks`` rows [bytes]."""
    return _offsets(buffers)[2] + buffers * block_ticks * dtype.itemsize


@dataclass(eq=False)
class Ring:
    """Views of the shared memory (see the module docstring).

    Attributes
    ----------
    fd
        The memfd (passed to the writer process).
    header
        int64 counters.
    slot_rows
        Rows in each slot's block.
    error_text
        Bytes of the writer's error text.
    blocks
        One structured array per slot.
    """

    fd: int
    memory: mmap.mmap
    header: npt.NDArray[np.int64]
    slot_rows: npt.NDArray[np.int64]
    error_text: npt.NDArray[np.uint8]
    blocks: list[npt.NDArray[np.void]]

    @classmethod
    def create(
        cls, buffers: int, block_ticks: int, dtype: np.dtype[np.void], name: str = "recorder"
    ) -> Ring:
        """A new zeroed ring in a memfd (every page touched now, not on a tick)."""
        size = ring_bytes(buffers, block_ticks, dtype)
        fd = os.memfd_create(f"seatctl-{name}", os.MFD_CLOEXEC)
        try:
            os.ftruncate(fd, size)
            ring = cls._map(fd, buffers, block_ticks, dtype)
        except BaseException:
            os.close(fd)
            raise
        # Touch every page: the loop must not take its first-touch page faults.
        np.frombuffer(ring.memory, dtype=np.uint8)[:] = 0
        return ring

    @classmethod
    def attach(
        cls,
        fd: int,
        buffers: int,
        block_ticks: int,
        dtype: np.dtype[np.void],
        *,
        readonly: bool = False,
    ) -> Ring:
        """Map a ring another process created, from its inherited memfd.

        ``readonly`` maps the pages without write access (a telemetry subscriber: its
        views raise on any write, so it cannot disturb the daemon's ring).
        """
        return cls._map(fd, buffers, block_ticks, dtype, readonly=readonly)

    @classmethod
    def _map(
        cls,
        fd: int,
        buffers: int,
        block_ticks: int,
        dtype: np.dtype[np.void],
        *,
        readonly: bool = False,
    ) -> Ring:
        size = ring_bytes(buffers, block_ticks, dtype)
        if os.fstat(fd).st_size < size:
            raise ValueError("shared ring is smaller than its layout")
        access = mmap.ACCESS_READ if readonly else mmap.ACCESS_DEFAULT
        memory = mmap.mmap(fd, size, access=access)
        slots, text, start = _offsets(buffers)
        header = np.frombuffer(memory, dtype="<i8", count=HEADER_WORDS, offset=0)
        slot_rows = np.frombuffer(memory, dtype="<i8", count=buffers, offset=slots)
        error_text = np.frombuffer(memory, dtype=np.uint8, count=ERROR_TEXT_BYTES, offset=text)
        block_bytes = block_ticks * dtype.itemsize
        blocks = [
            np.frombuffer(memory, dtype=dtype, count=block_ticks, offset=start + i * block_bytes)
            for i in range(buffers)
        ]
        return cls(fd, memory, header, slot_rows, error_text, blocks)

    def set_error(self, text: str) -> None:
        """Store the writer's error text, then raise ``FAILED`` (writer side)."""
        data = text.encode("utf-8", "replace")[:ERROR_TEXT_BYTES]
        self.error_text[: len(data)] = np.frombuffer(data, dtype=np.uint8)
        self.header[ERROR_BYTES] = len(data)
        self.header[FAILED] = 1

    def error(self) -> str:
        """The writer's error text, empty while it has not failed."""
        if not self.header.size or not self.header[FAILED]:
            return ""
        n = int(self.header[ERROR_BYTES])
        return bytes(self.error_text[:n]).decode("utf-8", "replace")

    def close(self) -> None:
        """Unmap and close the memfd (views must not be used afterwards)."""
        self.header = self.slot_rows = np.zeros(0, dtype=np.int64)
        self.error_text = np.zeros(0, dtype=np.uint8)
        self.blocks = []
        # A view still referenced elsewhere keeps the mapping; it goes with the process.
        with contextlib.suppress(BufferError):
            self.memory.close()
        os.close(self.fd)
