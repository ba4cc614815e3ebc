"""Issue 12, item 12, replayed: staleness is the age of the newest sample, not one read.

The review ran the CAN link with 1 ms frames and ``runtime.input_timeout_s: 0.001``: a
frame about 0.15 ms late was a timed-out read and a stale tick, and a loaded machine had
stale trips (brief drops to 0 A). Here a real ``seatctl run`` with the shipped rig configs
runs against the real fakes (the UDP target on loopback sockets; the CAN board on
python-can's ``virtual`` bus, reached over the socketcand relay) whose frames are each
sent up to half a period late, at random. Every
such frame must be served as a fresh sample (no read timeouts, no stale trip); when the
stream really stops, the watchdog must reach 0 A once the newest sample is
``watchdog.stale_age_s`` old, not before, and not much after.

The fakes run in a thread of the test process; a loaded 2-core VM can still pause it for
several milliseconds. Such pauses are genuine gaps in the stream: the fake records every
send, and each gap of 4 ms or more is allowed to cost what a real gap costs (a few read
timeouts, one stale trip). Jitter alone costs nothing.
"""

from __future__ import annotations

import itertools
import json
import random
import signal
import socket
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import can
import pytest
from seatctl_children import REPO, Daemon, child_env, free_udp_port, warm_kernels

from drivers.fakes.can_board import FakeCanBoard
from drivers.fakes.far_end import HEARTBEAT_TIMEOUT_S, EventLog
from drivers.fakes.pacer import Pacer
from drivers.fakes.socketcand import SocketcandServer
from drivers.fakes.target import FakeTarget
from seatctl.config import load_config
from seatctl.runtime.backends import context_for

JITTER_OF_PERIOD = 0.5
#: A pause of the fake this long is a real gap in the stream, not jitter.
GAP_S = 0.004
PASSIVE = ["--set", "controller.name=passive", "--set", "controller.passive_current_a=1.0"]


class JitteredPacer(Pacer):
    """The fakes' 1 kHz pacer with each tick released up to ``jitter_s`` late, at random.

    Deadlines stay absolute, so the mean rate is exactly 1 kHz; :attr:`sent` keeps the
    monotonic time of every release that sent frames (the fake sends right after), and
    :attr:`woke` that of every release, silent or not (the far end stamps what it applies
    with it, so a gap there is a pause of the fake itself).
    While :attr:`silent` is set the far end keeps applying commands but sends nothing.
    """

    def __init__(self, period_s: float, jitter_s: float, seed: int) -> None:
        super().__init__(period_s)
        self.jitter_s = jitter_s
        self.rng = random.Random(seed)
        self.sent: list[float] = []
        self.woke: list[float] = []
        self.silent = False
        #: Off when something downstream (the CAN relay) notes the send times instead.
        self.record = True

    def wait(self) -> float:
        now = super().wait()
        release = self.deadline + self.rng.uniform(0.0, self.jitter_s)
        while now < release:
            time.sleep(release - now)
            now = time.monotonic()
        self.woke.append(now)
        if not self.silent and self.record:
            self.sent.append(now)
        return now


class TimedSocketcandServer(SocketcandServer):
    """The socketcand relay, noting when each sensor frame leaves for the host.

    The relay is three Python threads of this process: its own pauses are gaps of the
    stream as the host sees it, so on CAN the gaps are measured here, not at the board.
    """

    def __init__(self, channel: str, sensors_id: int) -> None:
        super().__init__(channel)
        self.sensors_id = sensors_id
        self.sent: list[float] = []

    def _to_client(self, conn: socket.socket, bus: can.BusABC, done: threading.Event) -> None:
        while not done.is_set() and not self._stop.is_set():
            msg = bus.recv(timeout=0.05)
            if msg is None or msg.is_error_frame:
                continue
            text = (
                f"< frame {msg.arbitration_id:03X} {msg.timestamp:.6f} {msg.data.hex().upper()} >"
            )
            try:
                conn.sendall(text.encode("ascii"))
            except OSError:
                return
            if msg.arbitration_id == self.sensors_id:
                self.sent.append(time.monotonic())


def _silenceable(fake: Any, pacer: JitteredPacer, send_name: str) -> None:
    send = getattr(fake, send_name)

    def maybe_send() -> None:
        if not pacer.silent:
            send()

    setattr(fake, send_name, maybe_send)


