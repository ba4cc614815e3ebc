"""The UDP backend on real loopback sockets: fuzzing, pacing, staleness, thermal."""

from __future__ import annotations

import hashlib
import hmac
import math
import os
import socket
import struct
import subprocess
import time
from collections import Counter
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import structlog
from drivers_fuzz import Datagram, Generator, classify
from drivers_support import PYTHON, REPO, free_udp_port

from drivers.link_key import LinkKey
from drivers.opa549 import OPA549
from drivers.udp import UdpBackend
from drivers.udp_protocol import (
    CommandPacket,
    Reject,
    SensorPacket,
    decode_command,
    pack_sensor,
)
from hal import HalConfigurationError, HalConnectionError, SampleStatus
from seatctl.config import load_config
from seatctl.kernels.watchdog import (
    TickInputs,
    new_watchdog_state,
    watchdog_params,
    watchdog_step,
)
from seatctl.runtime.backends import context_for

N_DATAGRAMS = 12_000


class Rig:
    """A backend plus the target's socket and an intruder's, all on 127.0.0.1."""

    def __init__(self, pacing: str = "clock") -> None:
        self.target = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.target.bind(("127.0.0.1", 0))
        self.target.setblocking(False)
        self.intruder = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.intruder.bind(("127.0.0.1", 0))
        target_port = self.target.getsockname()[1]
        self.config = load_config(None, [
            "backend.udp.bind=127.0.0.1:0", f"backend.udp.peer=127.0.0.1:{target_port}",
            f"runtime.pacing={pacing}"])  # fmt: skip
        self.backend = UdpBackend.from_context(context_for(UdpBackend, self.config))
        self.backend.open()
        self.host = self.backend.local_address

    def send(self, d: Datagram) -> None:
        (self.target if d.from_peer else self.intruder).sendto(d.data, self.host)

    def close(self) -> None:
        self.backend.close()
        self.target.close()
        self.intruder.close()


@pytest.fixture
def rig() -> Iterator[Rig]:
    r = Rig()
    yield r
    r.close()


def test_fuzzed_datagrams_are_counted_by_reason_and_never_yield_a_sample(rig: Rig) -> None:
    gen = Generator(seed=20261213, expected_type=1)
    port = rig.backend.udp_sensors
    port.sequence.resync_after_s = math.inf  # the test is about validation, not about resyncing
    expected: Counter[str] = Counter()
    labels: Counter[str] = Counter()
    valid: dict[int, tuple[float, ...]] = {}
    sent_order: dict[int, int] = {}
    last_seq: int | None = None
    returned: list[int] = []
    sent = 0
    while sent < N_DATAGRAMS:
        for _ in range(64):
            d = gen.next()
            labels[d.label] += 1
            reason = classify(d, 1, last_seq)
            if reason is None:
                seq = struct.unpack_from("<I", d.data, 4)[0]
                last_seq = seq
                valid[seq] = struct.unpack_from("<4f", d.data, 16)
                sent_order[seq] = len(sent_order)
                expected["ok"] += 1
            else:
                expected[reason] += 1
            rig.send(d)
            sent += 1
        deadline = time.monotonic() + 2.0
        while rig.backend.counters()["rx_ok"] + sum(
                v for k, v in rig.backend.counters().items() if k.startswith("reject_")
        ) < sent and time.monotonic() < deadline:  # fmt: skip
            sample = port.read(0.0)
            if sample is not None:
                returned.append(sample.seq)
                assert sample.seq in valid, "a sample came from a rejected datagram"
                assert (sample.acc_seat, sample.acc_base, sample.rel_disp, sample.i_meas) == (
                    valid[sample.seq]
                )
        sample = port.read(0.0)
        if sample is not None:
            returned.append(sample.seq)
            assert sample.seq in valid
    counters = rig.backend.counters()
    got = {k.removeprefix("reject_"): v for k, v in counters.items() if k.startswith("reject_")}
    got["ok"] = counters["rx_ok"]
    print(f"\nUDP host fuzz: {sent} datagrams, labels {dict(labels)}, counters {got}")
    for reason in ("ok", "size", "magic", "version", "type", "crc", "sequence", "sender"):
        assert got[reason] == expected[reason], reason
        assert got[reason] > 0, f"the generator never produced {reason}"
    # Never the same sample twice, and only ever newer ones (in the order they were sent).
    order = [sent_order[seq] for seq in returned]
    assert order == sorted(order)
    assert len(set(returned)) == len(returned)
    assert counters["rx_superseded"] == counters["rx_ok"] - len(returned)


def test_valid_packet_from_wrong_port_on_the_same_host_is_refused(rig: Rig) -> None:
    rig.intruder.sendto(pack_sensor(SensorPacket(1, 0, 0.0, 0.0, 0.0, 0.0, 0)), rig.host)
    time.sleep(0.01)
    assert rig.backend.sensors.read(0.0) is None
    assert rig.backend.counters()["reject_sender"] == 1


