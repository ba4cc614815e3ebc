"""Progress bars (tqdm) go to stderr, only on a terminal unless forced; stdout stays JSON."""

from __future__ import annotations

import fcntl
import json
import os
import pty
import struct
import subprocess
import termios
import threading
from pathlib import Path

from seatctl_children import seatctl_command

FIXTURE = Path(__file__).parents[1] / "fixtures" / "damper_8mm_2hz.csv"
IDENTIFY = ["identify", "damper", str(FIXTURE), "--current", "1", "--starts", "2", "--json"]


def _run(args: list[str], stderr: int | None = None) -> subprocess.CompletedProcess[bytes]:
    return subprocess.run(
        [*seatctl_command(), *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE if stderr is None else stderr,
        timeout=300,
        check=True,
    )


def test_no_bar_on_a_pipe_and_stdout_is_only_json() -> None:
    done = _run(IDENTIFY)
    assert json.loads(done.stdout)["b1"] > 0.0
    assert b"identify damper" not in done.stderr and b"\r" not in done.stderr


def test_forced_bar_on_a_pipe_stays_on_stderr() -> None:
    done = _run([*IDENTIFY, "--progress"])
    assert json.loads(done.stdout)["b1"] > 0.0  # nothing of the bar on stdout
    last = done.stderr.decode().split("\r")[-1]
    assert last.startswith("identify damper") and "2/2" in last and last.endswith("\n")


def _drain(fd: int, into: list[bytes]) -> None:
    while True:
        try:
            chunk = os.read(fd, 65536)
        except OSError:  # EIO: the child's end is closed and everything was read
            return
        if not chunk:
            return
        into.append(chunk)


def test_bar_is_drawn_on_a_terminal_and_stdout_stays_json() -> None:
    main_fd, child_fd = pty.openpty()
    # A terminal of 100 columns: a fresh pty reports 0, and a bar 0 wide is drawn empty.
    fcntl.ioctl(child_fd, termios.TIOCSWINSZ, struct.pack("HHHH", 30, 100, 0, 0))
    seen: list[bytes] = []
    # Read while the child runs: a full pty buffer would block its writes.
    reader = threading.Thread(target=_drain, args=(main_fd, seen), daemon=True)
    reader.start()
    try:
        done = _run(IDENTIFY, stderr=child_fd)
    finally:
        os.close(child_fd)
        reader.join(timeout=30)
        os.close(main_fd)
    assert json.loads(done.stdout)["b1"] > 0.0
    text = b"".join(seen)
    assert b"identify damper" in text and b"2/2" in text
