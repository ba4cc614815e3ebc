"""The settings of the ``udp`` backend: ``backend.udp`` and ``backend.amplifier``.

A module of its own, importing no socket code, so that composing the configuration
(:func:`hal.registry.backend_settings`) stays cheap.
"""

from __future__ import annotations

from collections.abc import Mapping

from drivers.opa549 import AmplifierSettings
from hal.settings import setting, settings_section


@settings_section
class UdpSettings:
    """``backend.udp``: the UDP link to a Speedgoat target (docs/design.md 10)."""

    bind: str = setting("127.0.0.1:25001", doc="host:port this daemon listens on")
    peer: str = setting("127.0.0.1:25000", doc="host:port of the target; nobody else is heard")
    auth_key_file: str = setting(
        "", doc="file holding the link's HMAC key (owner-only, >= 16 bytes); empty = no auth"
    )


#: The sections :class:`drivers.udp.UdpBackend` reads.
UDP_SETTINGS: Mapping[str, type] = {"udp": UdpSettings, "amplifier": AmplifierSettings}
