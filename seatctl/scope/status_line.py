"""The live status line of ``seatctl run`` on a terminal, drawn by its own process.

``seatctl run`` on a TTY starts ``python -m seatctl.scope.status_line SOCKET`` with the
terminal as its stderr. It subscribes to the daemon's telemetry like the scope does and
redraws one line :data:`REFRESH_S` apart (time, current, watchdog state, FW-RMS of the
last 10 s, wake-up p99, overruns, trips); the figures come from
:class:`seatctl.scope.figures.LiveFigures`, so the loop computes nothing for it. It ends
when its stdin closes (the daemon finished), leaving the last line on screen.
"""

from __future__ import annotations

import contextlib
import math
import os
import select
import signal
import sys
from pathlib import Path
from typing import IO

from seatctl.scope.figures import LiveFigures
from seatctl.scope.telemetry_client import Subscription, subscribe

#: Time between two redraws [s] (the issue asks for at least two a second).
REFRESH_S = 0.25


def format_status(figures: LiveFigures, width: int = 200) -> str:
    """One status line: ``t 12.3 s  i 1.52 A  armed  FW-RMS(10 s) 1.08 m/s² ...``."""
    m = figures.metrics()
    health = figures.health()

    def num(value: float | None, spec: str) -> str:
        return "–" if value is None or not math.isfinite(value) else format(value, spec)

    wake = health["wake_p99_s"]
    parts = [
        f"t {num(m['t'], '.1f')} s",
        f"i {num(m['i_cmd'], '.2f')} A",
        figures.watchdog_text(),
        f"FW-RMS(10 s) {num(m['fw_rms_10s'], '.3f')} m/s²",
        f"wake p99 {num(None if wake is None else wake * 1e6, '.0f')} µs",
        f"overruns {figures.overruns}",
        f"trips {len(figures.trips)}",
    ]
    return "  ".join(parts)[:width]


def run(socket_path: Path, out: IO[str], stdin_fd: int) -> None:
    """Draw until ``stdin_fd`` ends."""
    sub: Subscription | None = None
    figures: LiveFigures | None = None
    try:
        while True:
            ready, _, _ = select.select([stdin_fd], [], [], REFRESH_S)
            if ready and not os.read(stdin_fd, 4096):
                break
            if sub is None:
                sub = subscribe(socket_path, timeout_s=0.2)
                figures = LiveFigures(sub.header) if sub is not None else None
                continue
            assert figures is not None
            figures.update(sub.poll())
            try:
                columns = os.get_terminal_size(out.fileno()).columns - 1
            except OSError:
                columns = 200
            out.write("\r\x1b[K" + format_status(figures, columns))
            out.flush()
    finally:
        if sub is not None:
            if figures is not None:
                figures.update(sub.poll())
                out.write("\r\x1b[K" + format_status(figures) + "\n")
                out.flush()
            sub.close()


def main() -> None:
    """Entry point: ``python -m seatctl.scope.status_line SOCKET``."""
    # Ctrl-C at the terminal is the daemon's to handle; this process ends with its pipe.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    with contextlib.suppress(BrokenPipeError):
        run(Path(sys.argv[1]), sys.stderr, sys.stdin.fileno())


if __name__ == "__main__":
    main()