def test_input_pacing_catches_up_in_order_and_drops_only_a_long_backlog() -> None:
    rig = Rig(pacing="input")
    try:
        for seq in range(1, 11):
            rig.target.sendto(pack_sensor(SensorPacket(seq, 0, 0.0, 0.0, 0.0, 0.0, 0)),
                              rig.host)  # fmt: skip
        time.sleep(0.02)
        got = [rig.backend.sensors.read(0.0) for _ in range(4)]
        # 10 queued, MAX_BACKLOG 3: the 7 oldest go, the rest come out in order.
        assert [s.seq for s in got if s is not None] == [8, 9, 10]
        assert rig.backend.counters()["rx_superseded"] == 7
    finally:
        rig.close()


def test_clock_pacing_returns_the_newest_and_counts_the_rest(rig: Rig) -> None:
    for seq in (10, 11, 12):
        rig.target.sendto(pack_sensor(SensorPacket(seq, 0, float(seq), 0.0, 0.0, 0.0, 0)),
                          rig.host)  # fmt: skip
    time.sleep(0.02)
    sample = rig.backend.sensors.read(0.0)
    assert sample is not None and sample.seq == 12 and sample.acc_seat == 12.0
    assert rig.backend.counters()["rx_superseded"] == 2
    assert rig.backend.sensors.read(0.0) is None  # never the same sample twice


def test_restarted_target_is_heard_after_a_heartbeat_of_silence(rig: Rig) -> None:
    def send(seq: int) -> None:
        rig.target.sendto(pack_sensor(SensorPacket(seq, 0, 0.0, 0.0, 0.0, 0.0, 0)), rig.host)
        time.sleep(0.01)

    send(1000)
    assert rig.backend.sensors.read(0.0) is not None
    send(1)
    assert rig.backend.sensors.read(0.0) is None  # too soon: a replay
    time.sleep(0.1)
    # After the silence, a restarted target's run of consecutive packets is heard: the
    # packet that completes the run (RESYNC_RUN = 3, counting seq 1) is the first sample.
    send(2)
    assert rig.backend.sensors.read(0.0) is None
    send(3)
    sample = rig.backend.sensors.read(0.0)
    assert sample is not None and sample.seq == 3
    send(4)
    sample = rig.backend.sensors.read(0.0)
    assert sample is not None and sample.seq == 4
    assert rig.backend.counters()["reject_sequence"] == 2


def test_command_packet_carries_volts_flags_trips_and_echo(rig: Rig) -> None:
    rig.target.sendto(pack_sensor(SensorPacket(41, 0, 0.0, 0.0, 0.0, 0.0, 0)), rig.host)
    time.sleep(0.01)
    assert rig.backend.sensors.read(0.0) is not None
    rig.backend.report_host_state(safe=False, trips=3)
    rig.backend.current.enable()
    rig.backend.current.write(1.25)
    time.sleep(0.01)
    data, sender = rig.target.recvfrom(64)
    assert sender[:2] == rig.host
    cmd = decode_command(data)
    assert not isinstance(cmd, type(None))
    assert cmd.echo_seq == 41 and cmd.trips == 3  # type: ignore[union-attr]
    assert cmd.flags == 0b01  # type: ignore[union-attr]
    # 1.25 A / 0.5 A/V + 0 V offset = 2.5 V (the default stage)
    assert cmd.amp_volts == pytest.approx(2.5) and cmd.current_a == pytest.approx(1.25)  # type: ignore[union-attr]
    # While the host's watchdog holds the safe state: host-safe set and E/S low.
    rig.backend.report_host_state(safe=True, trips=4)
    rig.backend.current.write(0.0)
    cmd = decode_command(rig.target.recvfrom(64)[0])
    assert cmd.flags == 0b10 and cmd.trips == 4  # type: ignore[union-attr]


def test_bad_address_is_a_configuration_error() -> None:
    config = load_config(None, ["backend.udp.peer=nonsense"])
    with pytest.raises(HalConfigurationError, match=r"backend\.udp\.peer"):
        UdpBackend.from_context(context_for(UdpBackend, config))


