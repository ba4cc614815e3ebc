"""The fake target refuses what the host would refuse: fuzzed command packets."""

from __future__ import annotations

import math
import os
import socket
import struct
import time
from collections import Counter

from drivers_fuzz import Generator, classify
from drivers_support import free_udp_port, rig_config

from drivers.fakes.far_end import EventLog
from drivers.fakes.target import FakeTarget
from drivers.link_key import LinkKey
from drivers.udp_protocol import (
    FLAG_AMPLIFIER_ENABLE,
    CommandPacket,
    SensorPacket,
    decode_sensor,
    pack_command,
)
from seatctl.runtime.backends import context_for

N_DATAGRAMS = 12_000


def test_fuzzed_commands_are_counted_by_reason_and_never_applied() -> None:
    host = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    host.bind(("127.0.0.1", 0))
    intruder = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    intruder.bind(("127.0.0.1", 0))
    target_port = free_udp_port()
    fake = FakeTarget(context_for(FakeTarget, rig_config()), ("127.0.0.1", target_port),
                      host.getsockname(), EventLog(keep=False))  # fmt: skip
    fake.open()
    fake.command_sequence.resync_after_s = math.inf
    gen = Generator(seed=7, expected_type=2)
    expected: Counter[str] = Counter()
    last_seq: int | None = None
    sent = 0
    try:
        while sent < N_DATAGRAMS:
            batch_last_valid = None
            for _ in range(64):
                d = gen.next()
                reason = classify(d, 2, last_seq)
                if reason is None:
                    last_seq = struct.unpack_from("<I", d.data, 4)[0]
                    batch_last_valid = struct.unpack_from("<f", d.data, 20)[0]
                    expected["ok"] += 1
                else:
                    expected[reason] += 1
                (host if d.from_peer else intruder).sendto(d.data, ("127.0.0.1", target_port))
                sent += 1
            before = fake.far.command_a
            time.sleep(0.002)
            fake.receive(time.monotonic())
            # The far end holds the newest valid command of the batch, or what it had.
            want = before if batch_last_valid is None else batch_last_valid * 0.5
            assert math.isclose(fake.far.command_a, want, rel_tol=1e-6, abs_tol=1e-9)
    finally:
        fake.close()
        host.close()
        intruder.close()
    print(f"\nfake target fuzz: {sent} datagrams, rejects {fake.rejects}, valid {expected['ok']}")
    for reason in ("size", "magic", "version", "type", "crc", "sequence", "sender"):
        assert fake.rejects[reason] == expected[reason] > 0, reason


def test_an_authenticated_fake_target_applies_only_tagged_commands() -> None:
    host = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    host.bind(("127.0.0.1", 0))
    key = LinkKey(os.urandom(32))
    fake = FakeTarget(context_for(FakeTarget, rig_config()), ("127.0.0.1", 0),
                      host.getsockname(), EventLog(keep=False), key=key)  # fmt: skip
    target = fake.open()
    try:

        def command(seq: int, volts: float, with_key: LinkKey | None) -> None:
            packet = CommandPacket(seq, 0, 0, volts, volts * 0.5, FLAG_AMPLIFIER_ENABLE, 0)
            host.sendto(pack_command(packet, with_key), target)
            time.sleep(0.005)
            fake.receive(time.monotonic())

        command(1, 3.0, None)  # valid CRC, no tag: what anyone on the wire can make
        command(2, 3.0, LinkKey(os.urandom(32)))  # tagged with another key
        assert fake.far.command_a == 0.0 and fake.rejects["auth"] == 2
        command(3, 2.0, key)
        assert fake.far.command_a == 1.0 and fake.far.enabled  # 2 V x 0.5 A/V
        fake.send_sample()
        data = host.recv(128)
        assert len(data) == 56 and isinstance(decode_sensor(data, key), SensorPacket)
    finally:
        fake.close()
        host.close()
