"""The UDP packet layout of docs/design.md 10, checked byte by byte."""

from __future__ import annotations

import hashlib
import hmac
import struct
import zlib

from hypothesis import given
from hypothesis import strategies as st

from drivers.link_key import LinkKey
from drivers.udp_protocol import (
    AUTH_PACKET_SIZE,
    PACKET_SIZE,
    CommandPacket,
    Reject,
    SensorPacket,
    decode_command,
    decode_sensor,
    pack_command,
    pack_sensor,
    seq_advances,
)

u32 = st.integers(0, 2**32 - 1)
u64 = st.integers(0, 2**64 - 1)
f32 = st.floats(width=32, allow_nan=False)


def test_sensor_packet_layout_by_offset() -> None:
    data = pack_sensor(SensorPacket(7, 123456789, 1.5, -2.0, 0.25, 0.5, 9))
    assert len(data) == PACKET_SIZE == 40
    assert data[0:2] == b"\x47\x53"  # magic 0x5347, little-endian
    assert data[2] == 1 and data[3] == 1  # version, type
    assert int.from_bytes(data[4:8], "little") == 7
    assert int.from_bytes(data[8:16], "little") == 123456789
    assert struct.unpack("<4f", data[16:32]) == (1.5, -2.0, 0.25, 0.5)
    assert int.from_bytes(data[32:36], "little") == 9
    assert int.from_bytes(data[36:40], "little") == zlib.crc32(data[:36])


def test_command_packet_layout_by_offset() -> None:
    data = pack_command(CommandPacket(11, 7, 99, 3.0, 1.5, 0b11, 4))
    assert len(data) == 40
    assert data[0:4] == b"\x47\x53\x01\x02"
    assert int.from_bytes(data[4:8], "little") == 11
    assert int.from_bytes(data[8:12], "little") == 7  # echo_seq
    assert int.from_bytes(data[12:20], "little") == 99  # t_ns, unaligned: alignment 1
    assert struct.unpack("<2f", data[20:28]) == (3.0, 1.5)
    assert int.from_bytes(data[28:32], "little") == 0b11
    assert int.from_bytes(data[32:36], "little") == 4
    assert int.from_bytes(data[36:40], "little") == zlib.crc32(data[:36])


@given(u32, u64, f32, f32, f32, f32, u32)
def test_sensor_round_trip(seq: int, t_ns: int, a: float, b: float, q: float, i: float,
                           status: int) -> None:  # fmt: skip
    packet = SensorPacket(seq, t_ns, a, b, q, i, status)
    assert decode_sensor(pack_sensor(packet)) == packet


@given(u32, u32, u64, f32, f32, u32, u32)
def test_command_round_trip(seq: int, echo: int, t_ns: int, v: float, i: float, flags: int,
                            trips: int) -> None:  # fmt: skip
    packet = CommandPacket(seq, echo, t_ns, v, i, flags, trips)
    assert decode_command(pack_command(packet)) == packet


@given(st.binary(max_size=80))
def test_decoding_random_bytes_never_raises(data: bytes) -> None:
    assert isinstance(decode_sensor(data), (SensorPacket, Reject))
    assert isinstance(decode_command(data), (CommandPacket, Reject))


def test_each_header_fault_is_named() -> None:
    good = pack_sensor(SensorPacket(1, 2, 0.0, 0.0, 0.0, 0.0, 0))
    assert decode_sensor(good[:39]) is Reject.SIZE
    assert decode_sensor(b"\x00" + good[1:]) is Reject.MAGIC
    assert decode_sensor(good[:2] + b"\x02" + good[3:]) is Reject.VERSION
    assert decode_command(good) is Reject.TYPE  # a sensor packet is no command
    assert decode_sensor(good[:20] + bytes([good[20] ^ 1]) + good[21:]) is Reject.CRC


def test_sequence_advances_with_wrap_around() -> None:
    assert seq_advances(5, None)
    assert seq_advances(6, 5)
    assert not seq_advances(5, 5)  # replay
    assert not seq_advances(4, 5)  # reordered
    assert seq_advances(0, 2**32 - 1)  # wrap
    assert not seq_advances(2**32 - 1, 0)


# --- authenticated link -------------------------------------------------------------

keys = st.binary(min_size=16, max_size=80)
sensor_packets = st.builds(SensorPacket, u32, u64, f32, f32, f32, f32, u32)
command_packets = st.builds(CommandPacket, u32, u32, u64, f32, f32, u32, u32)