@contextmanager
def jittered_far_end(kind: str, jitter_s: float) -> Iterator[tuple[Any, JitteredPacer, list[str]]]:
    """The fake of ``kind`` in a thread of this process, with a jittered pacer; yields it,
    the pacer and the ``seatctl run`` arguments that reach it."""
    log = EventLog()
    config = load_config(None, [])
    period_s = config.runtime.period_s
    pacer = JitteredPacer(period_s, jitter_s, seed=12)
    if kind == "udp":
        host_port, target_port = free_udp_port(), free_udp_port()
        fake: Any = FakeTarget(
            context_for(FakeTarget, config),
            ("127.0.0.1", target_port),
            ("127.0.0.1", host_port),
            log,
        )
        args = ["--config", str(REPO / "configs" / "rig-udp.yaml"),
                "--set", f"backend.udp.bind=127.0.0.1:{host_port}",
                "--set", f"backend.udp.peer=127.0.0.1:{target_port}"]  # fmt: skip
        _silenceable(fake, pacer, "send_sample")
        fake.pacer = pacer
        fake.start()
        try:
            yield fake, pacer, args
        finally:
            fake.stop()
        return
    channel = f"stale-age-{random.randrange(1 << 30)}"
    board_bus = can.Bus(interface="virtual", channel=channel)
    fake = FakeCanBoard(context_for(FakeCanBoard, config), board_bus, log)
    server = TimedSocketcandServer(channel, fake.codec.sensors_id)
    pacer.sent = server.sent  # what the host is sent, after the relay
    pacer.record = False
    args = ["--config", str(REPO / "configs" / "rig-can.yaml"),
            "--set", "backend.can.interface=socketcand", "--set", f"backend.can.channel={channel}",
            "--set", f"backend.can.port={server.port}"]  # fmt: skip
    _silenceable(fake, pacer, "send_frames")
    fake.pacer = pacer
    server.start()
    fake.start()
    try:
        yield fake, pacer, args
    finally:
        fake.stop()
        server.stop()
        board_bus.shutdown()


def _gaps(sent: list[float]) -> list[float]:
    return [b - a for a, b in itertools.pairwise(sent) if b - a >= GAP_S]


@pytest.fixture(scope="module")
def kernels_warm() -> None:
    warm_kernels()


def _jittered_run(kind: str, run_s: float, silent_for_s: float) -> dict[str, Any]:
    """``seatctl run`` against the jittered fake for ``run_s`` after activation, the last
    ``silent_for_s`` of it with the fake silent, then SIGTERM."""
    with jittered_far_end(kind, JITTER_OF_PERIOD * 0.001) as (fake, pacer, args):
        daemon = Daemon(["run", *args, *PASSIVE, "--json"], child_env())
        try:
            daemon.wait_activated()
            loop_start = time.monotonic()
            time.sleep(run_s - silent_for_s)
            if silent_for_s > 0.0:
                _wait_armed(fake.far)
                pacer.silent = True
                time.sleep(silent_for_s)
            daemon.proc.send_signal(signal.SIGTERM)
            code, out, err = daemon.finish(timeout_s=60)
        finally:
            daemon.kill()
        assert code == 0, err[-3000:]
        sent = [t for t in pacer.sent if t >= loop_start]
        applied = [e for e in fake.far.log.of("applied") if e["t"] >= loop_start]
    return {
        "payload": json.loads(out),
        "sent": sent,
        "woke": [t for t in pacer.woke if t >= loop_start],
        "gaps": _gaps(sent),
        "applied": applied,
        # Every change, also those before the loop started: a host armed before then and
        # steady since has no change inside the run.
        "applied_all": list(fake.far.log.of("applied")),
    }


