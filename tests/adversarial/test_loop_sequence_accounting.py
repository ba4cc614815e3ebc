"""Issue 12, item 3 (the loop's half), replayed: a forged sequence number on the UDP link.

One datagram from the target's own address, with a valid CRC and a sequence number two
billion ahead, made the daemon's summary report ``missed_slots`` 5 905 377 587: in input
pacing the loop took ``seq - last_seq - 1`` as samples it had missed. Whatever the driver
hands over (hardening the link itself is another item), the loop's timing counters must
stay meaningful: a step no real stream can make in the time since the previous sample is
a resync, not missed slots.

The real daemon runs as a process against the fake target in a thread of this test; the
forged datagram leaves from the fake target's own socket, so its source address is the
one the daemon trusts.
"""

from __future__ import annotations

import json
import time

import pytest
from seatctl_children import REPO, Daemon, child_env, free_udp_port, warm_kernels

from drivers.fakes.far_end import EventLog
from drivers.fakes.target import FakeTarget
from drivers.udp_protocol import SensorPacket, pack_sensor
from seatctl.config import load_config
from seatctl.runtime.backends import context_for

FORGED_AHEAD = 2_000_000_000


@pytest.fixture(scope="module")
def kernels_ready() -> None:
    warm_kernels()


@pytest.mark.usefixtures("kernels_ready")
def test_forged_sequence_jump_does_not_become_billions_of_missed_slots() -> None:
    host_port, target_port = free_udp_port(), free_udp_port()
    config = load_config(None, [])
    fake = FakeTarget(
        context_for(FakeTarget, config),
        ("127.0.0.1", target_port),
        ("127.0.0.1", host_port),
        EventLog(keep=False),
    )
    fake.start()
    try:
        daemon = Daemon(
            ["run", "--config", str(REPO / "configs" / "rig-udp.yaml"),
             "--set", f"backend.udp.bind=127.0.0.1:{host_port}",
             "--set", f"backend.udp.peer=127.0.0.1:{target_port}",
             "--duration", "2", "--json"],
            child_env(),
        )  # fmt: skip
        try:
            daemon.wait_activated()
            time.sleep(0.5)
            forged = SensorPacket(
                seq=(fake.seq + FORGED_AHEAD) & 0xFFFFFFFF,
                t_ns=time.monotonic_ns(),
                acc_seat=0.0,
                acc_base=0.0,
                rel_disp=0.0,
                i_meas=0.0,
                status=0,
            )
            assert fake._socket is not None
            fake._socket.sendto(pack_sensor(forged), ("127.0.0.1", host_port))
            code, out, err = daemon.finish(timeout_s=60)
        finally:
            daemon.kill()
    finally:
        fake.stop()
    assert code == 0, err[-3000:]
    timing = json.loads(out)["timing"]
    print(
        f"\nforged seq +{FORGED_AHEAD}: missed_slots {timing['missed_slots']}, "
        f"overruns {timing['overruns']}, seq_resyncs {timing.get('seq_resyncs')}"
    )
    # 2 s of 1 kHz: whatever the link did, fewer slots than the run had can be missed.
    assert timing["missed_slots"] < 2000
    assert timing["overruns"] < 2000
