"""When this process started, on CLOCK_MONOTONIC, to report launch-to-first-tick.

The kernel records each task's start time in ``/proc/self/stat`` (field 22, clock ticks
since boot on CLOCK_BOOTTIME). Reading the age of the process from there, rather than
from a timestamp taken at import, includes the interpreter's own start-up and every
import before ours, which is what an engineer waiting on ``systemctl start`` sees.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

__all__ = ["process_start_monotonic_s"]

#: Taken at first import: the fallback when /proc is not there to ask.
_IMPORTED_MONOTONIC_S = time.monotonic()

# /proc/self/stat field 22 (starttime), counted after the ")" that closes field 2.
_STARTTIME_INDEX = 22 - 3


def process_start_monotonic_s() -> float:
    """CLOCK_MONOTONIC time [s] at which this process was created.

    Returns
    -------
    float
        Comparable with :func:`time.monotonic` in this and any other process on the
        machine. Resolution is one clock tick (``SC_CLK_TCK``, usually 10 ms). Falls back
        to the time this module was first imported when ``/proc`` cannot be read.
    """
    try:
        stat = Path("/proc/self/stat").read_text()
        start_ticks = int(stat[stat.rindex(")") + 2 :].split()[_STARTTIME_INDEX])
        ticks_per_s = os.sysconf("SC_CLK_TCK")
        # Read both clocks back to back: their offset is the time spent suspended.
        boot_now_s = time.clock_gettime(time.CLOCK_BOOTTIME)
        mono_now_s = time.monotonic()
    except (OSError, ValueError, IndexError):
        return _IMPORTED_MONOTONIC_S
    return mono_now_s - (boot_now_s - start_ticks / ticks_per_s)