def test_read_returns_none_within_the_timeout_when_packets_stop() -> None:
    rig = Rig(pacing="input")
    try:
        for seq in range(1, 4):
            rig.target.sendto(pack_sensor(SensorPacket(seq, 0, 0.0, 0.0, 0.0, 0.0, 0)),
                              rig.host)  # fmt: skip
        # Input pacing hands queued samples out in order, one per read.
        assert [rig.backend.sensors.read(0.5).seq for _ in range(3)] == [1, 2, 3]  # type: ignore[union-attr]
        overshoot = []
        for timeout in (0.001, 0.005, 0.02):
            t0 = time.monotonic()
            assert rig.backend.sensors.read(timeout) is None
            elapsed = time.monotonic() - t0
            assert elapsed >= timeout * 0.99
            # A hang guard only (a read that ignores its timeout, or takes seconds for
            # milliseconds): how far past the timeout a loaded VM wakes the test is not
            # the read's doing. The overshoot is printed below.
            assert elapsed < timeout + 0.5
            overshoot.append(elapsed - timeout)
        print(f"\nread timeout overshoot [ms]: {[round(o * 1e3, 3) for o in overshoot]}")
    finally:
        rig.close()


def test_stale_packets_reach_zero_amps_through_the_watchdog_at_their_age() -> None:
    """rig-udp.yaml's stale_age_s is the time to 0 A after the last sample: the watchdog
    judges the newest sample's age on the host's clock, however the reads in between
    went (here 1 ms reads that all time out)."""
    config = load_config(REPO / "configs" / "rig-udp.yaml")
    budget_s = config.watchdog.stale_age_s
    assert budget_s <= 0.005
    target = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    target.bind(("127.0.0.1", 0))
    host_port = free_udp_port()
    config = load_config(REPO / "configs" / "rig-udp.yaml", [
        f"backend.udp.bind=127.0.0.1:{host_port}",
        f"backend.udp.peer=127.0.0.1:{target.getsockname()[1]}"])  # fmt: skip
    params = watchdog_params(config.watchdog)
    state = new_watchdog_state()
    ages = []
    with UdpBackend.from_context(context_for(UdpBackend, config)) as backend:
        for seq in range(1, 40):  # 39 fresh ticks arm the watchdog (re-arm needs 20)
            target.sendto(pack_sensor(SensorPacket(seq, 0, 0.1, 0.1, 0.001, 0.0, 0)),
                          ("127.0.0.1", host_port))  # fmt: skip
            sample = backend.sensors.read(config.runtime.input_timeout_s * 100)
            assert sample is not None
            fresh = TickInputs(True, 0.0, sample.acc_seat, sample.acc_base, sample.rel_disp,
                               False, False)  # fmt: skip
            out = watchdog_step(params, state, fresh, 1.5)
        assert out == 1.5
        t_last = time.monotonic()
        for _ in range(200):
            sample = backend.sensors.read(0.001)
            age_s = time.monotonic() - t_last
            inputs = TickInputs(sample is not None, age_s, 0.0, 0.0, 0.0, False, False)
            out = watchdog_step(params, state, inputs, 1.5)
            ages.append(age_s)
            if out == 0.0:
                break
    target.close()
    assert out == 0.0, "the watchdog never reached 0 A"
    print(f"\nlast sample -> 0 A through the watchdog: {ages[-1] * 1e3:.2f} ms "
          f"(stale age {budget_s * 1e3:.1f} ms)")  # fmt: skip
    # 0 A came on the first read whose age reached the budget: every read before it was
    # younger and kept the current, and the tripping one was not. How much older than
    # the budget that read was is the test's own scheduling (a paused test thread reads
    # late), not the watchdog's: it is printed, not bounded.
    assert all(age < budget_s for age in ages[:-1]), ages
    assert ages[-1] >= budget_s


def test_thermal_status_bit_shows_in_status_and_the_next_write_is_zero(rig: Rig) -> None:
    backend = rig.backend
    backend.current.enable()
    rig.target.sendto(pack_sensor(SensorPacket(1, 0, 0.0, 0.0, 0.0, 1.0, 0)), rig.host)
    time.sleep(0.01)
    assert backend.sensors.read(0.0) is not None
    backend.current.write(1.0)
    assert not backend.current.status().thermal_fault
    thermal = int(SampleStatus.AMPLIFIER_THERMAL)
    rig.target.sendto(pack_sensor(SensorPacket(2, 0, 0.0, 0.0, 0.0, 0.0, thermal)), rig.host)
    time.sleep(0.01)
    sample = backend.sensors.read(0.0)
    assert sample is not None and sample.status & thermal
    assert backend.current.status().thermal_fault
    backend.current.write(1.0)
    sent = backend.link.last_packet
    assert sent is not None and sent.current_a == 0.0 and not sent.amplifier_enabled
    assert np.isclose(sent.amp_volts, 0.0)