def _wait_armed(far: Any, timeout_s: float = 10.0) -> None:
    """Until the far end has carried 1 A for 50 ms (a loaded VM's own pauses can have the
    watchdog holding 0 A at any moment; the silence must start from an armed host)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        changes = far.log.of("applied")
        if far.applied_a == 1.0 and changes and time.monotonic() - changes[-1]["t"] > 0.05:
            return
        time.sleep(0.005)
    raise AssertionError("the host never stayed armed for 50 ms: is the machine overloaded?")


def _print(kind: str, run: dict[str, Any]) -> None:
    payload = run["payload"]
    gaps: list[float] = run["gaps"]
    print(
        f"\n{kind}: {len(run['sent'])} frames released up to {JITTER_OF_PERIOD} period late, "
        f"read timeouts {payload['backend_counters']['read_timeouts']}, "
        f"trips {payload['watchdog_trips']}; the stream's own gaps >= {GAP_S * 1e3:.0f} ms: "
        f"{len(gaps)} (longest {max(gaps, default=0.0) * 1e3:.1f} ms)"
    )


@pytest.mark.usefixtures("kernels_warm")
@pytest.mark.parametrize("kind", ["udp", "can"])
def test_jittered_frames_are_fresh_samples_and_a_silent_stream_trips_at_its_age(
    kind: str,
) -> None:
    run = _jittered_run(kind, run_s=3.5, silent_for_s=0.5)
    _print(kind, run)
    payload = run["payload"]
    trips = payload["watchdog_trips"]
    timeouts = payload["backend_counters"]["read_timeouts"]
    gaps: list[float] = run["gaps"]
    config = load_config(REPO / "configs" / f"rig-{kind}.yaml")
    # While the stream ran, a late frame was only late: only the fake's own pauses
    # (measured) may cost a trip. The silence at the end is the one expected trip.
    assert trips["stale"] - 1 <= len(gaps), trips
    # Read timeouts: one per input_timeout_s of the final silence, a few per real pause.
    # The old 1 ms reads gave one for about every third jittered frame.
    silence = 1.5 * 0.5 / config.runtime.input_timeout_s
    assert timeouts <= silence + 10 * len(gaps) + 2, timeouts

    # The stream stops: 0 A when the newest sample is stale_age_s old, not earlier.
    last_sent = run["sent"][-1]
    armed = [e for e in run["applied_all"] if e["t"] <= last_sent]
    assert armed and armed[-1]["current_a"] == 1.0, "not armed when the stream stopped"
    zero = next(e for e in run["applied"] if e["t"] > last_sent and e["current_a"] == 0.0)
    delay_s = zero["t"] - last_sent
    age_s = config.watchdog.stale_age_s
    # The far end stamps the zero when its pacer woke it: its own pause between the last
    # frame and the zero (a thread of this process) delays the stamp, not the host.
    woke = [t for t in run["woke"] if last_sent < t <= zero["t"]]
    fake_gap_s = max((b - a for a, b in itertools.pairwise([last_sent, *woke])), default=0.0)
    print(f"{kind}: last frame -> 0 A at the far end in {delay_s * 1e3:.2f} ms, cause "
          f"{zero['cause']} (watchdog.stale_age_s {age_s * 1e3:.1f} ms; the fake's longest "
          f"pause meanwhile {fake_gap_s * 1e3:.1f} ms)")  # fmt: skip
    if trips["stall"] == 0:
        # A loop that never fell behind ticked through the silence, so the newest sample's
        # age reached stale_age_s: the age watchdog tripped. (After a stall the age starts
        # again at the resume, and one lasting the whole silence leaves only its own trip.)
        assert trips["stale"] >= 1, trips
    if trips["overrun"] == 0 and trips["stall"] == 0:
        # Not earlier than the age: nothing else (a burst of the relay counted as missed
        # samples, a stall of the VM) tripped the watchdog in this run.
        assert delay_s >= age_s
        if fake_gap_s < GAP_S:
            # Host and fake kept their pace: the zero is the host's (not the far end's own
            # heartbeat, 50 ms after the last command), and it came soon after the age.
            assert zero["cause"] != "heartbeat", zero
            assert delay_s <= 10 * age_s
    # On any host 0 A arrived: the host's own, or, for a host off the CPU, the far end's
    # heartbeat 50 ms after the host's last command, which comes at most stale_age_s after
    # the last frame; plus the far end's tick, jitter and its own measured pause.
    assert delay_s <= age_s + HEARTBEAT_TIMEOUT_S + 2 * config.runtime.period_s + fake_gap_s


@pytest.mark.slow
@pytest.mark.usefixtures("kernels_warm")
@pytest.mark.parametrize("kind", ["udp", "can"])
def test_a_minute_of_jittered_frames_has_no_stale_trip(kind: str) -> None:
    run = _jittered_run(kind, run_s=60.0, silent_for_s=0.0)
    _print(kind, run)
    payload = run["payload"]
    gaps: list[float] = run["gaps"]
    timeouts = payload["backend_counters"]["read_timeouts"]
    assert payload["watchdog_trips"]["stale"] <= len(gaps)
    assert timeouts <= 10 * len(gaps)
    if not gaps:
        assert payload["watchdog_trips"]["stale"] == 0 and timeouts == 0
