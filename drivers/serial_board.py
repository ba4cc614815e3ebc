"""The USB-serial DAC board (docs/design.md 10, ``serial``), through pyserial.

The host writes a ``SETPOINT`` frame on every write (the board's heartbeat: 0 A after
50 ms without one) carrying the OPA549 input voltage in mV and the E/S line; the board
sends a ``SENSORS`` frame every tick (:mod:`drivers.serial_protocol`, which also shows
the baud-rate arithmetic).

Faults: a port that disappears (USB unplugged, the far end of a pty closed) raises
:class:`hal.HalConnectionError` from ``read`` and ``write`` after the amplifier port has
marked itself faulted; ``safe()`` and ``close()`` never raise. A frame that does not fit
in the transmit buffer (a board that stopped reading) faults the link without raising.
Corrupted bytes are skipped by the decoder and counted (``reject_crc``,
``reject_type``, ``rx_garbage_bytes``); a ``seq`` that does not advance is
``reject_sequence``. Pacing and the newest-wins rule are as on the UDP link.

USB-serial adapters buffer received bytes for their latency timer (16 ms by default on
FTDI parts) before the host sees them; on a rig set it to 1 ms
(``/sys/bus/usb-serial/devices/ttyUSB0/latency_timer``) or the loop is paced by the
adapter instead of the board.
"""

from __future__ import annotations

import contextlib
import select
import time
from typing import Any, Self

import serial
import structlog

from drivers.link_backend import LinkBackend
from drivers.opa549 import OPA549, AmplifierPort
from drivers.sensor_frame import to_sample
from drivers.sequence import SequenceTracker, seq16_step
from drivers.serial_protocol import (
    FLAG_ENABLE,
    FLAG_HOST_SAFE,
    TYPE_SENSORS,
    FrameDecoder,
    SensorsFrame,
    SetpointFrame,
    pack_setpoint,
)
from drivers.serial_settings import SERIAL_SETTINGS, SerialSettings
from hal import BackendContext, HalConnectionError, Sample, SensorPort
from hal.limits import I_MAX_HARD_LIMIT_A

_log = structlog.get_logger("drivers.serial_board")

_READ_CHUNK = 4096

COUNTER_KEYS = (
    "rx_ok",
    "rx_superseded",
    "reject_crc",
    "reject_type",
    "reject_sequence",
    "rx_garbage_bytes",
    "read_timeouts",
    "tx_ok",
    "tx_timeouts",
)


class SerialSensorPort(SensorPort):
    """Sensor frames from the board."""

    def __init__(self, backend: SerialBackend) -> None:
        self._backend = backend
        self.decoder = FrameDecoder(TYPE_SENSORS)
        # The sample's seq is the unwrapped count: 16 bits wrap within a minute at 1 kHz.
        self.sequence = SequenceTracker(seq16_step)

    def _accept(self, frame: SensorsFrame) -> bool:
        if not self.sequence.accept(frame.seq, time.monotonic()):
            self._backend.counts["reject_sequence"] += 1
            return False
        self._backend.counts["rx_ok"] += 1
        return True

    def _drain(self, port: serial.Serial) -> SensorsFrame | None:
        newest: SensorsFrame | None = None
        while True:
            try:
                data = port.read(_READ_CHUNK)
            except (serial.SerialException, OSError) as exc:
                self._backend.lost(exc)
                raise HalConnectionError(f"serial port lost: {exc}") from exc
            if not data:
                return newest
            for frame in self.decoder.feed(data):
                if isinstance(frame, SensorsFrame) and self._accept(frame):
                    if newest is not None:
                        self._backend.counts["rx_superseded"] += 1
                    newest = frame
            if len(data) < _READ_CHUNK:
                return newest

    def read(self, timeout_s: float) -> Sample | None:
        """The newest fresh sample, or None within ``timeout_s``.

        Raises
        ------
        HalConnectionError
            When the port has gone away.
        """
        backend = self._backend
        port = backend.transport
        frame = self._drain(port)
        if frame is None and backend.pacing == "input":
            deadline = time.monotonic() + timeout_s
            while frame is None:
                remaining = deadline - time.monotonic()
                if remaining <= 0.0:
                    break
                with contextlib.suppress(InterruptedError):
                    select.select([port.fileno()], [], [], remaining)
                frame = self._drain(port)
        rejects = self.decoder.rejects
        counts = backend.counts
        counts["reject_crc"] = rejects["crc"]
        counts["reject_type"] = rejects["type"]
        counts["rx_garbage_bytes"] = rejects["garbage"]
        if frame is None:
            counts["read_timeouts"] += 1
            return None
        backend.amplifier_port.report_status_bits(frame.status, frame.i_meas)
        return to_sample(frame, self.sequence.extended, time.monotonic(), frame.i_meas,
                         frame.status)  # fmt: skip


