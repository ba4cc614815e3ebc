"""The recorder process: drains the shared block ring into the HDF5 file.

Started by :class:`seatctl.runtime.recorder.Recorder` as
``python -m seatctl.runtime.recorder_writer FD`` with the ring's memfd as ``FD``. h5py
runs here, in its own interpreter, so it never holds the control loop's GIL.

Protocol, one JSON object per line:

- stdin, first line: the spec (path, channels, block size, attributes, ...); later lines:
  ``{"event": "close", ...}`` when the daemon closes the recording, or an empty line (a
  nudge from a loop that waits for a free block). End of file on stdin means the daemon
  died: what was handed off is written and the file closed, not marked complete.
- stdout: ``{"event": "ready"}`` once the file exists (or ``{"event": "failed", ...}``),
  then ``{"event": "closed", ...}`` with the counters at the end.

A write error (disk full, I/O error) is logged here at once with the rows that are on
disk; later blocks are discarded and counted, so the loop is never held up. The process
then ends with ``os._exit``: HDF5 would otherwise try again, at interpreter exit, to
flush the file whose write failed, and crash (the segfault of issue 12, item 6).
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import select
import signal
import sys
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from seatctl.io.format import DATASET, row_dtype
from seatctl.runtime.recorder_ring import (
    CONSUMED,
    PUBLISHED,
    ROWS_WRITTEN,
    WRITER_DROPPED,
    Ring,
)

#: Signals this process ignores: it ends when the daemon closes the recording or dies
#: (end of file on stdin), never on its own, so no signal to the daemon's terminal or
#: service can cut the recording short of its last blocks.
_IGNORED_SIGNALS = (
    "SIGINT",
    "SIGTERM",
    "SIGHUP",
    "SIGQUIT",
    "SIGUSR1",
    "SIGUSR2",
    "SIGALRM",
    "SIGPIPE",
    "SIGXFSZ",
    "SIGXCPU",
    "SIGTSTP",
    "SIGTTIN",
    "SIGTTOU",
)


class _Control:
    """Line reader on the daemon's pipe (raw reads, so ``select`` tells the truth)."""

    def __init__(self, fd: int) -> None:
        self.fd = fd
        self.buffer = b""
        self.eof = False

    def lines(self, timeout_s: float) -> list[bytes]:
        if not self.eof and b"\n" not in self.buffer:
            ready, _, _ = select.select([self.fd], [], [], timeout_s)
            if ready:
                chunk = os.read(self.fd, 65536)
                if chunk:
                    self.buffer += chunk
                else:
                    self.eof = True
        *complete, self.buffer = self.buffer.split(b"\n")
        return complete


def _send(message: dict[str, Any]) -> None:
    # When the daemon is gone nobody is left to tell.
    with contextlib.suppress(OSError):
        os.write(1, (json.dumps(message) + "\n").encode())


class _Writer:
    def __init__(self, spec: dict[str, Any], ring: Ring, log: Any) -> None:
        self.spec = spec
        self.ring = ring
        self.log = log
        self.path = Path(spec["path"])
        self.buffers = len(ring.blocks)
        self.write_delay_s = float(spec.get("write_delay_s", 0.0))
        self.rows_written = 0
        self.rows_flushed = 0
        self.failed = False
        self.file: h5py.File | None = None
        self.dataset: h5py.Dataset | None = None

    def create(self) -> None:
        spec = self.spec
        dtype = self.ring.blocks[0].dtype
        f = h5py.File(self.path, "w", libver="latest")
        try:
            self.dataset = f.create_dataset(
                DATASET,
                shape=(0,),
                maxshape=(None,),
                chunks=(int(spec["block_ticks"]),),
                dtype=dtype,
                # A checksum per chunk: a damaged file is refused on reading, not used.
                fletcher32=True,
            )
            root = f.attrs
            for key, value in spec["attrs"].items():
                root[key] = value
            # SWMR must be switched on after every object and attribute exists: from
            # here on the file only grows, and stays readable if we are killed.
            f.swmr_mode = True
        except BaseException:
            f.close()
            raise
        self.file = f

    def drain(self) -> None:
        header = self.ring.header
        published = int(header[PUBLISHED])
        consumed = int(header[CONSUMED])
        wrote = False
        while consumed < published:
            slot = consumed % self.buffers
            rows = int(self.ring.slot_rows[slot])
            if not self.failed:
                try:
                    self._write(self.ring.blocks[slot][:rows])
                    wrote = True
                except Exception as exc:  # disk full, I/O error: keep the loop alive
                    self.fail(exc)
            if self.failed:
                header[WRITER_DROPPED] += 1
            consumed += 1
            header[CONSUMED] = consumed  # the slot is free for the loop again
        if wrote and not self.failed:
            try:
                assert self.file is not None
                self.file.flush()
                self.rows_flushed = self.rows_written
                header[ROWS_WRITTEN] = self.rows_flushed
            except Exception as exc:
                self.fail(exc)

    def _write(self, block: np.ndarray) -> None:
        if self.write_delay_s:
            time.sleep(self.write_delay_s)  # fault drill: a slow disk
        assert self.dataset is not None
        start = self.rows_written
        end = start + len(block)
        self.dataset.resize((end,))
        self.dataset[start:end] = block
        self.rows_written = end

    def fail(self, exc: BaseException) -> None:
        if self.failed:
            return
        self.failed = True
        reason = describe_error(exc)
        self.ring.set_error(reason)
        self.log.error(
            "recording failed; later rows are not recorded",
            path=str(self.path),
            error=reason,
            rows_on_disk=self.rows_flushed,
        )

    def close(self, closing: dict[str, Any] | None) -> dict[str, Any]:
        self.drain()
        f = self.file
        if f is not None and not self.failed:
            try:
                f.close()
            except Exception as exc:
                self.fail(exc)
        # After a failed write HDF5 cannot close the file cleanly: the objects are kept
        # alive (no noisy dealloc) until os._exit ends the process without HDF5's atexit.
        complete = False
        if closing is not None and not self.failed:
            # Final attributes cannot be written in SWMR mode; reopen normally. This also
            # clears the "open for writing" mark, so a complete file opens anywhere.
            try:
                dropped = int(closing.get("dropped_blocks", 0)) + int(
                    self.ring.header[WRITER_DROPPED]
                )
                with h5py.File(self.path, "r+", libver="latest") as g:
                    g.attrs["ticks"] = int(closing.get("ticks", 0))
                    g.attrs["rows_written"] = self.rows_flushed
                    g.attrs["dropped_blocks"] = dropped
                    g.attrs["writer_error"] = ""
                    g.attrs["closed_utc"] = datetime.now(UTC).isoformat()
                    g.attrs["complete"] = 1
                complete = True
            except Exception as exc:
                self.fail(exc)
        elif closing is None:
            self.log.warning(
                "daemon gone; recording closed without its final attributes",
                path=str(self.path),
                rows_on_disk=self.rows_flushed,
            )
        return {
            "event": "closed",
            "rows_written": self.rows_flushed,
            "writer_dropped": int(self.ring.header[WRITER_DROPPED]),
            "error": self.ring.error(),
            "complete": complete,
        }


