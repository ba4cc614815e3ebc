"""What the backends that reach a far-end board over a transport share.

:class:`LinkBackend` holds what the CAN, serial and UDP backends keep alike: the
validated pacing, the fault counters, the host's watchdog state for the next setpoint,
the amplifier port, and the open transport (bus, port or socket). Each backend adds its
sensor port, its setpoint link and how it opens and closes the transport.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any, Generic, TypedDict, TypeVar

from drivers.opa549 import OPA549, AmplifierPort, AmplifierSettings
from drivers.pacing import check_pacing
from hal import Backend, BackendContext, HalConnectionError

T = TypeVar("T")


class AmplifierOptions(TypedDict):
    """The constructor arguments every link backend takes from the config."""

    pacing: str
    amplifier: OPA549
    i_max_a: float


class LinkBackend(Backend, Generic[T]):
    """A backend whose far end is reached over one transport ``T``.

    Parameters
    ----------
    pacing
        ``"input"`` or ``"clock"`` (:mod:`drivers.pacing`).
    counter_keys
        The names of the backend's counters, all starting at 0.
    """

    amplifier_port: AmplifierPort

    def __init__(self, pacing: str, counter_keys: Iterable[str]) -> None:
        self.pacing = check_pacing(pacing)
        self.counts: dict[str, int] = dict.fromkeys(counter_keys, 0)
        self.host_safe = False
        self.trips = 0
        self._transport: T | None = None

    @staticmethod
    def amplifier_options(context: BackendContext, options: Mapping[str, Any]) -> AmplifierOptions:
        """The host's pacing (``pacing=`` in ``options`` overrides it), the
        ``backend.amplifier`` section and the host's current limit."""
        i_max_a = context.limits.i_max_a
        return AmplifierOptions(
            pacing=str(options.get("pacing", context.pacing)),
            amplifier=OPA549(context.section("amplifier", AmplifierSettings), i_max_a),
            i_max_a=i_max_a,
        )

    @property
    def current(self) -> AmplifierPort:
        return self.amplifier_port

    @property
    def transport(self) -> T:
        """The open transport (raises :class:`HalConnectionError` when closed or lost)."""
        if self._transport is None:
            raise HalConnectionError(f"{self.name} backend is not open")
        return self._transport

    @property
    def transport_or_none(self) -> T | None:
        """The transport if open."""
        return self._transport

    def counters(self) -> dict[str, int]:
        """The backend's counters (its module docstring says what each counts), and the
        amplifier port's: ``amp_status_stale`` (the far-end status went missing) and
        ``amp_far_end_off`` (the far end did not follow E/S high), each counted per onset."""
        return {**self.counts, **self.amplifier_port.counts}

    def report_host_state(self, safe: bool, trips: int) -> None:
        """Kept for the next setpoint: ``safe`` as its host-safe flag, ``trips`` where
        the link carries them (the UDP command packet). While ``safe``, the amplifier port
        also holds E/S low."""
        self.host_safe = safe
        self.amplifier_port.host_safe = safe
        self.trips = trips
