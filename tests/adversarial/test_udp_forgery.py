"""Forged UDP datagrams against the real daemon (issue 12, item 3), replayed end to end.

The daemon is a real ``seatctl run --backend udp`` process. The target is the fake
target that ``seatctl fake-target`` runs (:class:`drivers.fakes.target.FakeTarget`), here
in a thread of the test process so that the forged datagrams leave from the target's own
socket: the same source address and port as the real stream, which is what anyone on the
rig's network can write and what the daemon's address filter cannot tell apart. Every
forged packet has a valid CRC.

What the review found on the unauthenticated link, and what these tests hold against:

- one datagram with a sequence number far ahead became the new base: the real stream was
  refused for 50 ms (a stale trip) and ``missed_slots`` jumped by billions;
- forged samples of +-20 m/s^2 at 1 kHz for 1 s drove 969 ticks of control; with a link
  key they must all be refused as ``reject_auth`` and reach nothing.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from seatctl_children import free_udp_port

from drivers.fakes.far_end import EventLog
from drivers.fakes.target import FakeTarget
from drivers.link_key import LinkKey, load_key_file
from drivers.udp_protocol import SensorPacket, pack_sensor
from seatctl.config import load_config
from seatctl.io.recording import read_recording
from seatctl.runtime.backends import context_for

REPO = Path(__file__).resolve().parents[2]
RIG = REPO / "configs" / "rig-udp.yaml"
RUN_S = 3.0
#: Ticks after an attack in which no watchdog trip may start. On the old code the stale
#: trip came within ~20 ms of the forged datagram.
AFTER_TICKS = 100
FORGED_ACC_M_S2 = 20.0
#: Half-period of the forged square wave [packets]: 5 Hz, near the seat's resonance.
FORGED_HALF_PERIOD = 100


def _private_key_file(tmp_path: Path) -> Path:
    path = tmp_path / "link.key"
    path.write_bytes(os.urandom(32))
    path.chmod(0o600)
    return path


@dataclass
class Session:
    """The fake target in a thread and the daemon as a child process."""

    fake: FakeTarget
    daemon: subprocess.Popen[str]
    record: Path
    stderr: list[str] = field(default_factory=list)
    activated: threading.Event = field(default_factory=threading.Event)

    def read_stderr(self) -> None:
        assert self.daemon.stderr is not None
        for line in self.daemon.stderr:
            self.stderr.append(line)
            if '"activated"' in line:
                self.activated.set()

    def wait_activated(self) -> None:
        deadline = time.monotonic() + 180
        while not self.activated.wait(0.1):
            assert self.daemon.poll() is None and time.monotonic() < deadline, (
                "daemon did not activate:\n" + "".join(self.stderr)
            )

    def finish(self) -> dict[str, Any]:
        out, _ = self.daemon.communicate(timeout=120)
        assert self.daemon.returncode == 0, "".join(self.stderr)[-4000:]
        payload: dict[str, Any] = json.loads(out)
        return payload


@contextmanager
def link(tmp_path: Path, key_file: Path | None = None) -> Iterator[Session]:
    """A daemon on rig-udp.yaml talking to an in-process fake target on free ports."""
    host_port, target_port = free_udp_port(), free_udp_port()
    overrides = [
        f"backend.udp.bind=127.0.0.1:{host_port}",
        f"backend.udp.peer=127.0.0.1:{target_port}",
        # SCHED_FIFO where allowed (a refused privilege is logged and ignored): the tests
        # are about packets, and a daemon descheduled for 20 ms would trip by itself.
        "runtime.rt_priority=20",
        # 20 ms without an accepted sample trips: the 50 ms the old code refused the real
        # stream for trips, and a machine's hiccup rarely does.
        "runtime.input_timeout_s=0.005",
        "watchdog.stale_age_s=0.02",
    ]
    if key_file is not None:
        overrides.append(f"backend.udp.auth_key_file={key_file}")
    config = load_config(RIG, overrides)
    key = None if key_file is None else load_key_file(str(key_file), "test key")
    fake = FakeTarget(context_for(FakeTarget, config), ("127.0.0.1", target_port),
                      ("127.0.0.1", host_port), EventLog(keep=False), key=key)  # fmt: skip
    fake.start()
    record = tmp_path / "run.h5"
    sets = [arg for o in overrides for arg in ("--set", o)]
    env = {k: v for k, v in os.environ.items() if k not in ("NOTIFY_SOCKET", "WATCHDOG_USEC")}
    daemon = subprocess.Popen(
        [sys.executable, "-m", "seatctl.cli", "run", "--config", str(RIG), "--backend", "udp",
         *sets, "--duration", str(RUN_S), "--record", str(record), "--json"],
        cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    session = Session(fake, daemon, record)
    reader = threading.Thread(target=session.read_stderr, daemon=True)
    reader.start()
    try:
        yield session
    finally:
        if daemon.poll() is None:
            daemon.kill()
            daemon.wait()
        reader.join(5)
        fake.stop()


def _rows(record: Path) -> dict[str, npt.NDArray[np.float64]]:
    return read_recording(record).channels


def _first_row_after(seq: npt.NDArray[np.float64], target_seq: int) -> int:
    """Index of the first row whose sample came after the target's ``target_seq``."""
    later = np.flatnonzero(seq > target_seq)
    assert later.size, f"no sample after seq {target_seq} was recorded"
    return int(later[0])


