"""The settings of the ``can`` backend: ``backend.can`` and ``backend.amplifier``.

A module of its own so that composing the configuration imports neither python-can nor
cantools.
"""

from __future__ import annotations

from collections.abc import Mapping

from drivers.opa549 import AmplifierSettings
from hal.settings import setting, settings_section


@settings_section
class CanSettings:
    """``backend.can``: the amplifier board on CAN (docs/design.md 10)."""

    interface: str = setting("virtual", doc="python-can interface name (socketcan, virtual, ...)")
    channel: str = setting("seatctl0")
    bitrate: int = setting(1000000, lo=10000, hi=8000000)
    dbc: str = setting("", doc="DBC file; empty = the packaged drivers/seatctl.dbc")
    host: str = setting("127.0.0.1", doc="socketcand server host (interface socketcand only)")
    port: int = setting(29536, lo=1, hi=65535, doc="socketcand server port (socketcand only)")
    send_timeout_s: float = setting(
        0.001, lo=0.0, hi=0.1, doc="setpoint send timeout; a late frame faults the link"
    )


#: The sections :class:`drivers.can.CanBackend` reads.
CAN_SETTINGS: Mapping[str, type] = {"can": CanSettings, "amplifier": AmplifierSettings}