def describe_error(exc: BaseException) -> str:
    """One line for a write error: the OS's reason first, then HDF5's first line."""
    text = str(exc)
    lines = text.strip().splitlines()
    first = lines[0].split(" (", 1)[0] if lines else ""
    os_reason = re.search(r"errno = (\d+), error message = '([^']*)'", text)
    if os_reason:
        return f"{os_reason.group(2)} (errno {os_reason.group(1)}): {first}"
    if isinstance(exc, OSError) and exc.strerror:
        return f"{exc.strerror} (errno {exc.errno})"
    return f"{type(exc).__name__}: {first}".rstrip(": ")


#: Objects HDF5 must not free before os._exit (see :meth:`_Writer.close`).
_KEEP_ALIVE: list[object] = []


def _keep_off_cpu(cpu: int) -> None:
    # The loop owns its CPU; the writer takes the rest, if there is any rest.
    if cpu < 0 or not hasattr(os, "sched_getaffinity"):
        return
    others = os.sched_getaffinity(0) - {cpu}
    if others:
        with contextlib.suppress(OSError):
            os.sched_setaffinity(0, others)


def _ignore_signals() -> None:
    for name in _IGNORED_SIGNALS:
        sig = getattr(signal, name, None)
        if sig is not None:
            signal.signal(sig, signal.SIG_IGN)


def serve(fd: int, log: Any) -> None:
    """Run the writer until the daemon closes the recording or dies (see the module doc)."""
    control = _Control(0)
    lines: list[bytes] = []
    while not lines and not control.eof:
        lines = control.lines(60.0)
    if not lines:
        return
    spec = json.loads(lines.pop(0))
    _keep_off_cpu(int(spec.get("avoid_cpu", -1)))
    dtype = row_dtype(spec["channels"])
    ring = Ring.attach(fd, int(spec["buffers"]), int(spec["block_ticks"]), dtype)
    writer = _Writer(spec, ring, log)
    _KEEP_ALIVE.append(writer)
    try:
        writer.create()
    except Exception as exc:
        _send({"event": "failed", "error": describe_error(exc)})
        return
    _send({"event": "ready"})
    poll_s = float(spec["poll_s"])
    closing: dict[str, Any] | None = None
    while closing is None and not control.eof:
        for line in lines:
            if line.strip():
                message = json.loads(line)
                if message.get("event") == "close":
                    closing = message
        writer.drain()
        if closing is None:
            lines = control.lines(poll_s)
    _send(writer.close(closing))


def main(argv: list[str]) -> None:
    """Entry point of the recorder process; never returns (``os._exit``)."""
    _ignore_signals()
    code = 0
    try:
        from seatctl.runtime.log import configure_logging, get_logger

        configure_logging("info")
        serve(int(argv[1]), get_logger("seatctl.recorder"))
    except BaseException as exc:  # a bug: say so, then end without HDF5's atexit
        print(f"seatctl recorder process: {type(exc).__name__}: {exc}", file=sys.stderr)
        code = 1
    sys.stderr.flush()
    os._exit(code)


if __name__ == "__main__":
    main(sys.argv)
