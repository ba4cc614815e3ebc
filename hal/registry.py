"""Backends found by name: built-ins plus the ``seatctl.backends`` entry-point group.

Modules are imported only when their backend is asked for, so a rig without python-can
installed can still run the UDP link (python-can's interface registry works the same way).
A backend's settings sections (:attr:`hal.Backend.settings`) are found the same way; for
the built-ins they come from a light module, so composing the configuration never
imports a transport library. The fake far ends that stand in for the hardware
(:class:`hal.FakePeer`) have a registry of their own, ``seatctl.fake_peers``.
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from importlib.metadata import entry_points
from typing import Any

from hal.backend import Backend
from hal.errors import HalConfigurationError
from hal.peer import FakePeer

#: name -> (module, class) of the backends that ship with seatctl.
BUILTIN_BACKENDS: dict[str, tuple[str, str]] = {
    "sim": ("drivers.sim", "SimBackend"),
    "udp": ("drivers.udp", "UdpBackend"),
    "can": ("drivers.can", "CanBackend"),
    "serial": ("drivers.serial_board", "SerialBackend"),
}

#: name -> (module, attribute) of the built-ins' settings, the very mapping their class
#: holds as ``settings``, in modules that import no transport library.
BUILTIN_SETTINGS: dict[str, tuple[str, str]] = {
    "sim": ("hal.settings", "NO_SETTINGS"),
    "udp": ("drivers.udp_settings", "UDP_SETTINGS"),
    "can": ("drivers.can_settings", "CAN_SETTINGS"),
    "serial": ("drivers.serial_settings", "SERIAL_SETTINGS"),
}

#: name -> (module, class) of the fake far ends that ship with seatctl.
BUILTIN_FAKE_PEERS: dict[str, tuple[str, str]] = {
    "udp": ("drivers.fakes.target", "FakeTarget"),
}

ENTRY_POINT_GROUP = "seatctl.backends"
FAKE_PEER_GROUP = "seatctl.fake_peers"


def _plugin_names(group: str = ENTRY_POINT_GROUP) -> dict[str, str]:
    return {ep.name: ep.value for ep in entry_points(group=group)}


def available_backends() -> list[str]:
    """Names of every backend that can be asked for."""
    return sorted(set(BUILTIN_BACKENDS) | set(_plugin_names()))


def _load(kind: str, name: str, module_name: str, attr: str) -> Any:
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise HalConfigurationError(f"{kind} '{name}' cannot be loaded: {exc}") from exc
    return getattr(module, attr, None)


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
    cls = _load("backend", name, module_name, class_name)
    if not (isinstance(cls, type) and issubclass(cls, Backend)):
        raise HalConfigurationError(
            f"backend '{name}' ({module_name}:{class_name}) is not a Backend"
        )
    return cls


def backend_settings(name: str) -> Mapping[str, type]:
    """The settings sections of the backend ``name``, by section name.

    A built-in's come from its light settings module; a plugin's from its class (which
    imports the plugin's module).

    Raises
    ------
    HalConfigurationError
        As :func:`backend_class`, or when the declaration is not a mapping of classes.
    """
    if name in BUILTIN_SETTINGS:
        module_name, attr = BUILTIN_SETTINGS[name]
        sections = _load("backend", name, module_name, attr)
    else:
        sections = backend_class(name).settings
    if not (
        isinstance(sections, Mapping)
        and all(isinstance(k, str) and isinstance(v, type) for k, v in sections.items())
    ):
        raise HalConfigurationError(
            f"backend '{name}': its settings are not a mapping of section names to classes"
        )
    return sections


def all_settings(reserved: tuple[str, ...] = ("name",)) -> dict[str, type]:
    """Every section of every available backend, by section name.

    Backends may share a section (the amplifier behind every link) only by declaring the
    same class. A plugin that cannot be loaded contributes nothing here: asking for that
    backend reports why.

    Parameters
    ----------
    reserved
        Names the application uses itself under ``backend.`` (``backend.name``).

    Raises
    ------
    HalConfigurationError
        When two backends declare one section name with different classes, or a section
        takes a reserved name.
    """
    sections: dict[str, type] = {}
    owners: dict[str, str] = {}
    for name in available_backends():
        try:
            declared = backend_settings(name)
        except HalConfigurationError:
            if name in BUILTIN_BACKENDS:
                raise
            continue
        for section, cls in declared.items():
            if section in reserved:
                raise HalConfigurationError(
                    f"backend '{name}' declares a settings section '{section}', a name "
                    f"the application reserves ({', '.join(reserved)})"
                )
            if sections.setdefault(section, cls) is not cls:
                raise HalConfigurationError(
                    f"backends '{owners[section]}' and '{name}' declare different settings "
                    f"sections named '{section}'"
                )
            owners.setdefault(section, name)
    return sections


def fake_peer_class(name: str) -> type[FakePeer]:
    """The fake far end of the transport ``name`` (built-ins plus ``seatctl.fake_peers``).

    Raises
    ------
    HalConfigurationError
        For an unknown name (listing the valid ones) or a plugin that is not a FakePeer.
    """
    plugins = _plugin_names(FAKE_PEER_GROUP)
    if name in BUILTIN_FAKE_PEERS:
        module_name, class_name = BUILTIN_FAKE_PEERS[name]
    elif name in plugins:
        module_name, _, class_name = plugins[name].partition(":")
    else:
        valid = ", ".join(sorted(set(BUILTIN_FAKE_PEERS) | set(plugins)))
        raise HalConfigurationError(f"no fake far end for '{name}' (valid: {valid})")
    cls = _load("fake far end", name, module_name, class_name)
    if not (isinstance(cls, type) and issubclass(cls, FakePeer)):
        raise HalConfigurationError(
            f"fake far end '{name}' ({module_name}:{class_name}) is not a FakePeer"
        )
    return cls
