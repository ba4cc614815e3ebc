"""Fixed-period scheduler on absolute deadlines with ros2_control's overrun policy.

Deadlines are absolute (``next += period``), so sleep error never accumulates into drift.
When a tick wakes so late that one or more later deadlines have also passed (a long
compute, a preempted thread, a page fault) the scheduler does **not** burst through the
missed slots to catch up: it skips them, counts them in :attr:`TickTiming.missed`, and
aims at the first deadline still in the future, as ros2_control's controller manager
does. A burst would hand the amplifier several commands computed from the same stale
sample within microseconds, which is worse than one late command.
"""

from __future__ import annotations

from dataclasses import dataclass

from seatctl.runtime.clock import Clock, MonotonicClock

__all__ = ["Scheduler", "TickTiming"]


@dataclass(frozen=True, slots=True)
class TickTiming:
    """How one tick's wake-up went.

    A fresh frozen value per tick costs about 0.6 µs on the development VM against
    0.04 µs for overwriting a reused mutable one (measured with ``timeit``); at 1 kHz
    that is 0.06 % of the period, and an immutable value cannot change under a caller
    that kept it, so immutability wins.

    Attributes
    ----------
    tick
        Index of the slot this wake-up serves, counted from the first deadline (slots
        skipped by overruns are counted, so ``tick * period`` is the nominal time).
    deadline_ns
        The deadline the scheduler was waiting for [ns, clock time base].
    wake_ns
        When the wait returned [ns].
    wake_latency_s
        ``wake_ns - deadline_ns`` [s]; never negative.
    missed
        Later slots whose deadlines had also passed at wake-up and are skipped
        (0 on a normal tick). A tick with ``missed > 0`` is an overrun.
    """

    tick: int
    deadline_ns: int
    wake_ns: int
    wake_latency_s: float
    missed: int

    @property
    def is_overrun(self) -> bool:
        """True when this wake-up came after the following deadline too."""
        return self.missed > 0


class Scheduler:
    """Wake once per period on absolute deadlines.

    Parameters
    ----------
    period_s
        Tick period [s] (``runtime.period_s``).
    clock
        What to read and sleep on; ``None`` builds a :class:`MonotonicClock` with
        ``spin_s``.
    spin_s
        Busy-wait tail [s] (``runtime.spin_s``) for the default clock. The tail is the
        clock's business, so passing it together with an explicit ``clock`` is refused
        rather than silently ignored.

    Examples
    --------
    >>> from seatctl.runtime.clock import VirtualClock
    >>> sched = Scheduler(0.001, VirtualClock())
    >>> [sched.wait().tick for _ in range(3)]
    [0, 1, 2]
    """

    __slots__ = (
        "_clock",
        "_next_ns",
        "_period_ns",
        "_started",
        "_tick",
        "missed_total",
        "overruns",
    )

    def __init__(
        self, period_s: float, clock: Clock | None = None, spin_s: float | None = None
    ) -> None:
        if not period_s > 0.0:
            raise ValueError(f"period_s must be > 0, got {period_s}")
        if clock is None:
            clock = MonotonicClock(0.0 if spin_s is None else spin_s)
        elif spin_s is not None:
            raise ValueError("spin_s configures the default clock; set it on the clock instead")
        self._clock = clock
        self._period_ns = round(period_s * 1e9)
        self._next_ns = 0
        self._tick = 0
        self._started = False
        #: Ticks that woke after the following deadline (overrun events).
        self.overruns = 0
        #: Slots skipped by those overruns, summed.
        self.missed_total = 0

    @property
    def clock(self) -> Clock:
        """The clock this scheduler sleeps on."""
        return self._clock

    @property
    def period_s(self) -> float:
        """Tick period [s], as rounded to whole nanoseconds."""
        return self._period_ns * 1e-9

    @property
    def next_deadline_ns(self) -> int:
        """The deadline the next :meth:`wait` aims at [ns] (valid after :meth:`start`)."""
        return self._next_ns

    def start(self, first_deadline_ns: int | None = None) -> None:
        """Restart the slot count; the first deadline is one period from now by default.

        Parameters
        ----------
        first_deadline_ns
            Absolute time of slot 0 [ns]; lets several schedulers share a time base.
        """
        if first_deadline_ns is None:
            first_deadline_ns = self._clock.now_ns() + self._period_ns
        self._next_ns = first_deadline_ns
        self._tick = 0
        self.overruns = 0
        self.missed_total = 0
        self._started = True

    def wait(self) -> TickTiming:
        """Sleep until the next deadline and report how the wake-up went.

        Returns
        -------
        TickTiming
            The slot served, its deadline, the wake time, the latency and how many
            following slots were skipped because their deadlines had passed too.
        """
        if not self._started:
            self.start()
        clock = self._clock
        period_ns = self._period_ns
        deadline_ns = self._next_ns
        clock.sleep_until_ns(deadline_ns)
        wake_ns = clock.now_ns()
        late_ns = wake_ns - deadline_ns
        if late_ns < 0:
            # A clock that returns early is a clock bug; never report negative latency.
            late_ns = 0
        missed = late_ns // period_ns
        tick = self._tick
        # Skip every slot whose deadline has already passed: the next deadline is the
        # first one after wake_ns, never one in the past (no catch-up burst).
        self._next_ns = deadline_ns + (missed + 1) * period_ns
        self._tick = tick + 1 + missed
        if missed:
            self.overruns += 1
            self.missed_total += missed
        return TickTiming(tick, deadline_ns, wake_ns, late_ns * 1e-9, missed)

    def skip_to_now(self) -> int:
        """Aim the next :meth:`wait` at the first deadline still ahead (after a stall).

        A stall noticed after the wake-up (the process was stopped while computing)
        leaves the next deadline in the past: without this the next wait would return at
        once and report the stall a second time as an overrun. The skipped slots are
        counted in the slot index, not as an overrun.

        Returns
        -------
        int
            Slots skipped.
        """
        now_ns = self._clock.now_ns()
        if not self._started or now_ns < self._next_ns:
            return 0
        skipped = (now_ns - self._next_ns) // self._period_ns + 1
        self._next_ns += skipped * self._period_ns
        self._tick += skipped
        return int(skipped)
