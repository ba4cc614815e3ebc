"""UDP packets to and from a Speedgoat target: docs/contracts/udp.md, packed and parsed.

Both datagrams are 40 bytes, little-endian, no padding (Simulink Real-Time Byte Packing
with alignment 1), and end in a CRC-32 (zlib) over the 36 bytes before it.

Sensor packet, target -> host::

    magic u16 0x5347 | version u8 = 1 | type u8 = 1 | seq u32 | t_ns u64 |
    acc_seat f32 | acc_base f32 | rel_disp f32 | i_meas f32 | status u32 | crc32 u32

Command packet, host -> target::

    magic u16 0x5347 | version u8 = 1 | type u8 = 2 | seq u32 | echo_seq u32 | t_ns u64 |
    amp_volts f32 | current_a f32 | flags u32 | trips u32 | crc32 u32

Authenticated link (``backend.udp.auth_key_file`` set): both datagrams are 56 bytes, the
40 above followed by a 16-byte tag::

    bytes 0..35  body, as above
    bytes 36..39 crc32 u32 (zlib, over bytes 0..35), as above
    bytes 40..55 tag: the first 16 bytes of HMAC-SHA256(key, bytes 0..39)

The tag covers the whole 40-byte packet, CRC included, and is sent in the byte order
HMAC-SHA256 produces it (the digest is a byte string, so there is no endianness to
choose). A receiver with a key refuses a 40-byte packet and a packet whose tag does not
match (``reject_auth``); the tags are compared in constant time
(:func:`hmac.compare_digest`). Without a key the 40-byte format is unchanged, byte for
byte, and a 56-byte datagram is refused for its size.

Replay. The tag proves who made a packet, not when. A recorded authenticated packet sent
again carries a sequence number the receiver has already passed and is refused by the
sequence check (:mod:`drivers.sequence`, ``reject_sequence``), as is a recorded stretch
of consecutive packets: a run that goes backwards is never taken while the peer is heard.
What the key cannot stop: after the peer has been silent for the resync time (50 ms), a
recorded run from an earlier session is taken like a restarted far end. Changing the key
(a key per commissioning session) closes that too.

Threat model. The link runs on a dedicated NIC and cable between the host and the target:
that keeps the rig's traffic off shared networks and other machines' packets off the
link, and is the first protection. The source-address filter (``backend.udp.peer``, and
the fake target's ``--peer``) drops datagrams from any other address or port: it stops a
second target, a test tool or a misrouted stream on the same network from being taken for
the peer, but it is no authentication, since anyone who can put packets on the wire can
write any source address. The CRC-32 detects corruption, not forgery: anyone can compute
it. The sequence window (:mod:`drivers.sequence`) keeps a single forged, corrupted or
replayed number from moving the stream's base or its counters, so one datagram cannot
silence the real stream; without a key, a forger who sends a run of valid packets still
can. The key is what authenticates the peer: with it, nobody without the key file can
make a packet either end accepts, so forged samples cannot drive the controller and forged
commands cannot drive the coil. None of this gives confidentiality (packets travel in
clear: anyone on the wire reads the seat's signals), protects against flooding (a flood
of refused packets still costs CPU and can delay the real ones: the stale and stall trips
then take the seat to 0 A), distributes the key (it is copied to the host and the target
by hand, kept readable by the service user only), or helps when either end is itself
compromised (whoever controls the host or the target holds the key and the current). The
far end's 50 ms heartbeat and the host's watchdog stay the safety net under all of it.

Speedgoat / Simulink Real-Time. A target model computes the same tag over the bytes it
sends and checks it on the bytes it receives, inside the model: load the key file once at
model start (an initialisation function or the model's ``InitFcn``, reading the file's
bytes as ``uint8``), pack the 36-byte body with Byte Packing (alignment 1, little-endian)
exactly as now, append the CRC-32 as a little-endian ``uint32``, then compute
HMAC-SHA256 over those 40 bytes with the key (RFC 2104: SHA-256 of ``(key XOR opad) ||
SHA-256((key XOR ipad) || message)``, the key zero-padded to the 64-byte block, or hashed
first if longer than 64 bytes) and append the first 16 bytes of the 32-byte digest, in
digest order, before the UDP Send block. A MATLAB Function block or a C S-function
implementing SHA-256 (FIPS 180-4) does this in a few microseconds per packet; the
received command packet is checked the same way (56 bytes, recompute, compare all 16
bytes) before its values reach the analog out, and a failing packet is dropped as if it
had not arrived, so the target's heartbeat takes the coil to 0 A when only bad packets
come.

Everything here is a pure function of its arguments, so the host driver
(:mod:`drivers.udp`) and the fake target (:mod:`drivers.fakes.target`) share one
definition of the wire format. Decoding never raises on bad input: it returns a
:class:`Reject` reason, because a malformed datagram is an expected event on a rig
network, not an exceptional one, and the receive loop must not pay for a ``try``.
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass
from enum import Enum

from drivers.link_key import TAG_SIZE, LinkKey

MAGIC = 0x5347  # "GS" little-endian: the first two bytes on the wire read 'G', 'S'
VERSION = 1
TYPE_SENSOR = 1
TYPE_COMMAND = 2
PACKET_SIZE = 40
#: Size of both datagrams on an authenticated link: the packet and its tag.
AUTH_PACKET_SIZE = PACKET_SIZE + TAG_SIZE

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
    #: No tag, or a tag that does not match (authenticated link only).
    AUTH = "auth"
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


def packet_size(key: LinkKey | None) -> int:
    """Size of both datagrams on a link with ``key`` (None: unauthenticated) [bytes]."""
    return PACKET_SIZE if key is None else AUTH_PACKET_SIZE


def _seal(body: bytes, key: LinkKey | None) -> bytes:
    packet = body + _CRC.pack(zlib.crc32(body))
    return packet if key is None else packet + key.tag(packet)


def pack_sensor(p: SensorPacket, key: LinkKey | None = None) -> bytes:
    """The datagram for ``p``: 40 bytes, or 56 with ``key``'s tag.

    Fields out of their wire range raise ``struct.error``.
    """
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
        ),
        key,
    )


def pack_command(p: CommandPacket, key: LinkKey | None = None) -> bytes:
    """The datagram for ``p``: 40 bytes, or 56 with ``key``'s tag.

    Fields out of their wire range raise ``struct.error``.
    """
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
        ),
        key,
    )


def check_frame(data: bytes, expected_type: int, key: LinkKey | None = None) -> Reject | None:
    """The first reason ``data`` is not a well-formed packet of ``expected_type``, or None.

    Checked in the order of docs/design.md 10: size, magic, version, type, CRC, and then, with
    ``key``, the tag. The CRC comes after the header so that a datagram of another
    protocol that happens to reach the port is named for what is wrong with it (its
    magic), not for a checksum it never had; the tag comes last so that a packet from an
    end without the key (40 bytes, valid CRC) is named for the missing tag.
    """
    size = len(data)
    if size != PACKET_SIZE and (key is None or size != AUTH_PACKET_SIZE):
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
    if key is not None and (
        size != AUTH_PACKET_SIZE or not key.verify(data[:PACKET_SIZE], data[PACKET_SIZE:])
    ):
        return Reject.AUTH
    return None


def decode_sensor(data: bytes, key: LinkKey | None = None) -> SensorPacket | Reject:
    """Parse a sensor datagram (authenticated with ``key`` if given), or say why it is
    refused (never raises)."""
    reason = check_frame(data, TYPE_SENSOR, key)
    if reason is not None:
        return reason
    _, _, _, seq, t_ns, acc_seat, acc_base, rel_disp, i_meas, status = _SENSOR.unpack_from(data)
    return SensorPacket(seq, t_ns, acc_seat, acc_base, rel_disp, i_meas, status)


def decode_command(data: bytes, key: LinkKey | None = None) -> CommandPacket | Reject:
    """Parse a command datagram (authenticated with ``key`` if given), or say why it is
    refused (never raises)."""
    reason = check_frame(data, TYPE_COMMAND, key)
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
