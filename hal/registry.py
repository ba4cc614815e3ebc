"""Backends found by name: built-ins plus the ``seatctl.backends`` entry-point group.

Modules are imported only when their backend is asked for, so a rig without python-can
installed can still run the UDP link (python-can's interface registry works the same way).
"""

from __future__ import annotations

import importlib
from importlib.metadata import entry_points

from hal.backend import Backend
from hal.errors import HalConfigurationError

#: name -> (module, class) of the backends that ship with seatctl.
BUILTIN_BACKENDS: dict[str, tuple[str, str]] = {
    "sim": ("drivers.sim", "SimBackend"),
    "udp": ("drivers.udp", "UdpBackend"),
    "can": ("drivers.can", "CanBackend"),
    "serial": ("drivers.serial_board", "SerialBackend"),
}

ENTRY_POINT_GROUP = "seatctl.backends"


def _plugin_names() -> dict[str, str]:
    return {ep.name: ep.value for ep in entry_points(group=ENTRY_POINT_GROUP)}


def available_backends() -> list[str]:
    """Names of every backend that can be asked for."""
    return sorted(set(BUILTIN_BACKENDS) | set(_plugin_names()))


def backend_class(name: str) -> type[Backend]:
    """The backend class registered under ``name``, imported now.

    Raises
    ------
    HalConfigurationError
        For an unknown name (the message lists the valid ones) or a plugin that does not
        load or is not a :class:`Backend`.
    """
    if name in BUILTIN_BACKENDS:
        module_name, class_name = BUILTIN_BACKENDS[name]
    else:
        plugins = _plugin_names()
        if name not in plugins:
            valid = ", ".join(available_backends())
            raise HalConfigurationError(f"unknown backend '{name}' (valid: {valid})")
        module_name, _, class_name = plugins[name].partition(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise HalConfigurationError(f"backend '{name}' cannot be loaded: {exc}") from exc
    cls = getattr(module, class_name, None)
    if not (isinstance(cls, type) and issubclass(cls, Backend)):
        raise HalConfigurationError(
            f"backend '{name}' ({module_name}:{class_name}) is not a Backend"
        )
    return cls