def _tag(key: bytes, packet: bytes) -> bytes:
    # RFC 2104 straight from the standard library, not through the driver's LinkKey.
    return hmac.new(key, packet, hashlib.sha256).digest()[:16]


def test_authenticated_layout_is_the_40_byte_packet_then_16_bytes_of_hmac() -> None:
    key = bytes(range(32))
    plain = pack_sensor(SensorPacket(7, 123456789, 1.5, -2.0, 0.25, 0.5, 9))
    sealed = pack_sensor(SensorPacket(7, 123456789, 1.5, -2.0, 0.25, 0.5, 9), LinkKey(key))
    assert len(sealed) == AUTH_PACKET_SIZE == 56
    assert sealed[:40] == plain  # the unauthenticated packet, unchanged, CRC included
    assert sealed[40:] == _tag(key, plain)
    command = pack_command(CommandPacket(11, 7, 99, 3.0, 1.5, 0b11, 4), LinkKey(key))
    assert command[:40] == pack_command(CommandPacket(11, 7, 99, 3.0, 1.5, 0b11, 4))
    assert command[40:] == _tag(key, command[:40])


@given(keys, sensor_packets, command_packets)
def test_authenticated_round_trip(key: bytes, sensor: SensorPacket,
                                  command: CommandPacket) -> None:  # fmt: skip
    link_key = LinkKey(key)
    assert decode_sensor(pack_sensor(sensor, link_key), link_key) == sensor
    assert decode_command(pack_command(command, link_key), link_key) == command


@st.composite
def mutations(draw: st.DrawFn, data: bytes) -> bytes:
    """``data`` changed in some way: bits flipped, cut short, extended, tag replaced."""
    kind = draw(st.sampled_from(("flip", "cut", "extend", "retag")))
    if kind == "flip":
        out = bytearray(data)
        for bit in draw(st.sets(st.integers(0, len(data) * 8 - 1), min_size=1, max_size=8)):
            out[bit // 8] ^= 1 << (bit % 8)
        return bytes(out)
    if kind == "cut":
        return data[: draw(st.integers(0, len(data) - 1))]
    if kind == "extend":
        return data + draw(st.binary(min_size=1, max_size=16))
    tag = draw(st.binary(min_size=16, max_size=16).filter(lambda t: t != data[40:]))
    return data[:40] + tag


@given(keys, sensor_packets, st.data())
def test_every_mutation_of_an_authenticated_sensor_packet_is_refused(
    key: bytes, packet: SensorPacket, data: st.DataObject
) -> None:
    link_key = LinkKey(key)
    mutated = data.draw(mutations(pack_sensor(packet, link_key)))
    assert isinstance(decode_sensor(mutated, link_key), Reject)


@given(keys, command_packets, st.data())
def test_every_mutation_of_an_authenticated_command_packet_is_refused(
    key: bytes, packet: CommandPacket, data: st.DataObject
) -> None:
    link_key = LinkKey(key)
    mutated = data.draw(mutations(pack_command(packet, link_key)))
    assert isinstance(decode_command(mutated, link_key), Reject)


@given(keys, keys, sensor_packets)
def test_a_packet_tagged_with_another_key_is_refused_for_its_tag(
    key: bytes, other: bytes, packet: SensorPacket
) -> None:
    if key == other:
        return
    assert decode_sensor(pack_sensor(packet, LinkKey(other)), LinkKey(key)) is Reject.AUTH


@given(keys, sensor_packets, command_packets)
def test_an_untagged_packet_is_refused_for_its_missing_tag(
    key: bytes, sensor: SensorPacket, command: CommandPacket
) -> None:
    """A valid 40-byte packet (right CRC, what anyone on the wire can make) is not ours."""
    assert decode_sensor(pack_sensor(sensor), LinkKey(key)) is Reject.AUTH
    assert decode_command(pack_command(command), LinkKey(key)) is Reject.AUTH


@given(keys, sensor_packets)
def test_without_a_key_a_tagged_packet_is_refused_for_its_size(
    key: bytes, packet: SensorPacket
) -> None:
    assert decode_sensor(pack_sensor(packet, LinkKey(key))) is Reject.SIZE


@given(keys, st.binary(max_size=120))
def test_decoding_random_bytes_with_a_key_never_raises_nor_passes(key: bytes,
                                                                  data: bytes) -> None:  # fmt: skip
    link_key = LinkKey(key)
    assert isinstance(decode_sensor(data, link_key), Reject)
    assert isinstance(decode_command(data, link_key), Reject)
