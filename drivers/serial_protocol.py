"""The USB-serial DAC board's framed binary protocol (docs/design.md 10, ``opa549`` over serial).

Every frame: ``A5 5A`` sync, a type byte, a fixed-size little-endian payload, and a
CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF; ``binascii.crc_hqx``) over type and
payload, little-endian. The type fixes the length, so no length byte can be corrupted
into swallowing the next frame.

``SETPOINT`` (type 0x01, host -> board, 12 bytes)
    seq u16 | current_ma u16 | dac_mv i16 (OPA549 input) | flags u8 (bit 0 E/S enable,
    bit 1 host safe) | crc u16
``SENSORS`` (type 0x81, board -> host, 24 bytes)
    seq u16 | acc_seat f32 | acc_base f32 | rel_disp f32 | i_meas f32 |
    status u8 (:class:`hal.SampleStatus` bits) | crc u16

Baud rate. With 8N1 framing a byte costs 10 bit times. At 1 kHz the board sends
24 B x 10 bit x 1000/s = 240 000 bit/s and the host 12 x 10 x 1000 = 120 000 bit/s, each
on its own wire (the UART is full duplex), so the link needs more than 240 kBd. At the
default 921 600 Bd the sensor direction is loaded to 240 000 / 921 600 = 26 % and the
setpoint direction to 13 %; a sensor frame takes 24 x 10 / 921 600 = 0.26 ms on the wire.
460 800 Bd (52 %) would also do; 250 000 Bd (96 %) would not leave room for jitter.

:class:`FrameDecoder` resynchronises on the sync bytes after noise, a dropped byte or a
corrupted frame, counting what it threw away. It never raises on input.
"""

from __future__ import annotations

import binascii
import struct
from dataclasses import dataclass

SYNC = b"\xa5\x5a"
TYPE_SETPOINT = 0x01
TYPE_SENSORS = 0x81

FLAG_ENABLE = 1 << 0
FLAG_HOST_SAFE = 1 << 1

_SETPOINT = struct.Struct("<HHhB")
_SENSORS = struct.Struct("<HffffB")
_CRC = struct.Struct("<H")
_PAYLOAD = {TYPE_SETPOINT: _SETPOINT, TYPE_SENSORS: _SENSORS}
#: Whole frame length by type (sync + type + payload + CRC).
FRAME_SIZE = {kind: len(SYNC) + 1 + s.size + _CRC.size for kind, s in _PAYLOAD.items()}
_MAX_FRAME = max(FRAME_SIZE.values())

BITS_PER_BYTE_8N1 = 10


@dataclass(frozen=True, slots=True)
class SetpointFrame:
    """Host -> board."""

    seq: int
    current_ma: int
    dac_mv: int
    flags: int


@dataclass(frozen=True, slots=True)
class SensorsFrame:
    """Board -> host."""

    seq: int
    acc_seat: float
    acc_base: float
    rel_disp: float
    i_meas: float
    status: int


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE of ``data`` (check value of b"123456789" is 0x29B1)."""
    return binascii.crc_hqx(data, 0xFFFF)


def _frame(kind: int, payload: bytes) -> bytes:
    body = bytes((kind,)) + payload
    return SYNC + body + _CRC.pack(crc16(body))


def pack_setpoint(f: SetpointFrame) -> bytes:
    """The 12-byte frame for ``f``."""
    return _frame(TYPE_SETPOINT, _SETPOINT.pack(f.seq & 0xFFFF, f.current_ma, f.dac_mv, f.flags))


def pack_sensors(f: SensorsFrame) -> bytes:
    """The 24-byte frame for ``f``."""
    return _frame(
        TYPE_SENSORS,
        _SENSORS.pack(f.seq & 0xFFFF, f.acc_seat, f.acc_base, f.rel_disp, f.i_meas, f.status),
    )


def load_fraction(baudrate: int, frame_bytes: int, rate_hz: float = 1000.0) -> float:
    """Share of one UART direction that ``frame_bytes`` every tick uses at ``baudrate``."""
    return frame_bytes * BITS_PER_BYTE_8N1 * rate_hz / baudrate


class FrameDecoder:
    """Stream -> frames of one expected type, resynchronising on the sync bytes.

    Parameters
    ----------
    accept
        The frame type this end receives (:data:`TYPE_SENSORS` on the host).

    Attributes
    ----------
    rejects
        ``crc``: a frame whose checksum failed; ``type``: a sync followed by an unknown or
        unexpected type; ``garbage``: bytes skipped while looking for a sync.
    """

    def __init__(self, accept: int) -> None:
        self.accept = accept
        self._buffer = bytearray()
        self.rejects = {"crc": 0, "type": 0, "garbage": 0}

    def feed(self, data: bytes) -> list[SetpointFrame | SensorsFrame]:
        """Add received bytes; returns the complete valid frames they finish, in order."""
        buf = self._buffer
        buf += data
        out: list[SetpointFrame | SensorsFrame] = []
        while True:
            start = buf.find(SYNC)
            if start < 0:
                # Keep a trailing first sync byte: the second may be in the next read.
                keep = 1 if buf[-1:] == SYNC[:1] else 0
                self.rejects["garbage"] += len(buf) - keep
                del buf[: len(buf) - keep]
                break
            if start:
                self.rejects["garbage"] += start
                del buf[:start]
            if len(buf) < 3:
                break
            kind = buf[2]
            size = FRAME_SIZE.get(kind)
            if size is None or kind != self.accept:
                # Drop only the sync: a real frame may start inside what looked like one.
                self.rejects["type"] += 1
                del buf[:1]
                continue
            if len(buf) < size:
                break
            body = bytes(buf[2 : size - _CRC.size])
            (crc,) = _CRC.unpack_from(buf, size - _CRC.size)
            if crc != crc16(body):
                self.rejects["crc"] += 1
                del buf[:1]
                continue
            fields = _PAYLOAD[kind].unpack(body[1:])
            out.append(SetpointFrame(*fields) if kind == TYPE_SETPOINT else SensorsFrame(*fields))
            del buf[:size]
        # A stream of noise without syncs must not grow the buffer without bound.
        if len(buf) > 4 * _MAX_FRAME:
            self.rejects["garbage"] += len(buf) - _MAX_FRAME
            del buf[: len(buf) - _MAX_FRAME]
        return out