class SerialSetpointLink:
    """Writes ``SETPOINT`` frames."""

    def __init__(self, backend: SerialBackend) -> None:
        self._backend = backend
        self.seq = 0
        self.last_frame: SetpointFrame | None = None

    def send_setpoint(self, current_a: float, volts: float, enabled: bool) -> bool:
        """Write one frame; raises :class:`HalConnectionError` when the port is gone."""
        backend = self._backend
        port = backend.transport_or_none
        if port is None:
            raise HalConnectionError("serial backend is not open")
        self.seq = (self.seq + 1) & 0xFFFF
        flags = (FLAG_ENABLE if enabled else 0) | (FLAG_HOST_SAFE if backend.host_safe else 0)
        frame = SetpointFrame(
            seq=self.seq,
            current_ma=min(max(round(current_a * 1000.0), 0), 0xFFFF),
            dac_mv=min(max(round(volts * 1000.0), -32768), 32767),
            flags=flags,
        )
        data = pack_setpoint(frame)
        try:
            written = port.write(data)
        except (serial.SerialException, OSError) as exc:
            backend.lost(exc)
            raise HalConnectionError(f"serial port lost: {exc}") from exc
        if written != len(data):
            # The kernel's transmit buffer is full: the board stopped reading. (A partial
            # frame on the wire is resynchronised by the board's decoder.)
            backend.counts["tx_timeouts"] += 1
            return False
        self.last_frame = frame
        backend.counts["tx_ok"] += 1
        return True


class SerialBackend(LinkBackend[serial.Serial]):
    """The ``serial`` backend: the DAC board on a USB-serial port.

    Parameters
    ----------
    port_name
        Device path (``/dev/ttyUSB0``, a pty slave in tests).
    baudrate
        Line rate (see :mod:`drivers.serial_protocol` for why 921 600).
    pacing
        ``"input"`` or ``"clock"``.
    amplifier
        OPA549 conversion for the frame's ``dac_mv``.
    i_max_a
        Current clamp repeated in the driver.
    """

    name = "serial"
    settings = SERIAL_SETTINGS

    def __init__(self, port_name: str, baudrate: int, pacing: str, amplifier: OPA549,
                 i_max_a: float = I_MAX_HARD_LIMIT_A) -> None:  # fmt: skip
        super().__init__(pacing, COUNTER_KEYS)
        self.port_name = port_name
        self.baudrate = baudrate
        self._sensors = SerialSensorPort(self)
        self.link = SerialSetpointLink(self)
        self.amplifier_port = AmplifierPort(amplifier, self.link, i_max_a)

    @classmethod
    def from_context(cls, context: BackendContext, **options: Any) -> Self:
        """Build from ``backend.serial``, the host's pacing (``pacing=`` overrides it),
        ``backend.amplifier`` and the host's current limit."""
        serial_settings = context.section("serial", SerialSettings)
        return cls(serial_settings.port, serial_settings.baudrate,
                   **cls.amplifier_options(context, options))  # fmt: skip

    @property
    def sensors(self) -> SerialSensorPort:
        return self._sensors

    def open(self) -> None:
        """Open the port raw, non-blocking reads, a short write timeout."""
        if self._transport is not None:
            return
        try:
            # Non-blocking both ways. Not pyserial's write_timeout: it raises when the call
            # as a whole took longer than the timeout, even after the frame went out, so a
            # host thread descheduled for a few ms would fault a healthy link.
            self._transport = serial.Serial(
                self.port_name, self.baudrate, timeout=0, write_timeout=0
            )
        except (serial.SerialException, OSError, ValueError) as exc:
            raise HalConnectionError(
                f"backend.serial.port: cannot open {self.port_name}: {exc}"
            ) from exc
        _log.info("serial_open", port=self.port_name, baudrate=self.baudrate, pacing=self.pacing)

    def lost(self, exc: BaseException) -> None:
        """The port went away: fault the amplifier port and let go of the device."""
        self.amplifier_port.mark_link_fault(f"serial port lost: {exc}")
        port, self._transport = self._transport, None
        if port is not None:
            with contextlib.suppress(Exception):
                port.close()

    def close(self) -> None:
        """0 A with E/S low (if the port is still there), then close it; never raises."""
        self.amplifier_port.safe()
        port, self._transport = self._transport, None
        if port is not None:
            # No flush(): tcdrain on a port whose far end stopped reading can block forever,
            # and the safe frame is already in the kernel's buffer.
            with contextlib.suppress(Exception):
                port.close()
            _log.info("serial_closed", **self.counters())
