"""The hardware abstraction contract: samples, ports, backends, errors and the registry.

Depends on nothing of seatctl's: drivers implement it, the runtime consumes it.
"""

from hal.backend import AmplifierStatus, Backend, CurrentPort, SensorPort
from hal.errors import (
    HalConfigurationError,
    HalConnectionError,
    HalError,
    HalProtocolError,
    HalTimeoutError,
)
from hal.registry import available_backends, backend_class
from hal.resource import Resource
from hal.sample import Sample, SampleStatus

__all__ = [
    "AmplifierStatus",
    "Backend",
    "CurrentPort",
    "HalConfigurationError",
    "HalConnectionError",
    "HalError",
    "HalProtocolError",
    "HalTimeoutError",
    "Resource",
    "Sample",
    "SampleStatus",
    "SensorPort",
    "available_backends",
    "backend_class",
]
