"""Read a text file a user named on the command line, refusing what would hang or crash.

A path given as ``--config``, ``--params``, a spec or a test file may name anything: a
directory, a FIFO that nobody writes (reading it blocks forever), a device such as
``/dev/zero`` (reading it never ends), a binary file, or a file far larger than any such
input can sensibly be. :func:`read_user_text` opens the path without blocking, insists on
a regular file, reads at most ``max_bytes`` and decodes UTF-8, and turns every failure into
an :class:`~seatctl.errors.InputFileError` naming the file and what was expected.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from seatctl.errors import InputFileError

#: Largest hand-written YAML file (config, spec, parameter file) read, in bytes. The
#: packaged configs are a few kB; 1 MiB is far beyond any hand-written one and small
#: enough that a wrong path (a log, a recording) is refused at once instead of parsed.
MAX_YAML_BYTES = 1 << 20


def _kind(mode: int) -> str:
    if stat.S_ISDIR(mode):
        return "a directory"
    if stat.S_ISFIFO(mode):
        return "a FIFO (named pipe)"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a regular file"


def require_recording_path(path: str | Path, *, missing: str = "no such file") -> None:
    """Refuse a recording path that is missing or not a regular file, before opening it.

    Parameters
    ----------
    path
        The recording as the user named it (the message quotes it so).
    missing
        The problem stated when the path does not exist.

    Raises
    ------
    InputFileError
        When the path is missing, a directory, or not a regular file (a FIFO or a device:
        reading one would block or never end).
    """
    p = Path(path)
    if not p.exists():
        raise InputFileError(str(path), missing)
    if p.is_dir():
        raise InputFileError(str(path), "is a directory, not a recording")
    if not p.is_file():
        raise InputFileError(str(path), "not a regular file, not a recording")


def read_user_text(
    path: str | Path, *, max_bytes: int | None = None, what: str = "a text file"
) -> str:
    """Read the UTF-8 text of a regular file the user named.

    Parameters
    ----------
    path
        The file.
    max_bytes
        Refuse a file larger than this many bytes; ``None`` reads any size.
    what
        What the file should be, for the error message ("a YAML config").

    Returns
    -------
    str
        The decoded text (a UTF-8 byte-order mark is dropped).

    Raises
    ------
    InputFileError
        When the path is missing, not a regular file (directory, FIFO, device, socket),
        unreadable, larger than ``max_bytes`` or not UTF-8 text.
    """
    where = str(path)
    try:
        # O_NONBLOCK: opening a FIFO with no writer would otherwise block here forever; on
        # a regular file the flag changes nothing.
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise InputFileError(where, f"no such file (expected {what})") from None
    except OSError as exc:
        raise InputFileError(where, f"cannot open: {exc.strerror or exc}") from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise InputFileError(where, f"is {_kind(info.st_mode)}, expected {what}")
        if max_bytes is not None and info.st_size > max_bytes:
            raise InputFileError(
                where,
                f"is {info.st_size} bytes, too large for {what} (at most {max_bytes} bytes)",
            )
        limit = -1 if max_bytes is None else max_bytes + 1
        with os.fdopen(fd, "rb", closefd=True) as handle:
            fd = -1
            data = handle.read(limit)
    except OSError as exc:
        raise InputFileError(where, f"cannot read: {exc.strerror or exc}") from None
    finally:
        if fd >= 0:
            os.close(fd)
    # A file that grew between fstat and read (or a /proc file, size 0) is held to the
    # same limit.
    if max_bytes is not None and len(data) > max_bytes:
        raise InputFileError(where, f"is too large for {what} (at most {max_bytes} bytes)")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputFileError(
            where,
            f"is not UTF-8 text (byte 0x{data[exc.start]:02x} at offset {exc.start}); "
            f"expected {what}",
        ) from None
