"""Ports and backends: the small abstract core every driver implements."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar, Self

from hal.context import BackendContext
from hal.resource import Resource
from hal.sample import Sample


@dataclass(frozen=True, slots=True)
class AmplifierStatus:
    """What the amplifier side reports back."""

    enabled: bool
    thermal_fault: bool = False
    fault: bool = False
    measured_a: float = float("nan")


class SensorPort(ABC):
    """Where samples come from."""

    @abstractmethod
    def read(self, timeout_s: float) -> Sample | None:
        """Return the next fresh sample, or ``None`` if none arrived within ``timeout_s``.

        A sample is returned at most once: a port never hands out a stale sample twice.
        """

    def discard_pending(self, limit: int = 100_000) -> int:
        """Throw away every sample that has already arrived (after the host stalled).

        Whatever queued while the host was not running (a socket's backlog, a CAN
        receive queue, a serial buffer) describes a seat of the past. The default reads
        without waiting until nothing is left, which works for every port; a driver with
        a cheaper way may override it.

        Parameters
        ----------
        limit
            Most samples to read: a far end that floods faster than they can be read
            cannot hold the caller here.

        Returns
        -------
        int
            Samples discarded.
        """
        discarded = 0
        while discarded < limit and self.read(0.0) is not None:
            discarded += 1
        return discarded


class CurrentPort(ABC):
    """Where current setpoints go (the amplifier driver)."""

    @abstractmethod
    def write(self, current_a: float) -> None:
        """Command ``current_a`` [A]; the caller has already clamped it to [0, I_max]."""

    @abstractmethod
    def enable(self) -> None:
        """Enable the amplifier output stage."""

    @abstractmethod
    def safe(self) -> None:
        """Write 0 A and disable the amplifier; must work in any state, idempotent."""

    @abstractmethod
    def status(self) -> AmplifierStatus:
        """Latest amplifier status."""


class Backend(Resource):
    """Owns one :class:`SensorPort` and one :class:`CurrentPort`.

    Lifecycle: construct (configure) -> :meth:`open` -> use -> :meth:`close`. ``close``
    always leaves the amplifier safe, whatever happened before.
    """

    #: Registry name, set by subclasses.
    name: str = ""
    #: The settings sections the backend reads, by name (``backend.<name>`` in the
    #: application's configuration; :mod:`hal.settings`). Backends may share a section.
    settings: ClassVar[Mapping[str, type]] = {}
    #: Whether the backend runs the application's model of the seat
    #: (:attr:`hal.BackendContext.seat`).
    simulates_seat: ClassVar[bool] = False

    @classmethod
    @abstractmethod
    def from_context(cls, context: BackendContext, **options: Any) -> Self:
        """Build the backend from what the application hands it.

        Parameters
        ----------
        context
            The host's limits, the pacing, the backend's built settings sections and,
            when :attr:`simulates_seat`, the model of the seat.
        **options
            Backend-specific extras a caller may pass (tests, studies).
        """

    @property
    @abstractmethod
    def sensors(self) -> SensorPort:
        """The sensor port."""

    @property
    @abstractmethod
    def current(self) -> CurrentPort:
        """The current (amplifier) port."""

    @abstractmethod
    def open(self) -> None:
        """Open the link; raise :class:`hal.HalConnectionError` if it cannot be opened."""

    @abstractmethod
    def close(self) -> None:
        """Make the amplifier safe through the driver, then release the link."""

    def counters(self) -> dict[str, int]:
        """Diagnostic counters (rejected packets by reason, bus errors, ...)."""
        return {}

    def report_host_state(self, safe: bool, trips: int) -> None:
        """Told before each write whether the host's watchdog holds the safe state and how
        many trips it has counted; links whose command carries them (the UDP command
        packet's flags and trips fields) keep them for the next write. While ``safe`` a
        backend holds the amplifier's E/S low (every built-in one does), until it clears."""
