"""The hardware abstraction contract: samples, ports, backends, settings, errors, registry.

Depends on nothing of seatctl's: drivers implement it, the runtime consumes it.
"""

from hal.backend import AmplifierStatus, Backend, CurrentPort, SensorPort
from hal.context import BackendContext, SeatModel
from hal.errors import (
    HalConfigurationError,
    HalConnectionError,
    HalError,
    HalProtocolError,
    HalTimeoutError,
)
from hal.limits import I_MAX_HARD_LIMIT_A
from hal.peer import FakePeer
from hal.registry import available_backends, backend_class, backend_settings, fake_peer_class
from hal.resource import Resource
from hal.sample import Sample, SampleStatus
from hal.settings import HostLimits, SettingsError, setting, settings_section

__all__ = [
    "I_MAX_HARD_LIMIT_A",
    "AmplifierStatus",
    "Backend",
    "BackendContext",
    "CurrentPort",
    "FakePeer",
    "HalConfigurationError",
    "HalConnectionError",
    "HalError",
    "HalProtocolError",
    "HalTimeoutError",
    "HostLimits",
    "Resource",
    "Sample",
    "SampleStatus",
    "SeatModel",
    "SensorPort",
    "SettingsError",
    "available_backends",
    "backend_class",
    "backend_settings",
    "fake_peer_class",
    "setting",
    "settings_section",
]
