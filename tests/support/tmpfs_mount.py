"""A real tmpfs mounted for one test: a small one fills up, a ``ro`` one refuses writes.

Root ignores file modes, so a read-only or full file system is the honest way to make a
write fail. Imported by name (``tests/support`` is on pytest's ``sys.path``).
"""

from __future__ import annotations

import subprocess
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest


@contextmanager
def mounted_tmpfs(directory: Path, options: str) -> Iterator[Path]:
    """Mount a tmpfs with ``options`` (e.g. ``"size=8k"``, ``"ro,size=64k"``) on ``directory``.

    Parameters
    ----------
    directory
        The mount point; created if missing.
    options
        The ``mount -o`` options.

    Yields
    ------
    Path
        ``directory``, unmounted after the block (lazily if it is still busy). The test is
        skipped where mounting is refused (not root, no ``CAP_SYS_ADMIN``).
    """
    directory.mkdir(parents=True, exist_ok=True)
    mounted = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(directory)],
        capture_output=True,
        text=True,
    )
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here (needs root): {mounted.stderr.strip()}")
    try:
        yield directory
    finally:
        if subprocess.run(["umount", str(directory)], capture_output=True).returncode != 0:
            subprocess.run(["umount", "-l", str(directory)], capture_output=True)
