"""The amplifier board's CAN messages, as described by ``drivers/seatctl.dbc``.

Three messages, all 8 bytes, standard identifiers, encoded and decoded with cantools so
that the DBC file is the single definition a CAN tool, the board firmware and this code
share:

``SEAT_SETPOINT`` (0x100, host -> board, every tick)
    ``CurrentSetpoint`` (1 mA/bit, 0..2 A), ``AmpVolts`` (OPA549 input, 1 mV/bit),
    ``Enable`` (E/S), ``HostSafe``, ``AliveCounter`` (4 bit).
``SEAT_BOARD_STATUS`` (0x101, board -> host, every tick)
    ``MeasuredCurrent``, ``ThermalFlag``, ``AmpEnabled``, ``HeartbeatTimeout``, ``Faults``,
    ``AliveCounter``.
``SEAT_SENSORS`` (0x102, board -> host, every tick)
    ``AccSeat``, ``AccBase`` (2 mm/s^2 per bit), ``RelDisp`` (5 um per bit), ``Seq`` (16 bit).

Bus load at 1 kHz: three 8-byte standard frames of at most 135 bits each (with worst-case
bit stuffing) are 405 kbit/s, 41 % of a 1 Mbit/s bus; at 500 kbit/s it would be 81 %,
too close to the limit for a control loop, hence the 1 Mbit/s default.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import cast

import cantools
from cantools.database.can import Database, Message

from hal import HalConfigurationError

SETPOINT = "SEAT_SETPOINT"
BOARD_STATUS = "SEAT_BOARD_STATUS"
SENSORS = "SEAT_SENSORS"

#: ``Faults`` bits of the board status.
FAULT_OVERCURRENT = 1 << 0
FAULT_SUPPLY = 1 << 1
FAULT_SENSOR = 1 << 2

#: SocketCAN error-frame class bit for bus-off (linux/can/error.h, CAN_ERR_BUSOFF).
CAN_ERR_BUSOFF = 0x40

#: The board's DBC file, shipped beside this module.
DEFAULT_DBC = Path(__file__).resolve().parent / "seatctl.dbc"


@dataclass(frozen=True, slots=True)
class Setpoint:
    """Decoded ``SEAT_SETPOINT``."""

    current_a: float
    amp_volts: float
    enable: bool
    host_safe: bool
    alive: int


@dataclass(frozen=True, slots=True)
class BoardStatus:
    """Decoded ``SEAT_BOARD_STATUS``."""

    measured_a: float
    thermal: bool
    amp_enabled: bool
    heartbeat_timeout: bool
    faults: int
    alive: int


@dataclass(frozen=True, slots=True)
class SensorFrame:
    """Decoded ``SEAT_SENSORS`` (16-bit ``seq``)."""

    acc_seat: float
    acc_base: float
    rel_disp: float
    seq: int


def _decode(message: Message, data: bytes) -> Mapping[str, float]:
    # decode_choices=False: every signal comes back as a number, never a named value.
    return cast(Mapping[str, float], message.decode(data, decode_choices=False))


class BoardCodec:
    """The three messages of the DBC file, encoded and decoded with their scaling.

    Parameters
    ----------
    dbc
        Path of the DBC file; empty or None loads the packaged ``drivers/seatctl.dbc``.

    Raises
    ------
    HalConfigurationError
        When the file cannot be read or lacks one of the messages.
    """

    def __init__(self, dbc: str | Path | None = None) -> None:
        path = Path(dbc) if dbc else DEFAULT_DBC
        try:
            db = cantools.database.load_file(str(path))
        except (OSError, cantools.database.UnsupportedDatabaseFormatError) as exc:
            raise HalConfigurationError(f"backend.can.dbc: cannot load {path}: {exc}") from exc
        if not isinstance(db, Database):
            raise HalConfigurationError(f"backend.can.dbc: {path} is not a CAN database")
        try:
            self.setpoint: Message = db.get_message_by_name(SETPOINT)
            self.status: Message = db.get_message_by_name(BOARD_STATUS)
            self.sensors: Message = db.get_message_by_name(SENSORS)
        except KeyError as exc:
            raise HalConfigurationError(
                f"backend.can.dbc: {path} lacks message {exc.args[0]}"
            ) from exc
        self.path = path
        self.setpoint_id = self.setpoint.frame_id
        self.status_id = self.status.frame_id
        self.sensors_id = self.sensors.frame_id
        self._sensor_limits = {
            s.name: (float(s.minimum), float(s.maximum))
            for s in self.sensors.signals
            if s.minimum is not None and s.maximum is not None
        }

    def signal_range(self, message: Message, name: str) -> tuple[float, float]:
        """``(minimum, maximum)`` of a signal as the DBC declares it."""
        sig = message.get_signal_by_name(name)
        lo = -math.inf if sig.minimum is None else float(sig.minimum)
        hi = math.inf if sig.maximum is None else float(sig.maximum)
        return lo, hi

    def encode_setpoint(self, p: Setpoint) -> bytes:
        """Encode with the DBC's scaling; values outside its limits raise ``EncodeError``."""
        return bytes(
            self.setpoint.encode(
                {
                    "CurrentSetpoint": p.current_a,
                    "AmpVolts": p.amp_volts,
                    "Enable": int(p.enable),
                    "HostSafe": int(p.host_safe),
                    "AliveCounter": p.alive & 0xF,
                }
            )
        )

    def decode_setpoint(self, data: bytes) -> Setpoint:
        """Decode; raises ``DecodeError`` (or ``ValueError``) on a malformed payload."""
        v = _decode(self.setpoint, data)
        return Setpoint(
            float(v["CurrentSetpoint"]),
            float(v["AmpVolts"]),
            bool(v["Enable"]),
            bool(v["HostSafe"]),
            int(v["AliveCounter"]),
        )

    def encode_status(self, s: BoardStatus) -> bytes:
        """Encode a board status frame."""
        return bytes(
            self.status.encode(
                {
                    "MeasuredCurrent": s.measured_a,
                    "ThermalFlag": int(s.thermal),
                    "AmpEnabled": int(s.amp_enabled),
                    "HeartbeatTimeout": int(s.heartbeat_timeout),
                    "Faults": s.faults,
                    "AliveCounter": s.alive & 0xF,
                }
            )
        )

    def decode_status(self, data: bytes) -> BoardStatus:
        """Decode a board status frame."""
        v = _decode(self.status, data)
        return BoardStatus(
            float(v["MeasuredCurrent"]),
            bool(v["ThermalFlag"]),
            bool(v["AmpEnabled"]),
            bool(v["HeartbeatTimeout"]),
            int(v["Faults"]),
            int(v["AliveCounter"]),
        )

    def encode_sensors(self, f: SensorFrame) -> bytes:
        """Encode a sensor frame; channels beyond the DBC range saturate, as an ADC does."""
        values = {"AccSeat": f.acc_seat, "AccBase": f.acc_base, "RelDisp": f.rel_disp}
        for name, value in values.items():
            lo, hi = self._sensor_limits[name]
            values[name] = min(max(value, lo), hi)
        return bytes(self.sensors.encode({**values, "Seq": f.seq & 0xFFFF}))

    def decode_sensors(self, data: bytes) -> SensorFrame:
        """Decode a sensor frame."""
        v = _decode(self.sensors, data)
        return SensorFrame(
            float(v["AccSeat"]), float(v["AccBase"]), float(v["RelDisp"]), int(v["Seq"])
        )
