"""What every fake far end does, whatever its protocol (docs/design.md 8, far-end safety).

:class:`FarEnd` is the amplifier and the seat at the far end of a link: it takes the
newest valid command, drops to 0 A when no command has arrived for
``heartbeat_timeout_s`` (50 ms), honours the enable line, models the OPA549's thermal
shutdown (set by a test or a drill), advances :class:`drivers.sim.SimulatedSeat` one
tick, and logs what it applied. The log is the evidence: tests read the current that
reached the "hardware" from it, never from the host.

Log events (dicts, optionally written as JSON lines), all with ``t`` on
``time.monotonic`` (system-wide on Linux, so a test can compare them with its own clock):

``applied``
    The applied current changed: ``current_a`` and ``cause`` (``command``, ``heartbeat``,
    ``disabled``, ``thermal``, ``no_command``). A host that disabled the amplifier before
    it fell silent (a safe stop) leaves ``disabled`` as the last cause: the heartbeat
    timeout that follows changes nothing that is applied, and is logged only as a
    ``heartbeat_timeout`` event.
``heartbeat_timeout``
    No command for ``heartbeat_timeout_s``: ``last_command_t``, ``silence_s``.

The seat itself does not start moving until the first command has arrived (the platform
waits for the controller, as on a rig), so a fake started long before its host still
runs the case from its beginning.
``thermal``
    The thermal flag was set or cleared: ``active``.
``summary``
    Once at the end: counts, timing and the last command time.
"""

from __future__ import annotations

import json
import math
import threading
import time
from typing import IO, Any

from drivers.sim import SimulatedSeat
from hal import BackendContext, SampleStatus

#: The far end's heartbeat: 0 A when no command has arrived for this long (docs/design.md 8).
HEARTBEAT_TIMEOUT_S = 0.050


class EventLog:
    """Events kept in memory and, if given a stream, written to it as JSON lines.

    Parameters
    ----------
    stream
        Text stream for JSON lines, or None.
    flush_interval_s
        Lines are flushed at least this often (and at every non-``applied`` event), so a
        reader sees a heartbeat or a summary as soon as it happens without a flush per
        tick in closed loop.
    keep
        Keep the events in :attr:`events` (in-process fakes; a long CLI run does not).
    """

    def __init__(
        self, stream: IO[str] | None = None, flush_interval_s: float = 0.1, keep: bool = True
    ) -> None:
        self.stream = stream
        self.flush_interval_s = flush_interval_s
        self.keep = keep
        self.events: list[dict[str, Any]] = []
        self._last_flush = time.monotonic()
        self._pending = False
        self._lock = threading.Lock()

    def emit(self, event: str, t: float, **fields: Any) -> None:
        """Record one event at monotonic time ``t``."""
        record: dict[str, Any] = {"event": event, "t": t, **fields}
        with self._lock:
            if self.keep:
                self.events.append(record)
            if self.stream is not None:
                self.stream.write(json.dumps(record) + "\n")
                self._pending = True
                if event != "applied" or t - self._last_flush >= self.flush_interval_s:
                    self._flush_locked(t)

    def flush_due(self, now: float) -> None:
        """Flush lines that have waited ``flush_interval_s``, called once per tick.

        Without it the last change of a steady current stayed in the buffer until the next
        event, which a steady run may never have: a reader then waited for ever for a
        line that had happened.
        """
        if self._pending and now - self._last_flush >= self.flush_interval_s:
            with self._lock:
                self._flush_locked(now)

    def _flush_locked(self, now: float) -> None:
        if self.stream is not None:
            self.stream.flush()
        self._pending = False
        self._last_flush = now

    def flush(self) -> None:
        """Flush the stream."""
        with self._lock:
            if self.stream is not None:
                self.stream.flush()

    def of(self, event: str) -> list[dict[str, Any]]:
        """The kept events named ``event``."""
        with self._lock:
            return [e for e in self.events if e["event"] == event]


