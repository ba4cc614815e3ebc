"""What the application hands a backend when it opens it (:meth:`hal.Backend.from_context`).

A driver imports nothing of the application: the host's limits, the pacing, the built
settings sections the backend declared, and, for backends that simulate the seat, the
application's model of it, all reach the driver here.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, TypeVar

from hal.errors import HalConfigurationError
from hal.settings import HostLimits

T = TypeVar("T")


@dataclass(frozen=True, slots=True)
class SeatModel:
    """The application's model of the seat, for backends that simulate it (``sim``, fakes).

    hal does not look inside: the fields are what the application's plant kernels take.

    Attributes
    ----------
    plant
        Plant parameters at the control period.
    sensors
        Sensor-model parameters (noise, bias, quantisation).
    noise_seed
        Seed of the sensor noise.
    motion
        Base motion sampled at the control period; ``motion.zdd`` is the base
        acceleration [m/s^2] per tick.
    rest_ticks
        Ticks at rest before the platform starts (the host's offset window).
    """

    plant: Any
    sensors: Any
    noise_seed: int
    motion: Any
    rest_ticks: int


@dataclass(frozen=True, slots=True)
class BackendContext:
    """Everything a backend gets from the application.

    Attributes
    ----------
    limits
        The control period and the watchdog's current limit.
    pacing
        ``"clock"`` or ``"input"``: who paces the loop.
    sections
        The backend's settings sections by name, built and validated.
    seat
        The model of the seat, when the backend simulates it.
    """

    limits: HostLimits
    pacing: str = "clock"
    sections: Mapping[str, Any] = field(default_factory=dict)
    seat: SeatModel | None = None

    def section(self, name: str, kind: type[T]) -> T:
        """The settings section ``name``, which must be a ``kind``.

        Raises
        ------
        HalConfigurationError
            When the application did not provide it.
        """
        value = self.sections.get(name)
        if not isinstance(value, kind):
            raise HalConfigurationError(
                f"backend.{name}: the application provided no {kind.__name__} section"
            )
        return value

    def seat_model(self) -> SeatModel:
        """The model of the seat (raises :class:`HalConfigurationError` without one)."""
        if self.seat is None:
            raise HalConfigurationError("this backend simulates the seat: it needs a SeatModel")
        return self.seat
