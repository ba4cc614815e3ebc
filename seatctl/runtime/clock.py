"""Clocks the scheduler sleeps on: the real CLOCK_MONOTONIC one and a virtual one.

The control loop never reads the time itself; it asks a :class:`Clock`. The daemon uses
:class:`MonotonicClock`; simulation and tests use :class:`VirtualClock`, which runs the
identical loop as fast as the computer allows (docs/design.md 8).
"""

from __future__ import annotations

import time
from typing import Protocol, runtime_checkable

__all__ = ["Clock", "MonotonicClock", "VirtualClock"]


@runtime_checkable
class Clock(Protocol):
    """What the scheduler needs from a clock: read it, and sleep until an absolute time."""

    def now_ns(self) -> int:
        """Current time [ns] on this clock's time base."""
        ...

    def sleep_until_ns(self, deadline_ns: int) -> None:
        """Return no earlier than ``deadline_ns`` (returns at once if it has passed)."""
        ...


class MonotonicClock:
    """CLOCK_MONOTONIC with a sleep-then-spin wait.

    ``time.sleep`` on Linux wakes tens of microseconds late on a good kernel and
    milliseconds late on a loaded stock one; sleeping until ``deadline - spin`` and then
    busy-waiting the tail trades a little CPU for a wake-up that lands on the deadline.

    Parameters
    ----------
    spin_s
        Busy-wait tail before each deadline [s] (``runtime.spin_s``); 0 sleeps all the way.
    """

    __slots__ = ("spin_ns",)

    def __init__(self, spin_s: float = 0.0) -> None:
        if spin_s < 0.0:
            raise ValueError(f"spin_s must be >= 0, got {spin_s}")
        self.spin_ns = round(spin_s * 1e9)

    def now_ns(self) -> int:
        """CLOCK_MONOTONIC [ns] (``time.monotonic_ns``; not affected by NTP steps)."""
        return time.monotonic_ns()

    def sleep_until_ns(self, deadline_ns: int) -> None:
        """Sleep until ``deadline_ns - spin_ns``, then spin until ``deadline_ns``."""
        monotonic_ns = time.monotonic_ns
        remaining_ns = deadline_ns - self.spin_ns - monotonic_ns()
        if remaining_ns > 0:
            time.sleep(remaining_ns * 1e-9)
        while monotonic_ns() < deadline_ns:
            pass


class VirtualClock:
    """A clock whose time jumps to each deadline instead of waiting for it.

    Sleeping never blocks, so a loop paced by this clock runs as fast as its compute
    allows while every deadline, tick count and timestamp is what the real clock would
    have produced with zero latency. :meth:`advance` lets a test model time spent
    computing (an overrun, for instance).

    Parameters
    ----------
    start_ns
        Initial time [ns].
    """

    __slots__ = ("_now_ns",)

    def __init__(self, start_ns: int = 0) -> None:
        self._now_ns = int(start_ns)

    def now_ns(self) -> int:
        """The virtual time [ns]."""
        return self._now_ns

    def sleep_until_ns(self, deadline_ns: int) -> None:
        """Jump to ``deadline_ns``; time never runs backwards if it has already passed."""
        if deadline_ns > self._now_ns:
            self._now_ns = deadline_ns

    def advance(self, duration_ns: int) -> None:
        """Let ``duration_ns`` of virtual time pass (models compute time in tests)."""
        if duration_ns < 0:
            raise ValueError("virtual time cannot run backwards")
        self._now_ns += duration_ns
