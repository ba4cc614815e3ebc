"""The fake target's ``--status-file``: refused when it cannot be written, and a write
error while running stops the target with a message instead of a traceback."""

from __future__ import annotations

import os
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from tmpfs_mount import mounted_tmpfs

from seatctl.commands.status_file import StatusStream, open_status_file
from seatctl.errors import InputFileError, SeatctlError


@pytest.fixture
def small_tmpfs(tmp_path: Path) -> Iterator[Path]:
    """A real 8 KiB tmpfs, so that writing to it fills the file system."""
    with mounted_tmpfs(tmp_path / "small", "size=8k") as mount_point:
        yield mount_point


def test_a_directory_is_refused(tmp_path: Path) -> None:
    with pytest.raises(InputFileError, match="a directory"):
        open_status_file(str(tmp_path))


def test_a_missing_folder_is_refused(tmp_path: Path) -> None:
    with pytest.raises(InputFileError, match="does not exist"):
        open_status_file(str(tmp_path / "no" / "status.jsonl"))


def test_a_path_under_proc_is_refused() -> None:
    with pytest.raises(InputFileError, match=r"/proc/seatctl-status\.jsonl: cannot write"):
        open_status_file("/proc/seatctl-status.jsonl")


def test_a_fifo_nobody_reads_is_refused_at_once(tmp_path: Path) -> None:
    fifo = tmp_path / "status.fifo"
    os.mkfifo(fifo)
    started = time.monotonic()
    with pytest.raises(InputFileError, match="a FIFO that nobody reads"):
        open_status_file(str(fifo))
    assert time.monotonic() - started < 10.0  # a blocking open would never return


def test_a_file_that_takes_no_line_is_a_bad_input() -> None:
    stopped: list[bool] = []
    stream = StatusStream(open_status_file("/dev/full"), "/dev/full", lambda: stopped.append(True))
    stream.write('{"event": "start"}\n')
    stream.flush()
    stream.close()
    assert stopped == [True]
    with pytest.raises(InputFileError, match=r"/dev/full: cannot write the status file"):
        stream.check()


def test_a_file_system_filling_up_stops_the_target_once(small_tmpfs: Path) -> None:
    path = small_tmpfs / "status.jsonl"
    stopped: list[bool] = []
    stream = StatusStream(open_status_file(str(path)), str(path), lambda: stopped.append(True))
    stream.write('{"event": "start"}\n')
    stream.flush()
    for _ in range(2000):  # 100 kB into 8 kB
        stream.write('{"event": "applied", "current_a": 1.0, "t": 12345.678}\n')
        stream.flush()
    stream.close()
    assert stopped == [True]
    with pytest.raises(SeatctlError, match=r"writing failed after \d+ lines .*No space left"):
        stream.check()
