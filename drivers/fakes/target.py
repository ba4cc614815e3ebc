"""A Speedgoat-style target behind the UDP protocol, running the simulated seat.

Each tick (1 kHz on absolute deadlines): drain the socket and keep the newest valid
command packet, advance the seat one tick with the current its ``amp_volts`` make through
the OPA549 stage (or 0 A: heartbeat
timeout, amplifier disabled, thermal shutdown), then send the sensor packet of the new
tick to the host. A host that answers each sensor packet before the next tick therefore
drives the seat exactly as the virtual-clock simulation does: the command answering
sample k is held over tick k -> k+1.

Commands are validated with the same rules as the host applies to sensor packets
(size, magic, version, type, CRC, the tag on an authenticated link, ``seq`` advancing
within the window of :mod:`drivers.sequence`, configured sender) and a rejected command
never reaches the seat; rejections are counted by reason in the summary. With a link key
(the config's ``backend.udp.auth_key_file``, the same file as the host's) every sensor
packet carries its tag.
"""

from __future__ import annotations

import contextlib
import socket
import threading
import time
from typing import IO, Any, Self

from drivers.fakes.far_end import HEARTBEAT_TIMEOUT_S, EventLog, FarEnd
from drivers.fakes.pacer import Pacer
from drivers.link_key import LinkKey
from drivers.opa549 import OPA549, AmplifierSettings
from drivers.sequence import SequenceTracker, Verdict
from drivers.udp import Address, link_key_from_config, parse_address, resolve_ipv4, seq32_step
from drivers.udp_protocol import (
    CommandPacket,
    Reject,
    SensorPacket,
    decode_command,
    pack_sensor,
    packet_size,
)
from drivers.udp_settings import UDP_SETTINGS, UdpSettings
from hal import BackendContext, FakePeer


