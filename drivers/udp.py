"""The UDP link to a Speedgoat target (docs/design.md 10, ``udp``): sensors in, commands out.

The daemon binds ``backend.udp.bind`` and hears only ``backend.udp.peer``; every other
datagram is dropped and counted by reason (:class:`drivers.udp_protocol.Reject`).
The wire format lives in :mod:`drivers.udp_protocol`, shared with the fake target.
With ``backend.udp.auth_key_file`` set, both directions carry an HMAC tag and a packet
without the right one is refused (``reject_auth``); the protocol module's docstring says
what that protects against and what it does not.

Pacing (``runtime.pacing``):

``input``
    The target paces the loop. :meth:`UdpSensorPort.read` blocks on the socket for up to
    ``timeout_s`` until a valid sensor packet arrives. Queued packets are returned in
    order, one per read: the estimator integrates one sample per tick, and a skipped
    sample is an integration error, while a host that fell behind by a tick or two
    catches up within a few fast reads. Only a backlog beyond ``MAX_BACKLOG`` packets
    (the host stalled) is dropped, oldest first, and counted as ``rx_superseded``.
``clock``
    The host's timer paces the loop. ``read`` never blocks: it drains the socket and
    returns the newest valid packet; the older ones are dropped and counted as
    ``rx_superseded``. On a timer the host has its own period, so an older sample only
    describes a seat that no longer exists and answering it would delay every later
    command by a tick.

A non-zero ``rx_superseded`` on a rig means the host fell behind the target; the
sequence numbers in the samples show by how much.

A sample is never returned twice, because a packet whose ``seq`` does not advance is
rejected (``reject_sequence``). A packet whose ``seq`` jumps more than a few ahead is
rejected too (``reject_seq_jump``) unless it completes a run of consecutive packets no
farther ahead than :data:`drivers.sequence.MAX_JUMP` (:mod:`drivers.sequence`): neither
one forged number nor a forged run of far numbers can silence the real stream or move
the counters. After ``resync_after_s`` of silence from the peer a run of
consecutive packets is accepted whatever its numbers, so a restarted target (whose
counter starts again from zero) is heard again without restarting the daemon.
"""

from __future__ import annotations

import contextlib
import errno
import math
import select
import socket
import time
from collections import deque
from typing import Any, Self

import structlog

from drivers.link_backend import LinkBackend
from drivers.link_key import LinkKey, load_key_file
from drivers.opa549 import OPA549, AmplifierPort
from drivers.sensor_frame import to_sample
from drivers.sequence import SequenceTracker, Verdict
from drivers.udp_protocol import (
    FLAG_AMPLIFIER_ENABLE,
    FLAG_HOST_SAFE,
    CommandPacket,
    Reject,
    SensorPacket,
    decode_sensor,
    pack_command,
    packet_size,
)
from drivers.udp_settings import UDP_SETTINGS, UdpSettings
from hal import BackendContext, HalConfigurationError, HalConnectionError, Sample, SensorPort
from hal.limits import I_MAX_HARD_LIMIT_A

_log = structlog.get_logger("drivers.udp")

#: Input pacing: queued samples beyond this many are dropped (oldest first) to catch up.
MAX_BACKLOG = 3

Address = tuple[str, int]

#: The config key naming the link's key file.
AUTH_KEY_FILE_KEY = "backend.udp.auth_key_file"


def parse_address(text: str, key: str) -> Address:
    """``host:port`` -> ``(host, port)``.

    Raises
    ------
    HalConfigurationError
        Naming ``key`` when the text is not ``host:port`` with a port in 0..65535.
    """
    host, sep, port_text = text.rpartition(":")
    if not sep or not host or not port_text.isdigit() or not 0 <= int(port_text) <= 65535:
        raise HalConfigurationError(f"{key}: expected host:port, got {text!r}")
    return host, int(port_text)


def resolve_ipv4(address: Address, key: str) -> Address:
    """The numeric IPv4 socket address for ``address`` (what ``recvfrom`` reports)."""
    try:
        infos = socket.getaddrinfo(address[0], address[1], socket.AF_INET, socket.SOCK_DGRAM)
    except OSError as exc:
        raise HalConfigurationError(f"{key}: cannot resolve {address[0]!r}: {exc}") from exc
    host, port = infos[0][4][:2]
    return str(host), int(port)


def seq32_step(seq: int, last: int) -> int:
    """How far u32 ``seq`` is ahead of ``last`` (:class:`SequenceTracker`'s step).

    RFC 1982 serial-number arithmetic: 0 or negative when ``seq`` does not advance, and
    wrap-around from 2**32 - 1 to 0 advances by one (a u32 lasts 49 days at 1 kHz).
    """
    diff = (seq - last) & 0xFFFFFFFF
    return diff if diff < 0x80000000 else diff - 0x100000000


