"""The fake target's ``--status-file``: opened without hanging, written without crashing.

The JSON-lines log is the evidence of what the fake applied, so it may not fail quietly;
but a file that cannot take it (a read-only file system, ``/proc``, a full disk,
``/dev/full``) may not end the target with a traceback either. :func:`open_status_file`
refuses a path that cannot be opened for writing; :class:`StatusStream` catches a write
error, stops the target through a callback and keeps the error for the command to report.
"""

from __future__ import annotations

import errno
import io
import os
from collections.abc import Callable
from pathlib import Path
from typing import IO

from seatctl.errors import InputFileError, SeatctlError

_REASONS = {
    errno.ENXIO: "a FIFO that nobody reads",
    errno.EISDIR: "a directory",
    errno.EROFS: "on a read-only file system",
}


def _reason(exc: OSError) -> str:
    return _REASONS.get(exc.errno or 0, exc.strerror or str(exc))


def open_status_file(name: str) -> IO[str]:
    """Open the ``--status-file`` for writing, or refuse it naming the file and why.

    Opened non-blocking so that a FIFO nobody reads is refused instead of hanging the
    start-up; blocking writes are restored once it is open.

    Parameters
    ----------
    name
        The path given.

    Raises
    ------
    InputFileError
        Missing folder, a directory, a read-only file system, no permission, a FIFO
        without a reader, or any other reason the file cannot be opened for writing.
    """
    path = Path(name)
    if not path.parent.is_dir():
        raise InputFileError(str(path), f"folder '{path.parent}' does not exist")
    flags = os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(path, flags, 0o644)
    except OSError as exc:
        raise InputFileError(
            str(path), f"cannot write the status file ({_reason(exc)}); give a writable file"
        ) from None
    os.set_blocking(fd, True)
    return os.fdopen(fd, "w", encoding="utf-8")


class StatusStream(io.TextIOBase):
    """A text stream that turns the first write error into a stop, never an exception.

    Parameters
    ----------
    raw
        The opened status file.
    path
        Its name, for the report.
    on_failure
        Called once, from the writing thread, on the first write error (stops the
        target).
    """

    def __init__(self, raw: IO[str], path: str, on_failure: Callable[[], None]) -> None:
        super().__init__()
        self.raw = raw
        self.path = path
        self.on_failure = on_failure
        self.error: OSError | None = None
        self.flushed_lines = 0
        self._pending_lines = 0

    def _fail(self, exc: OSError) -> None:
        if self.error is None:
            self.error = exc
            self.on_failure()

    def writable(self) -> bool:
        return True

    def write(self, text: str) -> int:
        if self.error is None:
            try:
                self.raw.write(text)
                self._pending_lines += text.count("\n")
            except OSError as exc:
                self._fail(exc)
        return len(text)

    def flush(self) -> None:
        if self.error is None and not self.raw.closed:
            try:
                self.raw.flush()
                self.flushed_lines += self._pending_lines
                self._pending_lines = 0
            except OSError as exc:
                self._fail(exc)

    def close(self) -> None:
        if not self.raw.closed:
            self.flush()
            try:
                self.raw.close()
            except OSError as exc:
                # The buffer that failed is dropped with the file; the error is kept.
                self._fail(exc)
        super().close()

    def check(self) -> None:
        """Raise what went wrong, if anything: a bad file when not one line got through,
        a runtime failure after that.

        Raises
        ------
        InputFileError
            The first line could not be written (``/dev/full``, ``/proc/...``).
        SeatctlError
            Writing failed later (the disk filled up); the target stopped then.
        """
        if self.error is None:
            return
        reason = _reason(self.error)
        if self.flushed_lines == 0:
            raise InputFileError(
                self.path, f"cannot write the status file ({reason}); give a writable file"
            )
        raise SeatctlError(
            f"--status-file {self.path}: writing failed after {self.flushed_lines} lines "
            f"({reason}); the fake target stopped"
        )
