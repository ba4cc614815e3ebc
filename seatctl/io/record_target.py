"""Where a recording may be created: checked before anything is opened or energised."""

from __future__ import annotations

import os
import stat
from pathlib import Path

from seatctl.errors import InputFileError

__all__ = ["PSEUDO_FILESYSTEMS", "check_record_target"]

#: Kernel pseudo-filesystems: files there are interfaces to the kernel, not storage.
PSEUDO_FILESYSTEMS = frozenset(
    {
        "proc",
        "sysfs",
        "cgroup",
        "cgroup2",
        "debugfs",
        "tracefs",
        "securityfs",
        "devpts",
        "configfs",
        "bpf",
        "pstore",
        "efivarfs",
        "fusectl",
        "binfmt_misc",
        "mqueue",
        "hugetlbfs",
    }
)


def _filesystem_type(directory: Path) -> str:
    # The mount that holds `directory`: the longest mount point that is a prefix of it.
    best, fstype = "", ""
    try:
        with open("/proc/self/mountinfo", encoding="utf-8") as mounts:
            for line in mounts:
                fields = line.split()
                if " - " not in line or len(fields) < 5:
                    continue
                point = fields[4].replace("\\040", " ")
                inside = str(directory) == point or str(directory).startswith(
                    point.rstrip("/") + "/"
                )
                if inside and len(point) >= len(best):
                    best, fstype = point, line.split(" - ", 1)[1].split()[0]
    except OSError:
        return ""
    return fstype


def check_record_target(path: str | Path) -> Path:
    """Check that a recording can be created at ``path``, before anything is energised.

    The file is created (empty) to prove it: a read-only folder, a missing folder, a
    directory, a device such as ``/dev/null`` or a file on a kernel pseudo-filesystem
    (``/proc``, ``/sys``) is refused with the path and the reason.

    Parameters
    ----------
    path
        The ``--record`` file.

    Returns
    -------
    Path
        The path, resolved (symbolic links followed).

    Raises
    ------
    InputFileError
        When no recording can be written there.
    """
    given = str(path)
    resolved = Path(path).expanduser().resolve()
    folder = resolved.parent
    fstype = _filesystem_type(folder)
    if fstype in PSEUDO_FILESYSTEMS:
        raise InputFileError(
            given,
            f"--record: {folder} is on a kernel pseudo-filesystem ({fstype}), not storage "
            "(allowed: a regular file on a disk or tmpfs)",
        )
    if resolved.is_dir():
        raise InputFileError(given, "--record: is a directory (allowed: a regular file)")
    if resolved.exists() and not resolved.is_file():
        raise InputFileError(
            given, "--record: is a device, pipe or socket (allowed: a regular file)"
        )
    if not folder.is_dir():
        raise InputFileError(given, f"--record: folder {folder} does not exist")
    try:
        fd = os.open(resolved, os.O_WRONLY | os.O_CREAT | os.O_CLOEXEC, 0o644)
        try:
            is_regular = stat.S_ISREG(os.fstat(fd).st_mode)
        finally:
            os.close(fd)
    except OSError as exc:
        raise InputFileError(
            given, f"--record: cannot create the file: {exc.strerror or exc}"
        ) from exc
    if not is_regular:
        raise InputFileError(given, "--record: not a regular file (allowed: a regular file)")
    return resolved