def link_key_from_config(path: str) -> LinkKey | None:
    """The key of ``backend.udp.auth_key_file`` (empty: no authentication).

    Raises
    ------
    HalConfigurationError
        When the key file cannot be used (:func:`drivers.link_key.load_key_file`).
    """
    return load_key_file(path, AUTH_KEY_FILE_KEY) if path else None


def _log_sparsely(count: int) -> bool:
    # The 1st, 2nd, 4th, ... and 10th, 100th, ... occurrence: never once per tick.
    return count & (count - 1) == 0 or math.log10(count).is_integer()


REJECT_KEYS = tuple(f"reject_{r.value}" for r in Reject)
COUNTER_KEYS = (
    "rx_ok",
    "rx_superseded",
    *REJECT_KEYS,
    "rx_errors",
    "read_timeouts",
    "tx_ok",
    "tx_errors",
)


class UdpSensorPort(SensorPort):
    """Sensor packets from the target, validated; the newest valid one per read."""

    def __init__(self, backend: UdpBackend) -> None:
        self._backend = backend
        self.sequence = SequenceTracker(seq32_step)
        self._pending: deque[SensorPacket] = deque()
        # One byte more than a packet: an oversized datagram then arrives truncated to one
        # byte over and is refused for its size instead of being cut down to a plausible one.
        self._recv_size = packet_size(backend.key) + 1

    def _accept(self, data: bytes, sender: Any) -> SensorPacket | None:
        backend = self._backend
        counters = backend.counts
        # The sender is checked first: a valid packet from the wrong host is the case that
        # matters (a second target, a replay tool on the network), and it must never be
        # parsed as ours.
        if sender != backend.peer:
            counters["reject_sender"] += 1
            return None
        # Authenticated before the sequence check: only the peer's own packets may move
        # the tracker, or forged ones could break up the runs a resync needs.
        result = decode_sensor(data, backend.key)
        if isinstance(result, Reject):
            counters["reject_" + result.value] += 1
            if result is Reject.AUTH and _log_sparsely(counters["reject_auth"]):
                _log.warning("udp_auth_rejected", peer=sender, size=len(data),
                             rejected=counters["reject_auth"])  # fmt: skip
            return None
        verdict = self.sequence.check(result.seq, time.monotonic())
        if verdict is not Verdict.ACCEPTED:
            counters["reject_" + verdict.value] += 1
            return None
        counters["rx_ok"] += 1
        return result

    def _drain(self, sock: socket.socket) -> None:
        pending = self._pending
        counters = self._backend.counts
        while True:
            try:
                data, sender = sock.recvfrom(self._recv_size)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                # ECONNREFUSED and friends: an ICMP error for an earlier send, reported on
                # this socket; nothing to read, and the link may well be fine. One per read:
                # a persistent error must not spin the tick.
                counters["rx_errors"] += 1
                return
            packet = self._accept(data, sender)
            if packet is not None:
                pending.append(packet)

    def _take(self) -> SensorPacket | None:
        pending = self._pending
        if not pending:
            return None
        counters = self._backend.counts
        if self._backend.pacing == "clock":
            counters["rx_superseded"] += len(pending) - 1
            packet = pending[-1]
            pending.clear()
            return packet
        while len(pending) > MAX_BACKLOG:
            pending.popleft()
            counters["rx_superseded"] += 1
        return pending.popleft()

    def read(self, timeout_s: float) -> Sample | None:
        """The next fresh sample, or None (see the module docstring for the pacing)."""
        sock = self._backend.transport
        self._drain(sock)
        packet = self._take()
        if packet is None and self._backend.pacing == "input":
            deadline = time.monotonic() + timeout_s
            while packet is None:
                remaining = deadline - time.monotonic()
                if remaining <= 0.0:
                    break
                with contextlib.suppress(InterruptedError):
                    select.select([sock], [], [], remaining)
                self._drain(sock)
                packet = self._take()
        if packet is None:
            self._backend.counts["read_timeouts"] += 1
            return None
        self._backend.amplifier_port.report_status_bits(packet.status, packet.i_meas)
        return to_sample(packet, packet.seq, packet.t_ns * 1e-9, packet.i_meas, packet.status)


