"""seatctl: controller daemon, simulator and commissioning tool for MR-damper seat suspensions."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("seatctl")
except PackageNotFoundError:  # running from a source tree that was never installed
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
