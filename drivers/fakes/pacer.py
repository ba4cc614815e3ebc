"""A 1 kHz pacer for the fakes: absolute deadlines on ``time.monotonic``.

``next += period`` keeps the average rate exact whatever each tick's sleep overshoots;
when a tick runs so late that whole slots have passed, they are skipped and counted
(ros2_control's policy), because replaying them back to back would send the host a burst
that no real target produces. No busy-wait tail: the fakes share a small machine with the
host under test, and a spinning fake would steal the host's CPU.
"""

from __future__ import annotations

import math
import time


class Pacer:
    """Sleeps until each absolute deadline ``start + k * period_s``.

    Parameters
    ----------
    period_s
        Tick period [s].
    """

    def __init__(self, period_s: float) -> None:
        self.period_s = period_s
        self.deadline = time.monotonic()
        self.skipped_slots = 0
        self.max_late_s = 0.0

    def start(self) -> float:
        """Restart the deadlines from now; returns now."""
        self.deadline = time.monotonic()
        return self.deadline

    def wait(self) -> float:
        """Sleep until the next deadline; returns the time woken (monotonic, s)."""
        self.deadline += self.period_s
        now = time.monotonic()
        if now < self.deadline:
            time.sleep(self.deadline - now)
            now = time.monotonic()
        late = now - self.deadline
        if late > self.max_late_s:
            self.max_late_s = late
        if late >= self.period_s:
            missed = math.floor(late / self.period_s)
            self.skipped_slots += missed
            self.deadline += missed * self.period_s
        return now
