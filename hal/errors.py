"""One exception hierarchy for everything that talks to hardware."""

from __future__ import annotations


class HalError(Exception):
    """Base of every hardware-layer error."""


class HalConfigurationError(HalError):
    """A backend was asked for with settings it cannot use (bad address, unknown name)."""


class HalConnectionError(HalError):
    """The link to the hardware could not be opened or was lost (bus-off, port gone)."""


class HalTimeoutError(HalError):
    """The hardware did not answer in time."""


class HalProtocolError(HalError):
    """The far end sent something that breaks the protocol."""
