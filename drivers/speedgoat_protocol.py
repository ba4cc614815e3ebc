"""Speedgoat UDP packets: the byte layout of DESIGN.md 10, packed and parsed.

Both datagrams are 40 bytes, little-endian, no padding (Simulink Real-Time Byte Packing
with alignment 1), and end in a CRC-32 (zlib) over the 36 bytes before it.

Sensor packet, target -> host::

    magic u16 0x5347 | version u8 = 1 | type u8 = 1 | seq u32 | t_ns u64 |
    acc_seat f32 | acc_base f32 | rel_disp f32 | i_meas f32 | status u32 | crc32 u32

Command packet, host -> target::

    magic u16 0x5347 | version u8 = 1 | type u8 = 2 | seq u32 | echo_seq u32 | t_ns u64 |
    amp_volts f32 | current_a f32 | flags u32 | trips u32 | crc32 u32

Everything here is a pure function of its arguments, so the host driver
(:mod:`drivers.speedgoat`) and the fake target (:mod:`drivers.fakes.target`) share one
definition of the wire format. Decoding never raises on bad input: it returns a
:class:`Reject` reason, because a malformed datagram is an expected event on a rig
network, not an exceptional one, and the receive loop must not pay for a ``try``.
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass
from enum import Enum

MAGIC = 0x5347  # "GS" little-endian: the first two bytes on the wire read 'G', 'S'
VERSION = 1
TYPE_SENSOR = 1
TYPE_COMMAND = 2
PACKET_SIZE = 40

#: Command ``flags`` bits.
FLAG_AMPLIFIER_ENABLE = 1 << 0
FLAG_HOST_SAFE = 1 << 1

_SENSOR = struct.Struct("<HBBIQffffI")
_COMMAND = struct.Struct("<HBBIIQffII")
_CRC = struct.Struct("<I")
_HEADER = struct.Struct("<HBB")
_BODY_SIZE = PACKET_SIZE - _CRC.size
assert _SENSOR.size == _BODY_SIZE and _COMMAND.size == _BODY_SIZE

_U32 = 1 << 32


class Reject(Enum):
    """Why a datagram was refused; the value is the counter's name suffix."""

    SIZE = "size"
    MAGIC = "magic"
    VERSION = "version"
    TYPE = "type"
    CRC = "crc"
    SEQUENCE = "sequence"
    SENDER = "sender"
    #: A sequence number too far ahead to take from one packet (:mod:`drivers.sequence`).
    SEQ_JUMP = "seq_jump"


@dataclass(frozen=True, slots=True)
class SensorPacket:
    """One sensor datagram from the target (SI units, as on the wire)."""

    seq: int
    t_ns: int
    acc_seat: float
    acc_base: float
    rel_disp: float
    i_meas: float
    status: int


@dataclass(frozen=True, slots=True)
class CommandPacket:
    """One command datagram from the host.

    Attributes
    ----------
    seq
        The host's own command counter.
    echo_seq
        The sensor ``seq`` this command answers (latency measurement on the target).
    t_ns
        Host monotonic clock [ns].
    amp_volts
        OPA549 input voltage for ``current_a`` (what the target's analog out drives).
    current_a
        Commanded coil current [A].
    flags
        :data:`FLAG_AMPLIFIER_ENABLE`, :data:`FLAG_HOST_SAFE`.
    trips
        Watchdog trips the host has counted so far.
    """

    seq: int
    echo_seq: int
    t_ns: int
    amp_volts: float
    current_a: float
    flags: int
    trips: int

    @property
    def amplifier_enabled(self) -> bool:
        """The E/S line is to be driven high."""
        return bool(self.flags & FLAG_AMPLIFIER_ENABLE)

    @property
    def host_safe(self) -> bool:
        """The host's watchdog holds the safe state."""
        return bool(self.flags & FLAG_HOST_SAFE)


def _seal(body: bytes) -> bytes:
    return body + _CRC.pack(zlib.crc32(body))


def pack_sensor(p: SensorPacket) -> bytes:
    """The 40-byte datagram for ``p`` (fields out of their wire range raise ``struct.error``)."""
    return _seal(
        _SENSOR.pack(
            MAGIC,
            VERSION,
            TYPE_SENSOR,
            p.seq,
            p.t_ns,
            p.acc_seat,
            p.acc_base,
            p.rel_disp,
            p.i_meas,
            p.status,
        )
    )


def pack_command(p: CommandPacket) -> bytes:
    """The 40-byte datagram for ``p`` (fields out of their wire range raise ``struct.error``)."""
    return _seal(
        _COMMAND.pack(
            MAGIC,
            VERSION,
            TYPE_COMMAND,
            p.seq,
            p.echo_seq,
            p.t_ns,
            p.amp_volts,
            p.current_a,
            p.flags,
            p.trips,
        )
    )


def check_frame(data: bytes, expected_type: int) -> Reject | None:
    """The first reason ``data`` is not a well-formed packet of ``expected_type``, or None.

    Checked in the order of DESIGN.md 10: size, magic, version, type, CRC. The CRC comes
    last so that a datagram of another protocol that happens to reach the port is named
    for what is wrong with it (its magic), not for a checksum it never had.
    """
    if len(data) != PACKET_SIZE:
        return Reject.SIZE
    magic, version, kind = _HEADER.unpack_from(data)
    if magic != MAGIC:
        return Reject.MAGIC
    if version != VERSION:
        return Reject.VERSION
    if kind != expected_type:
        return Reject.TYPE
    if zlib.crc32(data[:_BODY_SIZE]) != _CRC.unpack_from(data, _BODY_SIZE)[0]:
        return Reject.CRC
    return None


def decode_sensor(data: bytes) -> SensorPacket | Reject:
    """Parse a sensor datagram, or say why it is refused (never raises)."""
    reason = check_frame(data, TYPE_SENSOR)
    if reason is not None:
        return reason
    _, _, _, seq, t_ns, acc_seat, acc_base, rel_disp, i_meas, status = _SENSOR.unpack_from(data)
    return SensorPacket(seq, t_ns, acc_seat, acc_base, rel_disp, i_meas, status)


def decode_command(data: bytes) -> CommandPacket | Reject:
    """Parse a command datagram, or say why it is refused (never raises)."""
    reason = check_frame(data, TYPE_COMMAND)
    if reason is not None:
        return reason
    _, _, _, seq, echo_seq, t_ns, amp_volts, current_a, flags, trips = _COMMAND.unpack_from(data)
    return CommandPacket(seq, echo_seq, t_ns, amp_volts, current_a, flags, trips)


def seq_advances(seq: int, last: int | None) -> bool:
    """True when u32 ``seq`` comes after ``last`` (RFC 1982 serial-number arithmetic).

    A replayed or reordered packet does not advance and is refused; wrap-around from
    2**32 - 1 to 0 does advance, so a link may run for the 49 days a u32 lasts at 1 kHz
    and beyond. ``last`` None (nothing accepted yet) accepts any ``seq``.
    """
    if last is None:
        return True
    diff = (seq - last) % _U32
    return 0 < diff < (_U32 >> 1)
