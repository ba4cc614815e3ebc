"""The settings of the ``serial`` backend: ``backend.serial`` and ``backend.amplifier``.

A module of its own so that composing the configuration imports no serial code.
"""

from __future__ import annotations

from collections.abc import Mapping

from drivers.opa549 import AmplifierSettings
from hal.settings import setting, settings_section


@settings_section
class SerialSettings:
    """``backend.serial``: the USB-serial DAC board (docs/design.md 10)."""

    port: str = setting("/dev/ttyUSB0")
    baudrate: int = setting(921600, lo=9600, hi=12000000)


#: The sections :class:`drivers.serial_board.SerialBackend` reads.
SERIAL_SETTINGS: Mapping[str, type] = {
    "serial": SerialSettings,
    "amplifier": AmplifierSettings,
}
