"""Output folders and files named on the command line: checked before the work, not after.

A plot folder or report folder under ``/proc``, on a read-only file system or where a
file already is would otherwise fail with a traceback at the end of a run that took
minutes. :func:`prepare_output_dir` creates the folder and proves it writable up front.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from seatctl.errors import UsageError


def prepare_output_dir(option: str, path: str | Path) -> Path:
    """Create ``path`` (and its parents) and check that a file can be written in it.

    Parameters
    ----------
    option
        The option that named it (``--plot``), for the message.
    path
        The folder.

    Returns
    -------
    Path
        The folder, existing and writable.

    Raises
    ------
    UsageError
        Naming the option, the folder and why it cannot be used.
    """
    folder = Path(path)
    if folder.exists() and not folder.is_dir():
        raise UsageError(f"{option} {folder}: exists and is not a directory")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise _cannot_write(option, folder, exc, "folder") from None
    _probe_write(option, folder, folder, ".seatctl-write-test.", "folder")
    return folder


def check_output_file(option: str, path: str | Path) -> Path:
    """Check that ``path`` can be created or replaced (its folder is writable, it is not a
    directory), without touching it.

    Raises
    ------
    UsageError
        Naming the option, the file and why it cannot be written.
    """
    target = Path(path)
    if target.is_dir():
        raise UsageError(f"{option} {target}: is a directory, expected a file name")
    if not target.parent.is_dir():
        raise UsageError(f"{option} {target}: folder '{target.parent}' does not exist")
    _probe_write(option, target, target.parent, f".{target.name}.", "path")
    return target


def _probe_write(option: str, shown: Path, folder: Path, prefix: str, wanted: str) -> None:
    # Creating and removing a temporary file is the only test of writability that also
    # holds for root, read-only mounts and ACLs; ``os.access`` is fooled by all three.
    try:
        fd, probe = tempfile.mkstemp(prefix=prefix, dir=folder)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise _cannot_write(option, shown, exc, wanted) from None


def _cannot_write(option: str, shown: Path, exc: OSError, wanted: str) -> UsageError:
    return UsageError(
        f"{option} {shown}: cannot write there ({exc.strerror or exc}); give a writable {wanted}"
    )
