"""A host stand-in for the kill -9 tests: opens a backend and writes 1.5 A every 1 ms.

Run as ``python host_writer.py KEY=VALUE ...`` (config overrides naming the backend and
its transport). Prints ``ready`` once 100 commands have gone out, then runs until killed.
"""

from __future__ import annotations

import sys
import time

from seatctl.config import load_config
from seatctl.runtime.backends import open_backend

CURRENT_A = 1.5
PERIOD_S = 0.001


def main(overrides: list[str]) -> None:
    """Open the backend the overrides name and command ``CURRENT_A`` forever."""
    # A stand-in, not the daemon: it has no watchdog to ride out a fake descheduled for
    # longer than the status timeout, so it waits for the far end's status as long as the
    # far end waits for its heartbeat.
    config = load_config(
        None, ["runtime.pacing=clock", "backend.amplifier.status_timeout_s=0.05", *overrides]
    )
    backend = open_backend(config)
    backend.open()
    backend.current.enable()
    deadline = time.monotonic()
    writes = 0
    while True:
        backend.sensors.read(0.0)
        backend.current.write(CURRENT_A)
        writes += 1
        if writes == 100:
            print("ready", flush=True)
        deadline += PERIOD_S
        delay = deadline - time.monotonic()
        if delay > 0:
            time.sleep(delay)


if __name__ == "__main__":
    main(sys.argv[1:])