def _trips_starting(latched: npt.NDArray[np.float64], i0: int, i1: int) -> int:
    """Watchdog trips (latched rising from 0 to 1) in rows ``i0`` to ``i1``."""
    window = latched[max(i0 - 1, 0) : i1] > 0
    return int(np.count_nonzero(window[1:] & ~window[:-1]))


def _sleep_until(t: float) -> None:
    while (left := t - time.monotonic()) > 0:
        time.sleep(min(left, 0.0005))


def test_one_datagram_far_ahead_neither_silences_the_stream_nor_moves_the_counters(
    tmp_path: Path,
) -> None:
    attacks: list[int] = []  # the target's seq when each forged datagram left
    with link(tmp_path) as s:
        s.wait_activated()
        start = time.monotonic()
        for k, at_s in enumerate((0.8, 1.4, 2.0)):
            _sleep_until(start + at_s)
            seq = s.fake.seq
            forged = SensorPacket((seq + 2**30 + 7 * k) & 0xFFFFFFFF, time.monotonic_ns(),
                                  0.0, 0.0, 0.0, 0.0, 0)  # fmt: skip
            s.fake.send_datagram(pack_sensor(forged))
            attacks.append(seq)
        result = s.finish()
    counters, timing = result["backend_counters"], result["timing"]
    print(f"\nforged far-ahead datagrams: {len(attacks)}; counters {counters}; "
          f"trips {result['watchdog_trips']}; missed_slots {timing['missed_slots']}")  # fmt: skip
    # A paused host's full socket buffer may also drop real frames, and a gap of more
    # than MAX_ADVANCE costs a few seq_jump refusals of its own.
    if _kept_pace(result):
        assert counters["reject_seq_jump"] == len(attacks)
    else:
        assert counters["reject_seq_jump"] >= len(attacks)
    # The old code took the forged number as the base and refused the real stream behind
    # it as not advancing (about 50 packets per attack).
    assert counters["reject_sequence"] == 0
    assert timing["missed_slots"] < 100_000  # the old code: about 2**30 per attack
    _assert_the_stream_went_on(result, _rows(s.record), attacks)


def _kept_pace(result: dict[str, Any]) -> bool:
    """True when the daemon's loop kept its 1 kHz pace: no stall, overrun or read timeout.

    A host descheduled for 10 ms or more trips by itself, thins the stream it reads (the
    input backlog is bounded) and lets the kernel drop datagrams from a full buffer; the
    checks that only a host keeping its pace can pass are made where this holds.
    """
    trips, counters = result["watchdog_trips"], result["backend_counters"]
    return trips["stall"] == trips["overrun"] == counters["read_timeouts"] == 0


def _assert_the_stream_went_on(
    result: dict[str, Any], rows: dict[str, npt.NDArray[np.float64]], attacks: list[int]
) -> None:
    """After each attack (the target's seq when it was sent) the loop took the target's
    next samples and no forged number became a sample; on a host that kept its pace, at
    once, nearly every tick, and with no trip."""
    seq = rows["seq"]
    assert seq.max() < attacks[-1] + 10 * RUN_S * 1000  # no forged number was ever a sample
    kept_pace = _kept_pace(result)
    for at in attacks:
        i = _first_row_after(seq, at)
        fresh = rows["fresh"][i : i + AFTER_TICKS] > 0
        fresh_seq = seq[i : i + AFTER_TICKS][fresh]
        assert fresh_seq.size, f"no fresh sample after the attack at seq {at}"
        assert np.all(np.diff(fresh_seq) > 0)
        if not kept_pace:
            # The old code's refusals of the real stream show in reject_sequence, which
            # the callers assert on every run.
            continue
        # The old code refused about 50 of the next 100 samples and tripped stale.
        assert fresh_seq[0] <= at + 5
        assert np.count_nonzero(fresh) >= 0.8 * AFTER_TICKS, (
            f"the stream thinned after the attack at seq {at}: "
            f"{np.count_nonzero(fresh)} fresh of {AFTER_TICKS}"
        )
        trips = _trips_starting(rows["latched"], i, i + AFTER_TICKS)
        assert trips == 0, f"the watchdog tripped after the attack at seq {at}"


