"""The amplifier board on CAN (docs/design.md 10, ``can``), through python-can and cantools.

The host sends ``SEAT_SETPOINT`` on every write (the board's heartbeat: it drops to 0 A
when setpoints stop for 50 ms); the board answers with ``SEAT_BOARD_STATUS`` and
``SEAT_SENSORS`` every tick (:mod:`drivers.can_protocol`, ``drivers/seatctl.dbc``).

Faults and what they do (each counted in :meth:`CanBackend.counters`, logged on its first
occurrence and then every ``_LOG_EVERY`` th):

- error frames: counted (``error_frames``); a bus-off error frame (``bus_off``) faults the
  link: the amplifier port holds 0 A with E/S low and reports ``fault``, so the host
  watchdog trips within one tick;
- a send that raises (a timeout, a full queue, a bus gone: ``tx_timeouts``,
  ``tx_errors``) faults the link the same way; the write itself does not raise, the
  daemon keeps running in its safe state and :meth:`AmplifierPort.enable` clears the fault;
- a receive that raises means the bus is gone: the link is faulted and
  :class:`hal.HalConnectionError` leaves ``read``;
- sensor frames whose ``Seq`` does not advance (``reject_sequence``), payloads that do not
  decode (``reject_decode``), identifiers this driver does not know (``rx_other``);
- no fresh ``SEAT_BOARD_STATUS`` for ``backend.amplifier.status_timeout_s`` (none at
  all: a board sending it on another identifier; or only frames whose alive counter did
  not move, ``status_alive_errors``: a hung board), or a board that reports ``AmpEnabled``
  off or ``HeartbeatTimeout`` while the host has held E/S high for that long: the
  amplifier port holds 0 A with E/S low or reports ``fault`` (``amp_status_stale``,
  ``amp_far_end_off``), and the host watchdog trips on ``amplifier``.

Pacing works as on the UDP link: ``input`` blocks up to the timeout for a sensor frame,
``clock`` drains without blocking; either returns the newest and counts the older ones as
``rx_superseded``.
"""

from __future__ import annotations

import time
from typing import Any, Self

import can
import structlog

from drivers.can_protocol import (
    CAN_ERR_BUSOFF,
    FAULT_OVERCURRENT,
    FAULT_SENSOR,
    FAULT_SUPPLY,
    BoardCodec,
    SensorFrame,
    Setpoint,
)
from drivers.can_settings import CAN_SETTINGS, CanSettings
from drivers.link_backend import LinkBackend
from drivers.opa549 import OPA549, AmplifierPort
from drivers.sensor_frame import to_sample
from drivers.sequence import SequenceTracker, seq16_step
from hal import (
    BackendContext,
    HalConfigurationError,
    HalConnectionError,
    Sample,
    SampleStatus,
    SensorPort,
)
from hal.limits import I_MAX_HARD_LIMIT_A

_log = structlog.get_logger("drivers.can")

_LOG_EVERY = 1000

COUNTER_KEYS = (
    "rx_ok",
    "rx_superseded",
    "rx_status",
    "rx_other",
    "reject_sequence",
    "reject_decode",
    "status_alive_errors",
    "error_frames",
    "bus_off",
    "read_timeouts",
    "tx_ok",
    "tx_timeouts",
    "tx_errors",
)