class UdpCommandLink:
    """Carries the amplifier setpoint to the target in the command packet.

    ``amp_volts`` is what the target's analog out puts on the OPA549 input; ``current_a``
    travels alongside for the target's logs and plausibility checks.
    """

    def __init__(self, backend: UdpBackend) -> None:
        self._backend = backend
        self.seq = 0
        self.last_packet: CommandPacket | None = None

    def send_setpoint(self, current_a: float, volts: float, enabled: bool) -> bool:
        """Send one command packet.

        Send errors are counted and the setpoint still counts as delivered: UDP has no link
        to lose, the usual error is ECONNREFUSED from a target that is not up yet, and the
        target's heartbeat covers a host whose packets stop arriving.
        """
        backend = self._backend
        sock = backend.transport_or_none
        if sock is None:
            raise HalConnectionError("udp backend is not open")
        self.seq = (self.seq + 1) & 0xFFFFFFFF
        flags = (FLAG_AMPLIFIER_ENABLE if enabled else 0) | (
            FLAG_HOST_SAFE if backend.host_safe else 0
        )
        echo = backend.udp_sensors.sequence.last
        packet = CommandPacket(
            seq=self.seq,
            echo_seq=0 if echo is None else echo,
            t_ns=time.monotonic_ns(),
            amp_volts=volts,
            current_a=current_a,
            flags=flags,
            trips=backend.trips & 0xFFFFFFFF,
        )
        self.last_packet = packet
        try:
            sock.sendto(pack_command(packet, backend.key), backend.peer)
        except OSError as exc:
            backend.counts["tx_errors"] += 1
            errors = backend.counts["tx_errors"]
            # Logged sparsely: a pulled cable fails every send at 1 kHz.
            if _log_sparsely(errors):
                _log.warning(
                    "udp_send_failed",
                    error=str(exc),
                    peer=backend.peer,
                    errno=exc.errno,
                    failures=errors,
                )
            # Refused means no target is listening yet: nothing was lost on the wire.
            return exc.errno == errno.ECONNREFUSED
        backend.counts["tx_ok"] += 1
        return True


class UdpBackend(LinkBackend[socket.socket]):
    """The ``udp`` backend: a Speedgoat (or the fake target) over UDP.

    Parameters
    ----------
    bind, peer
        ``(host, port)`` this daemon listens on, and the only sender it hears (and the
        address commands go to).
    pacing
        ``"input"`` or ``"clock"`` (see the module docstring).
    amplifier
        The OPA549 conversion for the command's ``amp_volts``.
    i_max_a
        Current clamp repeated in the driver.
    key
        The link key (``backend.udp.auth_key_file``): tag every command, accept only
        tagged sensor packets. None: the unauthenticated 40-byte format.
    """

    name = "udp"
    settings = UDP_SETTINGS

    def __init__(
        self,
        bind: Address,
        peer: Address,
        pacing: str,
        amplifier: OPA549,
        i_max_a: float = I_MAX_HARD_LIMIT_A,
        key: LinkKey | None = None,
    ) -> None:
        super().__init__(pacing, COUNTER_KEYS)
        self.bind_address = bind
        self.peer_address = peer
        self.peer: Address = peer
        self.key = key
        self.udp_sensors = UdpSensorPort(self)
        self._sensors: SensorPort = self.udp_sensors
        self.link = UdpCommandLink(self)
        self.amplifier_port = AmplifierPort(amplifier, self.link, i_max_a)

    @classmethod
    def from_context(cls, context: BackendContext, **options: Any) -> Self:
        """Build from ``backend.udp.bind``/``peer``/``auth_key_file``, the host's pacing
        (``pacing=`` overrides it), ``backend.amplifier`` and the host's current limit."""
        udp = context.section("udp", UdpSettings)
        return cls(
            bind=parse_address(udp.bind, "backend.udp.bind"),
            peer=parse_address(udp.peer, "backend.udp.peer"),
            key=link_key_from_config(udp.auth_key_file),
            **cls.amplifier_options(context, options),
        )

    @property
    def sensors(self) -> SensorPort:
        return self._sensors

    def open(self) -> None:
        """Bind the local address and resolve the peer."""
        if self._transport is not None:
            return
        self.peer = resolve_ipv4(self.peer_address, "backend.udp.peer")
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.bind(resolve_ipv4(self.bind_address, "backend.udp.bind"))
        except OSError as exc:
            sock.close()
            raise HalConnectionError(
                f"backend.udp.bind: cannot bind {self.bind_address[0]}:"
                f"{self.bind_address[1]}: {exc.strerror}"
            ) from exc
        sock.setblocking(False)
        self._transport = sock
        _log.info("udp_open", bind=sock.getsockname(), peer=self.peer, pacing=self.pacing,
                  authenticated=self.key is not None)  # fmt: skip

    def close(self) -> None:
        """Command 0 A with the amplifier disabled, then close the socket.

        A backend that never opened (its bind was refused) has sent nothing and has no
        socket to send through: there is nothing to make safe, and the far end has not
        heard from this daemon at all.
        """
        if self._transport is None:
            return
        self.amplifier_port.safe()
        self._transport.close()
        self._transport = None
        _log.info("udp_closed", **self.counters())

    @property
    def local_address(self) -> Address:
        """The bound address (useful with port 0)."""
        host, port = self.transport.getsockname()[:2]
        return str(host), int(port)
