"""What the daemon hands a backend: its settings, the host's limits, the seat model.

Drivers import nothing of seatctl (:mod:`hal.context`); this is where the application's
configuration becomes the :class:`hal.BackendContext` a backend or a fake far end is
built from. Backends are found through the registry, never imported here.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from hal import Backend, BackendContext, HalConfigurationError, HostLimits, SeatModel
from hal.registry import backend_class
from seatctl.config import Config
from seatctl.errors import ConfigError
from seatctl.excitation import BaseMotion, make_excitation
from seatctl.kernels.control.estimator import offset_window_ticks
from seatctl.kernels.model.plant import plant_params
from seatctl.kernels.model.sensors import noise_seed, sensor_params


def host_limits(config: Config) -> HostLimits:
    """The control period and the watchdog's current limit of ``config``."""
    return HostLimits(period_s=config.runtime.period_s, i_max_a=config.watchdog.i_max_a)


def seat_model(config: Config, motion: BaseMotion | None = None) -> SeatModel:
    """The simulated seat of ``config``: plant and sensor parameters at the control
    period, the noise seed, the base motion (``motion``, or generated from
    ``excitation``) and the at-rest activation ticks of the estimator's offset window."""
    period_s = config.runtime.period_s
    return SeatModel(
        plant=plant_params(config.plant, period_s),
        sensors=sensor_params(config.sensors),
        noise_seed=noise_seed(config),
        motion=motion if motion is not None else make_excitation(config.excitation, period_s),
        rest_ticks=offset_window_ticks(config.estimator, period_s),
    )


def backend_context(
    config: Config, sections: Iterable[str] = (), *, with_seat: bool = False
) -> BackendContext:
    """The context a backend or fake far end is built from.

    Parameters
    ----------
    config
        The resolved configuration.
    sections
        Names of the ``backend.<section>`` settings to hand over (the backend's
        :attr:`hal.Backend.settings`).
    with_seat
        Include the seat model (for backends that simulate the seat, and the fakes).

    Raises
    ------
    ConfigError
        Keyed ``backend.<section>`` for a section no backend declares.
    """
    handed: dict[str, Any] = {}
    for name in sections:
        try:
            handed[name] = getattr(config.backend, name)
        except AttributeError as exc:
            raise ConfigError(f"backend.{name}", str(exc)) from exc
    return BackendContext(
        limits=host_limits(config),
        pacing=config.runtime.pacing,
        sections=handed,
        seat=seat_model(config) if with_seat else None,
    )


def context_for(cls: type, config: Config) -> BackendContext:
    """The context of ``cls``, a backend or fake far end class: the sections it declares
    (``settings``), and the seat model if it simulates the seat (``simulates_seat``)."""
    return backend_context(
        config, getattr(cls, "settings", {}), with_seat=bool(getattr(cls, "simulates_seat", False))
    )


def open_backend(config: Config, **options: Any) -> Backend:
    """Build the configured backend through the registry (never imported directly).

    Raises
    ------
    ConfigError
        Keyed ``backend.name`` for an unknown or unloadable backend.
    """
    try:
        cls = backend_class(config.backend.name)
    except HalConfigurationError as exc:
        raise ConfigError("backend.name", str(exc)) from exc
    return cls.from_context(context_for(cls, config), **options)