class CanSensorPort(SensorPort):
    """Sensor frames (and, on the way, status and error frames) from the board."""

    def __init__(self, backend: CanBackend) -> None:
        self._backend = backend
        # The sample's seq is the unwrapped count: 16 bits wrap within a minute at 1 kHz.
        self.sequence = SequenceTracker(seq16_step)
        self._status_alive: int | None = None
        self.status_bits = 0

    def _on_error_frame(self, msg: can.Message) -> None:
        backend = self._backend
        backend.bump("error_frames")
        if msg.arbitration_id & CAN_ERR_BUSOFF:
            backend.bump("bus_off")
            backend.amplifier_port.mark_link_fault("bus-off")

    def _on_status(self, data: bytes) -> None:
        backend = self._backend
        try:
            status = backend.codec.decode_status(data)
        except Exception:  # cantools raises several types for a bad payload
            backend.bump("reject_decode")
            return
        backend.counts["rx_status"] += 1
        if self._status_alive is not None and status.alive == self._status_alive:
            # A board whose counter froze is hung: its frame says nothing new, so it must
            # not count as a fresh status (the port's status timeout then trips).
            backend.bump("status_alive_errors")
            return
        self._status_alive = status.alive
        board_fault = bool(status.faults & (FAULT_OVERCURRENT | FAULT_SUPPLY))
        far_end_enabled = status.amp_enabled and not status.heartbeat_timeout
        backend.amplifier_port.report(status.thermal, status.measured_a, board_fault,
                                      far_end_enabled)  # fmt: skip
        bits = 0
        if status.thermal:
            bits |= SampleStatus.AMPLIFIER_THERMAL
        if board_fault:
            bits |= SampleStatus.AMPLIFIER_FAULT
        if status.faults & FAULT_SENSOR:
            bits |= SampleStatus.SENSOR_FAULT
        if not status.amp_enabled:
            bits |= SampleStatus.AMPLIFIER_DISABLED
        if status.heartbeat_timeout:
            bits |= SampleStatus.FAR_END_SAFE
        self.status_bits = int(bits)

    def _on_sensors(self, data: bytes) -> SensorFrame | None:
        backend = self._backend
        try:
            frame = backend.codec.decode_sensors(data)
        except Exception:
            backend.bump("reject_decode")
            return None
        if not self.sequence.accept(frame.seq, time.monotonic()):
            backend.counts["reject_sequence"] += 1
            return None
        backend.counts["rx_ok"] += 1
        return frame

    def _handle(self, msg: can.Message) -> SensorFrame | None:
        if msg.is_error_frame:
            self._on_error_frame(msg)
            return None
        codec = self._backend.codec
        if msg.arbitration_id == codec.sensors_id and not msg.is_extended_id:
            return self._on_sensors(bytes(msg.data))
        if msg.arbitration_id == codec.status_id and not msg.is_extended_id:
            self._on_status(bytes(msg.data))
            return None
        self._backend.counts["rx_other"] += 1
        return None

    def read(self, timeout_s: float) -> Sample | None:
        """The newest fresh sensor frame as a sample, or None within ``timeout_s``.

        Raises
        ------
        HalConnectionError
            When the bus cannot be read any more (the amplifier port is faulted first).
        """
        backend = self._backend
        bus = backend.transport
        blocking = backend.pacing == "input"
        deadline = time.monotonic() + timeout_s
        newest: SensorFrame | None = None
        while True:
            wait = 0.0
            if blocking and newest is None:
                wait = deadline - time.monotonic()
                if wait < 0.0:
                    wait = 0.0
            try:
                msg = bus.recv(timeout=wait)
            except can.CanError as exc:
                backend.amplifier_port.mark_link_fault("receive failed")
                raise HalConnectionError(f"CAN receive failed: {exc}") from exc
            if msg is None:
                break
            frame = self._handle(msg)
            if frame is not None:
                if newest is not None:
                    backend.counts["rx_superseded"] += 1
                newest = frame
        if newest is None:
            backend.counts["read_timeouts"] += 1
            return None
        backend.amplifier_port.note_sample()
        return to_sample(newest, self.sequence.extended, time.monotonic(),
                         backend.amplifier_port.measured_a, self.status_bits)  # fmt: skip


class CanSetpointLink:
    """Sends ``SEAT_SETPOINT`` frames with an advancing 4-bit alive counter."""

    def __init__(self, backend: CanBackend) -> None:
        self._backend = backend
        self.alive = 0
        self.last_setpoint: Setpoint | None = None

    def send_setpoint(self, current_a: float, volts: float, enabled: bool) -> bool:
        """Encode and send one setpoint; False (counted, logged) when the bus refused it."""
        backend = self._backend
        bus = backend.transport_or_none
        if bus is None:
            raise HalConnectionError("can backend is not open")
        self.alive = (self.alive + 1) & 0xF
        setpoint = Setpoint(current_a, volts, enabled, backend.host_safe, self.alive)
        data = backend.codec.encode_setpoint(setpoint)
        msg = can.Message(arbitration_id=backend.codec.setpoint_id, data=data,
                          is_extended_id=False)  # fmt: skip
        try:
            bus.send(msg, timeout=backend.send_timeout_s)
        except can.CanError as exc:
            # CanTimeoutError is also a CanError: count it apart, a congested bus and a
            # broken one call for different fixes on the rig.
            key = "tx_timeouts" if isinstance(exc, TimeoutError) else "tx_errors"
            backend.bump(key, error=str(exc))
            return False
        self.last_setpoint = setpoint
        backend.counts["tx_ok"] += 1
        return True