class FakeTarget(FakePeer):
    """The fake target: a UDP endpoint, a far end and a pacer.

    Parameters
    ----------
    context
        The seat model, the period, the current limit and ``backend.amplifier``.
    bind
        Address the target listens on (the host's ``backend.udp.peer``).
    peer
        The host (its ``backend.udp.bind``): sensor packets go there, and only its
        commands are heard.
    log
        Event log (see :mod:`drivers.fakes.far_end`).
    heartbeat_timeout_s
        Far-end heartbeat.
    thermal_at_s
        Raise the amplifier's thermal flag this long after the start (a drill), or None.
    key
        The link key: tag every sensor packet, hear only tagged commands. None: the
        unauthenticated 40-byte format.
    """

    settings = UDP_SETTINGS

    def __init__(
        self,
        context: BackendContext,
        bind: Address,
        peer: Address,
        log: EventLog,
        heartbeat_timeout_s: float = HEARTBEAT_TIMEOUT_S,
        thermal_at_s: float | None = None,
        key: LinkKey | None = None,
    ) -> None:
        self.period_s = context.limits.period_s
        self.far = FarEnd.for_context(context, log, heartbeat_timeout_s)
        self.amplifier = OPA549(
            context.section("amplifier", AmplifierSettings), context.limits.i_max_a
        )
        self.log = log
        self.bind_address = bind
        self.peer_address = peer
        self.peer = peer
        self.thermal_at_s = thermal_at_s
        self.key = key
        self._recv_size = packet_size(key) + 1  # one over: an oversized datagram is refused
        self.rejects: dict[str, int] = {r.value: 0 for r in Reject}
        self.superseded = 0
        self.seq = 0
        self.last_command: CommandPacket | None = None
        self.command_sequence = SequenceTracker(seq32_step)
        self._thread: threading.Thread | None = None
        self.summary: dict[str, Any] | None = None
        self.max_echo_lag = 0
        self._socket: socket.socket | None = None
        self.stop_event = threading.Event()
        self.pacer = Pacer(self.period_s)

    @classmethod
    def from_context(
        cls,
        context: BackendContext,
        log_stream: IO[str],
        *,
        bind: str | None = None,
        peer: str | None = None,
        thermal_at_s: float | None = None,
        **options: Any,
    ) -> Self:
        """The target the host's ``backend.udp`` settings describe (``seatctl fake-target``).

        It listens where the host sends (``backend.udp.peer``, or ``bind``) and answers
        where the host listens (``backend.udp.bind``, or ``peer``); with
        ``backend.udp.auth_key_file`` the link is authenticated both ways.

        Raises
        ------
        hal.HalConfigurationError
            Naming the option or key whose address or key file cannot be used.
        """
        udp = context.section("udp", UdpSettings)
        bind_address = parse_address(bind or udp.peer, "--bind" if bind else "backend.udp.peer")
        peer_address = parse_address(peer or udp.bind, "--peer" if peer else "backend.udp.bind")
        key = link_key_from_config(udp.auth_key_file)
        log = EventLog(log_stream, keep=False)
        return cls(context, bind_address, peer_address, log, HEARTBEAT_TIMEOUT_S, thermal_at_s, key)

    @property
    def description(self) -> str:
        """Where it listens, where it sends, and whether the link is authenticated."""
        auth = "authenticated" if self.key is not None else "unauthenticated"
        (bind_host, bind_port), (peer_host, peer_port) = self.bind_address, self.peer_address
        return (
            f"listening on {bind_host}:{bind_port}, sending sensor packets to "
            f"{peer_host}:{peer_port} once the host's first command arrives ({auth} link)"
        )

    def request_stop(self) -> None:
        """Ask :meth:`run` to end after its current tick (safe from a signal handler)."""
        self.stop_event.set()

    def open(self) -> Address:
        """Bind; returns the bound address (useful with port 0)."""
        self.peer = resolve_ipv4(self.peer_address, "--peer")
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind(resolve_ipv4(self.bind_address, "--bind"))
        sock.setblocking(False)
        self._socket = sock
        host, port = sock.getsockname()[:2]
        return str(host), int(port)

    def close(self) -> None:
        """Release the socket."""
        if self._socket is not None:
            self._socket.close()
            self._socket = None

    def accept(self, data: bytes, sender: Any, now: float) -> CommandPacket | None:
        """Validate one datagram; a valid command is returned, anything else is counted."""
        if sender != self.peer:
            self.rejects[Reject.SENDER.value] += 1
            return None
        result = decode_command(data, self.key)
        if isinstance(result, Reject):
            self.rejects[result.value] += 1
            return None
        # A restarted host starts its counter again: after a heartbeat's silence the
        # session is over and a run of consecutive commands opens a new one.
        verdict = self.command_sequence.check(result.seq, now)
        if verdict is not Verdict.ACCEPTED:
            self.rejects[verdict.value] += 1
            return None
        return result

    def receive(self, now: float) -> CommandPacket | None:
        """Drain the socket; the newest valid command reaches the far end."""
        assert self._socket is not None
        newest: CommandPacket | None = None
        while True:
            try:
                data, sender = self._socket.recvfrom(self._recv_size)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                continue  # an ICMP error for an earlier send: the host is not up yet
            packet = self.accept(data, sender, now)
            if packet is not None:
                if newest is not None:
                    self.superseded += 1
                newest = packet
        if newest is not None:
            # The analog out drives the OPA549 input: what flows is what the volts make,
            # saturated at the analog out's range, through the host's stage model.
            amps = self.amplifier.coil_current(newest.amp_volts)
            self.far.command(amps, newest.amplifier_enabled, now)
            self.last_command = newest
            lag = (self.seq - newest.echo_seq) & 0xFFFFFFFF
            if lag > self.max_echo_lag and lag < 1 << 31:
                self.max_echo_lag = lag
        return newest

    def send_sample(self) -> None:
        """Measure the seat and send the sensor packet of this tick."""
        assert self._socket is not None
        acc_seat, acc_base, rel_disp, i_meas = self.far.measure()
        self.seq = (self.seq + 1) & 0xFFFFFFFF
        packet = SensorPacket(
            seq=self.seq,
            t_ns=time.monotonic_ns(),
            acc_seat=acc_seat,
            acc_base=acc_base,
            rel_disp=rel_disp,
            i_meas=i_meas,
            status=self.far.status_bits,
        )
        # The host not listening yet (ECONNREFUSED) or gone: the target keeps pacing.
        with contextlib.suppress(OSError):
            self._socket.sendto(pack_sensor(packet, self.key), self.peer)

    def send_datagram(self, data: bytes) -> None:
        """Send ``data`` as it is to the host from the target's own socket.

        For drills and attack replays: a datagram sent this way carries exactly the
        target's source address and port, as a spoofed one on the rig's network would.
        """
        assert self._socket is not None
        self._socket.sendto(data, self.peer)

    def run(self, duration_s: float | None = None) -> dict[str, Any]:
        """Pace at 1 kHz until ``duration_s`` has passed or :attr:`stop_event` is set.

        Returns
        -------
        dict
            The summary (also emitted as the log's ``summary`` event).
        """
        if self._socket is None:
            self.open()
        start = self.pacer.start()
        self.log.emit(
            "start",
            start,
            period_s=self.period_s,
            bind=list(self.bind_address),
            peer=list(self.peer),
            heartbeat_timeout_s=self.far.heartbeat_timeout_s,
            authenticated=self.key is not None,
        )
        self.send_sample()
        end = None if duration_s is None else start + duration_s
        while not self.stop_event.is_set():
            now = self.pacer.wait()
            if end is not None and now >= end:
                break
            if self.thermal_at_s is not None and now - start >= self.thermal_at_s:
                self.far.set_thermal(True, now)
            self.receive(now)
            self.far.advance(now)
            self.send_sample()
        summary = self.far.summary(
            rejects=dict(self.rejects),
            superseded=self.superseded,
            sensor_packets=self.seq,
            skipped_slots=self.pacer.skipped_slots,
            max_late_s=self.pacer.max_late_s,
            max_echo_lag_ticks=self.max_echo_lag,
            duration_s=time.monotonic() - start,
        )
        self.log.emit("summary", time.monotonic(), **summary)
        self.log.flush()
        self.summary = summary
        return summary

    def start(self) -> None:
        """Open and run in a daemon thread (in-process tests)."""
        if self._socket is None:
            self.open()
        self._thread = threading.Thread(target=self.run, name="fake-target", daemon=True)
        self._thread.start()

    def stop(self, timeout_s: float = 5.0) -> dict[str, Any] | None:
        """Stop the thread and close the socket; returns the summary."""
        self.stop_event.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
        self.close()
        return self.summary
