"""The latency test's CPU-load processes end with it, even when it is killed with SIGKILL.

Before, each burner was ``while True: pass``: a ``seatctl bench --latency --load N``
killed by a timeout left N processes spinning for ever (found when a sweep of the CLI
left 225 of them behind).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path


def _children(pid: int) -> list[int]:
    try:
        text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    except OSError:
        return []
    return [int(p) for p in text.split()]


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def test_burners_exit_when_the_latency_test_is_killed() -> None:
    script = Path(sys.executable).with_name("seatctl")
    cmd = [str(script)] if script.is_file() else [sys.executable, "-m", "seatctl.cli"]
    proc = subprocess.Popen(
        [*cmd, "bench", "--latency", "--latency-s", "60", "--load", "2"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    burners: list[int] = []
    try:
        deadline = time.monotonic() + 120.0
        while len(burners) < 2 and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.1)
            burners = _children(proc.pid)
        assert len(burners) == 2, "the latency test did not start its load"
        proc.send_signal(signal.SIGKILL)
        proc.wait(30.0)
        deadline = time.monotonic() + 30.0
        while any(_alive(p) for p in burners) and time.monotonic() < deadline:
            time.sleep(0.1)
        left = [p for p in burners if _alive(p)]
        assert left == [], f"burners still running after their parent died: {left}"
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        for pid in burners:  # only the ones this test started, by id
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)