def test_a_refused_bind_closes_without_a_safe_setpoint_warning() -> None:
    """A backend whose socket never opened has nothing to make safe and says nothing
    about an undelivered safe setpoint (issue 12, item 13)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as holder:
        holder.bind(("127.0.0.1", 0))
        port = holder.getsockname()[1]
        config = load_config(None, [f"backend.udp.bind=127.0.0.1:{port}"])
        backend = UdpBackend.from_context(context_for(UdpBackend, config))
        with structlog.testing.capture_logs() as logs:
            with pytest.raises(HalConnectionError, match="Address already in use"):
                backend.open()
            backend.close()
    assert not [e for e in logs if e["event"] == "amplifier_safe_not_delivered"], logs
    assert backend.link.last_packet is None  # nothing was sent, or tried


def test_a_second_daemon_on_a_taken_port_fails_with_one_clear_message() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as holder:
        holder.bind(("127.0.0.1", 0))
        port = holder.getsockname()[1]
        run = subprocess.run(
            [PYTHON, "-m", "seatctl.cli", "run", "--config", "rig-udp", "--duration", "1",
             "--set", f"backend.udp.bind=127.0.0.1:{port}",
             "--set", f"backend.udp.peer=127.0.0.1:{free_udp_port()}"],
            cwd=REPO, capture_output=True, text=True, timeout=300)  # fmt: skip
    print(f"\nsecond daemon: rc {run.returncode}, stderr:\n{run.stderr}")
    assert run.returncode == 1
    assert "backend.udp.bind" in run.stderr and "Address already in use" in run.stderr
    assert "amplifier_safe_not_delivered" not in run.stderr


def test_an_authenticated_backend_hears_only_tagged_packets_and_tags_its_own(
    tmp_path: Path,
) -> None:
    secret = os.urandom(32)
    key_file = tmp_path / "link.key"
    key_file.write_bytes(secret)
    key_file.chmod(0o600)
    target = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    target.bind(("127.0.0.1", 0))
    config = load_config(None, [
        "backend.udp.bind=127.0.0.1:0", f"backend.udp.peer=127.0.0.1:{target.getsockname()[1]}",
        f"backend.udp.auth_key_file={key_file}"])  # fmt: skip
    key, wrong = LinkKey(secret), LinkKey(os.urandom(32))
    try:
        with UdpBackend.from_context(context_for(UdpBackend, config)) as backend:
            host = backend.local_address
            target.sendto(pack_sensor(SensorPacket(1, 0, 20.0, 0.0, 0.0, 0.0, 0)), host)
            target.sendto(pack_sensor(SensorPacket(2, 0, 20.0, 0.0, 0.0, 0.0, 0), wrong), host)
            target.sendto(pack_sensor(SensorPacket(3, 0, 0.5, 0.0, 0.0, 0.0, 0), key), host)
            time.sleep(0.02)
            sample = backend.sensors.read(0.0)
            assert sample is not None and sample.seq == 3 and sample.acc_seat == 0.5
            assert backend.sensors.read(0.0) is None
            counters = backend.counters()
            assert counters["reject_auth"] == 2 and counters["rx_ok"] == 1
            backend.current.enable()
            backend.current.write(1.0)
            data = target.recv(128)
    finally:
        target.close()
    assert len(data) == 56
    assert data[40:] == hmac.new(secret, data[:40], hashlib.sha256).digest()[:16]
    command = decode_command(data, key)
    assert isinstance(command, CommandPacket) and command.echo_seq == 3
    assert decode_command(data) is Reject.SIZE  # an end without the key refuses it


def test_with_a_key_replayed_packets_are_refused_by_the_sequence_check() -> None:
    """The tag says who made a packet, not when: a recorded packet, or a recorded run of
    consecutive ones, sent again while the target is heard, is refused as not advancing."""
    key = LinkKey(os.urandom(32))
    target = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    target.bind(("127.0.0.1", 0))
    backend = UdpBackend(("127.0.0.1", 0), target.getsockname(), "input",
                               OPA549(load_config().backend.amplifier), key=key)  # fmt: skip
    backend.open()
    # Refused while the target is heard: after resync_after_s (50 ms) of silence a run of
    # consecutive packets is rightly taken as a restarted target, and a test descheduled
    # that long between the live packets and the replay would see just that.
    backend.udp_sensors.sequence.resync_after_s = math.inf
    try:
        host = backend.local_address
        recorded = [pack_sensor(SensorPacket(seq, 0, 0.1, 0.0, 0.0, 0.0, 0), key)
                    for seq in range(1, 21)]  # fmt: skip
        got = []
        for data in recorded[:10]:
            target.sendto(data, host)
            got.append(backend.sensors.read(0.5))
        for data in recorded[2:8]:  # a replayed stretch: six consecutive, authentic packets
            target.sendto(data, host)
            assert backend.sensors.read(0.0) is None
        target.sendto(recorded[10], host)
        sample = backend.sensors.read(0.5)
    finally:
        backend.close()
        target.close()
    assert [s.seq for s in got if s is not None] == list(range(1, 11))
    assert sample is not None and sample.seq == 11
    counters = backend.counters()
    assert counters["reject_sequence"] == 6 and counters["reject_auth"] == 0