class CanBackend(LinkBackend[can.BusABC]):
    """The ``can`` backend: the amplifier board on a python-can bus.

    Parameters
    ----------
    can_config
        ``backend.can``: interface, channel, bitrate, DBC file, socketcand address, send
        timeout.
    pacing
        ``"input"`` or ``"clock"``.
    amplifier
        OPA549 conversion for the setpoint's ``AmpVolts``.
    i_max_a
        Current clamp repeated in the driver.
    """

    name = "can"
    settings = CAN_SETTINGS

    def __init__(self, can_config: CanSettings, pacing: str, amplifier: OPA549,
                 i_max_a: float = I_MAX_HARD_LIMIT_A) -> None:  # fmt: skip
        super().__init__(pacing, COUNTER_KEYS)
        self.config = can_config
        self.codec = BoardCodec(can_config.dbc)
        lo, hi = self.codec.signal_range(self.codec.setpoint, "AmpVolts")
        if amplifier.v_max > hi or amplifier.v_min < lo:
            key = "v_max" if amplifier.v_max > hi else "v_min"
            raise HalConfigurationError(
                f"backend.amplifier.{key}: the DAC range {amplifier.v_min}..{amplifier.v_max}"
                f" V exceeds the DBC's AmpVolts range {lo}..{hi} V"
            )
        self.send_timeout_s = can_config.send_timeout_s
        self._sensors = CanSensorPort(self)
        self.link = CanSetpointLink(self)
        self.amplifier_port = AmplifierPort(amplifier, self.link, i_max_a)

    @classmethod
    def from_context(cls, context: BackendContext, **options: Any) -> Self:
        """Build from ``backend.can``, the host's pacing (``pacing=`` overrides it),
        ``backend.amplifier`` and the host's current limit."""
        can_settings = context.section("can", CanSettings)
        return cls(can_settings, **cls.amplifier_options(context, options))

    @property
    def sensors(self) -> CanSensorPort:
        return self._sensors

    def bump(self, key: str, **context: Any) -> None:
        """Count a fault and log its first occurrence and every ``_LOG_EVERY`` th."""
        self.counts[key] += 1
        n = self.counts[key]
        if n == 1 or n % _LOG_EVERY == 0:
            _log.warning("can_fault", kind=key, count=n, **context)

    def open(self) -> None:
        """Open the python-can bus the config names."""
        if self._transport is not None:
            return
        cfg = self.config
        kwargs: dict[str, Any] = {"bitrate": cfg.bitrate}
        if cfg.interface == "socketcand":
            kwargs.update(host=cfg.host, port=cfg.port, tcp_tune=True)
        try:
            self._transport = can.Bus(interface=cfg.interface, channel=cfg.channel, **kwargs)
        except (can.CanError, OSError, ValueError, ImportError) as exc:
            raise HalConnectionError(
                f"backend.can: cannot open {cfg.interface} channel {cfg.channel!r}: {exc}"
            ) from exc
        _log.info("can_open", interface=cfg.interface, channel=cfg.channel, pacing=self.pacing)

    def close(self) -> None:
        """Send 0 A with E/S low, then shut the bus down."""
        self.amplifier_port.safe()
        bus, self._transport = self._transport, None
        if bus is not None:
            try:
                bus.shutdown()
            except Exception as exc:  # close must leave, whatever the interface does
                _log.warning("can_shutdown_failed", error=str(exc))
            _log.info("can_closed", **self.counters())
