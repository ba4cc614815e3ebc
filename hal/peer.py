"""A fake far end: what stands in for the hardware when there is none (commissioning, tests).

The application runs one by transport name (``seatctl fake-target``) through
:func:`hal.registry.fake_peer_class`, never by importing it: it builds the peer from a
:class:`hal.BackendContext` (with the seat model, which the peer simulates), opens it,
runs it until a duration ends or :meth:`FakePeer.request_stop` is called, and closes it.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from typing import IO, Any, ClassVar, Self

from hal.context import BackendContext


class FakePeer(ABC):
    """The far end of one transport, running the simulated seat behind its protocol."""

    #: The settings sections the peer reads (those of the backend it answers).
    settings: ClassVar[Mapping[str, type]] = {}
    #: A fake far end runs the application's model of the seat.
    simulates_seat: ClassVar[bool] = True

    @classmethod
    @abstractmethod
    def from_context(
        cls,
        context: BackendContext,
        log_stream: IO[str],
        *,
        bind: str | None = None,
        peer: str | None = None,
        thermal_at_s: float | None = None,
        **options: Any,
    ) -> Self:
        """Build the peer.

        Parameters
        ----------
        context
            The settings and the seat model (``context.seat``) it runs.
        log_stream
            Where it writes its JSON-lines record of what it applied.
        bind, peer
            Addresses that override its settings (``host:port``), where it has them.
        thermal_at_s
            Raise the amplifier's thermal flag this long after the start (a drill).
        **options
            Peer-specific options a registered fake may take (the built-ins take none).

        Raises
        ------
        hal.HalConfigurationError
            On an address or setting it cannot use.
        """

    @property
    @abstractmethod
    def description(self) -> str:
        """One line saying where it listens and whom it answers."""

    @abstractmethod
    def open(self) -> object:
        """Acquire the transport (bind the socket, open the bus)."""

    @abstractmethod
    def run(self, duration_s: float | None) -> object:
        """Serve until ``duration_s`` has passed (``None``: until :meth:`request_stop`),
        then write the final summary to the log."""

    @abstractmethod
    def request_stop(self) -> None:
        """Ask :meth:`run` to end; safe from a signal handler."""

    @abstractmethod
    def close(self) -> None:
        """Release the transport."""

    def on_log_failure(self) -> None:
        """Called when the log stream stops taking lines: a peer whose record of what it
        applied is lost must not go on unseen, so the default stops it."""
        self.request_stop()