class Forger:
    """Forged sensor packets from the target's socket at about 1 kHz: a +-20 m/s^2 square
    wave of 5 Hz on the seat's accelerometer, the opposite on the base's.

    Parameters
    ----------
    fake
        The target whose socket and sequence numbers are used.
    ahead
        How far ahead of the target's last sequence number each forged packet is.
    wrong_key
        Odd packets carry this key's tag (a forger with a wrong key); even ones none.
    """

    def __init__(self, fake: FakeTarget, ahead: int, wrong_key: LinkKey | None) -> None:
        self.fake = fake
        self.ahead = ahead
        self.wrong_key = wrong_key
        self.sent = 0
        self.first_seq = -1
        self.last_seq = -1

    def run(self, duration_s: float) -> None:
        period_s = 0.001
        start = time.monotonic()
        n = 0
        self.first_seq = self.fake.seq
        while (now := time.monotonic()) < start + duration_s:
            acc = FORGED_ACC_M_S2 if (n // FORGED_HALF_PERIOD) % 2 == 0 else -FORGED_ACC_M_S2
            seq = (self.fake.seq + self.ahead) & 0xFFFFFFFF
            packet = SensorPacket(seq, time.monotonic_ns(), acc, -acc, 0.0, 0.0, 0)
            key = self.wrong_key if n % 2 else None
            self.fake.send_datagram(pack_sensor(packet, key))
            self.sent += 1
            n += 1
            _sleep_until(max(now + 0.0002, start + n * period_s))
        self.last_seq = self.fake.seq


def _forged_rows(rows: dict[str, npt.NDArray[np.float64]]) -> npt.NDArray[np.bool_]:
    return np.abs(rows["acc_seat"]) == FORGED_ACC_M_S2


def test_with_a_key_forged_samples_at_1_khz_drive_no_control(tmp_path: Path) -> None:
    with link(tmp_path, _private_key_file(tmp_path)) as s:
        s.wait_activated()
        time.sleep(0.8)
        forger = Forger(s.fake, ahead=1, wrong_key=LinkKey(os.urandom(32)))
        forger.run(1.0)
        result = s.finish()
        fake_rejects = dict(s.fake.rejects)
    counters = result["backend_counters"]
    rows = _rows(s.record)
    forged = _forged_rows(rows)
    i0 = _first_row_after(rows["seq"], forger.first_seq)
    i1 = _first_row_after(rows["seq"], forger.last_seq)
    during = slice(i0, i1)
    print(f"\nforged packets sent {forger.sent} (half untagged, half with a wrong key); "
          f"counters {counters}; trips {result['watchdog_trips']}; rows forged {forged.sum()}; "
          f"i_cmd during the attack {rows['i_cmd'][during].min():.3f}.."
          f"{rows['i_cmd'][during].max():.3f} A over {i1 - i0} ticks")  # fmt: skip
    assert forger.sent > 500
    assert not forged.any(), "a forged sample reached the loop"
    assert counters["reject_sequence"] == 0
    assert rows["i_cmd"][during].max() > 0.0
    if _kept_pace(result):
        # Every forged packet refused, for its tag; the controller kept running on the
        # real stream: armed throughout.
        assert counters["reject_auth"] == forger.sent
        assert counters["reject_seq_jump"] == 0
        assert _trips_starting(rows["latched"], i0, i1 + AFTER_TICKS) == 0
        assert rows["fresh"][during].mean() > 0.9
    else:
        # A paused host's full socket buffer drops datagrams, forged ones among them.
        assert 0.8 * forger.sent <= counters["reject_auth"] <= forger.sent
        assert rows["fresh"][during].mean() > 0.5
    # And the far end heard the daemon's tagged commands, none refused.
    assert fake_rejects["auth"] == 0 and fake_rejects["sequence"] == 0


def test_without_a_key_the_address_filter_is_no_authentication(tmp_path: Path) -> None:
    """The limit the threat model states: with a valid CRC and the target's address, a
    forger who stays ahead of the real stream feeds the controller. Only the key stops it."""
    with link(tmp_path) as s:
        s.wait_activated()
        time.sleep(0.8)
        forger = Forger(s.fake, ahead=2, wrong_key=None)
        forger.run(1.0)
        result = s.finish()
    rows = _rows(s.record)
    forged = _forged_rows(rows)
    controlled = forged & (rows["i_cmd"] > 0.0)
    print(f"\nunauthenticated link: {forger.sent} forged packets sent, {int(forged.sum())} "
          f"ticks ran on forged samples, {int(controlled.sum())} of them with current on "
          f"(up to {rows['i_cmd'][forged].max(initial=0.0):.2f} A); counters "
          f"{result['backend_counters']}")  # fmt: skip
    assert forged.sum() > 100
