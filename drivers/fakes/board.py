"""The tick of a fake board, whatever its link: drain, advance the seat, send.

:class:`FakeBoard` owns the far end, the amplifier stage and the 1 kHz pacer, and runs
the loop the CAN and serial fakes share: send the first frames, then on each deadline
take the newest valid setpoint (:meth:`FakeBoard.receive`), advance the seat and send the
frames of the new tick (:meth:`FakeBoard.send_frames`). Each fake adds its wire.
"""

from __future__ import annotations

import threading
import time
from abc import ABC, abstractmethod
from typing import Any

from drivers.fakes.far_end import EventLog, FarEnd
from drivers.fakes.pacer import Pacer
from drivers.opa549 import OPA549, AmplifierSettings
from hal import BackendContext


class FakeBoard(ABC):
    """A fake board's far end and its 1 kHz loop.

    Parameters
    ----------
    context
        The seat model, the period, the current limit and ``backend.amplifier``.
    log
        Event log (see :mod:`drivers.fakes.far_end`).
    heartbeat_timeout_s
        Silence [s] after which the far end drops to 0 A.
    """

    #: Name of the daemon thread :meth:`start` runs the loop in.
    thread_name = "fake-board"
    #: The board runs the application's model of the seat (:class:`hal.BackendContext`).
    simulates_seat = True

    def __init__(self, context: BackendContext, log: EventLog, heartbeat_timeout_s: float) -> None:
        self.period_s = context.limits.period_s
        self.log = log
        self.amplifier = OPA549(
            context.section("amplifier", AmplifierSettings), context.limits.i_max_a
        )
        self.far = FarEnd.for_context(context, log, heartbeat_timeout_s)
        self.pacer = Pacer(self.period_s)
        self.stop_event = threading.Event()
        self.superseded = 0
        self.seq = 0
        self._thread: threading.Thread | None = None
        self.summary: dict[str, Any] | None = None

    @abstractmethod
    def receive(self, now: float) -> None:
        """Drain the wire; the newest valid setpoint reaches the far end."""

    @abstractmethod
    def send_frames(self) -> None:
        """Send the frames of the seat as it is now."""

    def start_fields(self) -> dict[str, Any]:
        """What the ``start`` event says about the wire, besides the period."""
        return {}

    @abstractmethod
    def link_counts(self) -> dict[str, Any]:
        """The wire's counts for the summary (rejects, superseded, send failures)."""

    def run(self, duration_s: float | None = None) -> dict[str, Any]:
        """Pace at 1 kHz until ``duration_s`` or :attr:`stop_event`; returns the summary."""
        start = self.pacer.start()
        self.log.emit("start", start, period_s=self.period_s, **self.start_fields(),
                      heartbeat_timeout_s=self.far.heartbeat_timeout_s)  # fmt: skip
        self.send_frames()
        end = None if duration_s is None else start + duration_s
        while not self.stop_event.is_set():
            now = self.pacer.wait()
            if end is not None and now >= end:
                break
            self.receive(now)
            self.far.advance(now)
            self.send_frames()
        self.summary = self.far.summary(
            **self.link_counts(),
            skipped_slots=self.pacer.skipped_slots,
            max_late_s=self.pacer.max_late_s,
            duration_s=time.monotonic() - start,
        )
        self.log.emit("summary", time.monotonic(), **self.summary)
        self.log.flush()
        return self.summary

    def start(self) -> None:
        """Run in a daemon thread."""
        self._thread = threading.Thread(target=self.run, name=self.thread_name, daemon=True)
        self._thread.start()

    def stop(self, timeout_s: float = 5.0) -> dict[str, Any] | None:
        """Stop the thread; returns the summary."""
        self.stop_event.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
        return self.summary