class FarEnd:
    """The amplifier and the seat behind a fake link.

    Parameters
    ----------
    seat
        The simulated seat (the same one the ``sim`` backend runs).
    log
        Where applied currents and heartbeat events go.
    heartbeat_timeout_s
        Silence after which the output drops to 0 A.
    """

    def __init__(
        self, seat: SimulatedSeat, log: EventLog, heartbeat_timeout_s: float = HEARTBEAT_TIMEOUT_S
    ) -> None:
        self.seat = seat
        self.log = log
        self.heartbeat_timeout_s = heartbeat_timeout_s
        self.command_a = 0.0
        self.enabled = False
        self.thermal = False
        self.last_command_t: float | None = None
        self.applied_a = 0.0
        self.cause = "no_command"
        self.timed_out = False
        self.commands = 0
        self.heartbeat_timeouts = 0
        self.ticks = 0
        self.max_applied_a = 0.0

    @classmethod
    def for_context(
        cls,
        context: BackendContext,
        log: EventLog,
        heartbeat_timeout_s: float = HEARTBEAT_TIMEOUT_S,
    ) -> FarEnd:
        """A far end running the seat model of ``context`` at its period.

        The seat's numba kernels are compiled (or loaded from cache) here, on a throwaway
        seat, so the first paced tick is not seconds late.
        """
        model, period_s = context.seat_model(), context.limits.period_s
        warm = SimulatedSeat(model, period_s, rest_ticks=0)
        for _ in range(2):
            warm.measure()
            warm.apply(0.0)
        return cls(SimulatedSeat(model, period_s, repeat=True), log, heartbeat_timeout_s)

    def command(self, current_a: float, enabled: bool, now: float) -> None:
        """A valid command arrived at ``now``; the newest one wins at the next tick."""
        self.command_a = current_a
        self.enabled = enabled
        self.last_command_t = now
        self.commands += 1
        self.timed_out = False

    def set_thermal(self, active: bool, now: float | None = None) -> None:
        """Raise or clear the amplifier's thermal-shutdown flag (a drill or a test)."""
        if active != self.thermal:
            self.thermal = active
            self.log.emit("thermal", time.monotonic() if now is None else now, active=active)

    @property
    def status_bits(self) -> int:
        """:class:`hal.SampleStatus` bits describing the far end now."""
        bits = 0
        if self.thermal:
            bits |= SampleStatus.AMPLIFIER_THERMAL
        if not (self.enabled and not self.timed_out):
            bits |= SampleStatus.AMPLIFIER_DISABLED
        if self.timed_out or self.last_command_t is None:
            bits |= SampleStatus.FAR_END_SAFE
        return int(bits)

    def _decide(self, now: float) -> tuple[float, str]:
        last = self.last_command_t
        if last is None:
            return 0.0, "no_command"
        if now - last > self.heartbeat_timeout_s:
            if not self.timed_out:
                self.timed_out = True
                self.heartbeat_timeouts += 1
                self.log.emit("heartbeat_timeout", now, last_command_t=last, silence_s=now - last)
            # The host's last word was E/S low: the amplifier was off before the silence.
            return 0.0, "heartbeat" if self.enabled else "disabled"
        if self.thermal:
            return 0.0, "thermal"
        if not self.enabled:
            return 0.0, "disabled"
        current = self.command_a
        # A NaN reaching the coil driver would poison the plant; a real DAC cannot output
        # one either. Negative currents are not something this single-quadrant stage does.
        if not math.isfinite(current) or current < 0.0:
            current = 0.0
        return current, "command"

    def advance(self, now: float) -> float:
        """Apply the current decided at ``now`` for one tick; returns it [A]."""
        current, cause = self._decide(now)
        if current != self.applied_a or (cause != self.cause and cause != "command"):
            self.log.emit("applied", now, current_a=current, cause=cause)
        self.log.flush_due(now)
        self.applied_a = current
        self.cause = cause
        if current > self.max_applied_a:
            self.max_applied_a = current
        # The platform waits for the host: until the first command the seat stays at
        # power-up (tick 0, at rest), so the host's activation window lines up with the
        # seat's rest window exactly as in the virtual-clock simulation, however long
        # after the fake the host was started.
        if self.last_command_t is not None:
            self.seat.apply(current)
            self.ticks += 1
        return current

    def measure(self) -> tuple[float, float, float, float]:
        """``(acc_seat, acc_base, rel_disp, i_meas)`` of the seat now."""
        return self.seat.measure()

    def summary(self, **extra: Any) -> dict[str, Any]:
        """Counts and times for the final ``summary`` event."""
        return {
            "ticks": self.ticks,
            "commands": self.commands,
            "heartbeat_timeouts": self.heartbeat_timeouts,
            "last_command_t": self.last_command_t,
            "applied_a": self.applied_a,
            "max_applied_a": self.max_applied_a,
            **extra,
        }
