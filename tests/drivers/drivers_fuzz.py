"""A seeded generator of random and mutated datagrams with an independent classifier.

The classifier re-derives, from the byte layout of docs/design.md 10 alone (struct and zlib,
not the driver's code), why each datagram must be refused, so the driver's counters can
be checked reason by reason.
"""

from __future__ import annotations

import random
import struct
import zlib
from dataclasses import dataclass

MAGIC = 0x5347
U32 = 2**32


def seal(body: bytes) -> bytes:
    return body + struct.pack("<I", zlib.crc32(body))


def sensor_body(seq: int, version: int = 1, kind: int = 1, rng: random.Random | None = None,
                values: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)) -> bytes:  # fmt: skip
    return struct.pack("<HBBIQffffI", MAGIC, version, kind, seq, seq * 1000000, *values, 0)


def command_body(seq: int, version: int = 1, kind: int = 2, amp_volts: float = 0.0) -> bytes:
    return struct.pack("<HBBIIQffII", MAGIC, version, kind, seq, seq, 0, amp_volts,
                       amp_volts / 2.0, 1, 0)  # fmt: skip


@dataclass
class Datagram:
    data: bytes
    from_peer: bool
    label: str


def classify(d: Datagram, expected_type: int, last_seq: int | None) -> str | None:
    """The reason the driver must give, or None for a valid packet."""
    if not d.from_peer:
        return "sender"
    data = d.data
    if len(data) != 40:
        return "size"
    magic, version, kind = struct.unpack_from("<HBB", data)
    if magic != MAGIC:
        return "magic"
    if version != 1:
        return "version"
    if kind != expected_type:
        return "type"
    if zlib.crc32(data[:36]) != struct.unpack_from("<I", data, 36)[0]:
        return "crc"
    seq = struct.unpack_from("<I", data, 4)[0]
    if last_seq is not None and not 0 < (seq - last_seq) % U32 < U32 // 2:
        return "sequence"
    return None


class Generator:
    """Datagrams for one direction (``expected_type`` 1: sensor, 2: command)."""

    def __init__(self, seed: int, expected_type: int) -> None:
        self.rng = random.Random(seed)
        self.expected_type = expected_type
        self.seq = self.rng.randrange(U32)  # start anywhere: wrap-around gets exercised
        self.sent_valid: list[bytes] = []

    def valid(self, seq: int) -> bytes:
        rng = self.rng
        if self.expected_type == 1:
            values = tuple(rng.uniform(-20, 20) for _ in range(4))
            return seal(sensor_body(seq, values=values))
        return seal(command_body(seq, amp_volts=rng.uniform(0.0, 4.0)))

    def other_type(self, seq: int) -> bytes:
        if self.expected_type == 1:
            return seal(command_body(seq))
        return seal(sensor_body(seq))

    def next(self) -> Datagram:
        rng = self.rng
        r = rng.random()
        if r < 0.30 or not self.sent_valid:
            self.seq = (self.seq + rng.randint(1, 3)) % U32
            data = self.valid(self.seq)
            self.sent_valid.append(data)
            return Datagram(data, True, "valid")
        if r < 0.40:
            return Datagram(rng.randbytes(rng.choice([0, 1, 39, 40, 41, rng.randint(0, 80)])),
                            True, "random")  # fmt: skip
        if r < 0.62:
            flipped = bytearray(rng.choice(self.sent_valid[-20:]))
            for _ in range(rng.randint(1, 3)):
                flipped[rng.randrange(40)] ^= 1 << rng.randrange(8)
            return Datagram(bytes(flipped), True, "mutated")
        if r < 0.72:
            seq = (self.seq + rng.randint(1, 5)) % U32
            return Datagram(self.valid(seq), False, "wrong_sender")
        if r < 0.82:
            return Datagram(rng.choice(self.sent_valid[-50:]), True, "replay")
        if r < 0.87:
            base = rng.choice(self.sent_valid[-5:])
            cut = base[: rng.randint(0, 39)] if rng.random() < 0.5 else base + rng.randbytes(
                rng.randint(1, 40))  # fmt: skip
            return Datagram(cut, True, "resized")
        if r < 0.93:
            seq = (self.seq + 1) % U32
            body = sensor_body(seq, version=2) if self.expected_type == 1 else command_body(
                seq, version=2)  # fmt: skip
            return Datagram(seal(body), True, "version")
        return Datagram(self.other_type((self.seq + 1) % U32), True, "type")
