"""A fake USB-serial DAC board on a pty pair: the simulated seat behind the serial frames.

``os.openpty()`` gives a master and a slave; the host opens the slave's path as its serial
port, the fake reads and writes the master. The fake keeps its own slave descriptor open
and raw, so the line settings survive a host that comes and goes and a host that is
killed does not hang the pty up for the next one. :meth:`FakeSerialBoard.disconnect`
closes both ends, which is what the host sees when a USB adapter is unplugged: EIO.

Each tick (1 kHz, absolute deadlines): read what arrived, keep the newest valid
``SETPOINT`` (checksum good, ``seq`` advancing), advance the seat with the current its
``dac_mv`` makes through the OPA549 stage (0 A after 50 ms without a setpoint, with E/S
low, or in thermal shutdown), and write the ``SENSORS`` frame of the new tick.
"""

from __future__ import annotations

import contextlib
import os
import threading
import time
import tty
from typing import Any

from drivers.can_protocol import seq16_step
from drivers.fakes.far_end import HEARTBEAT_TIMEOUT_S, EventLog, FarEnd
from drivers.fakes.pacer import Pacer
from drivers.opa549 import OPA549
from drivers.serial_protocol import (
    FLAG_ENABLE,
    TYPE_SETPOINT,
    FrameDecoder,
    SensorsFrame,
    SetpointFrame,
    pack_sensors,
)
from seatctl.config import Config


class FakeSerialBoard:
    """The fake board on the master side of a fresh pty pair.

    Parameters
    ----------
    config
        Seat, sensors, excitation, period and amplifier stage.
    log
        Event log (see :mod:`drivers.fakes.far_end`).
    """

    def __init__(self, config: Config, log: EventLog,
                 heartbeat_timeout_s: float = HEARTBEAT_TIMEOUT_S) -> None:  # fmt: skip
        self.period_s = config.runtime.period_s
        self.log = log
        self.amplifier = OPA549(config.backend.amplifier)
        self.far = FarEnd.for_config(config, log, heartbeat_timeout_s)
        self.pacer = Pacer(self.period_s)
        self.decoder = FrameDecoder(TYPE_SETPOINT)
        self.master_fd, self._slave_fd = os.openpty()
        # Raw before any host opens it: a cooked pty would echo the fake's own frames back.
        tty.setraw(self._slave_fd)
        os.set_blocking(self.master_fd, False)
        self.port_path = os.ttyname(self._slave_fd)
        self.stop_event = threading.Event()
        self.connected = True
        self.seq = 0
        self._last_seq: int | None = None
        self._last_rx_t = -1e9
        self.reject_sequence = 0
        self.dropped_writes = 0
        self.superseded = 0
        self._thread: threading.Thread | None = None
        self.summary: dict[str, Any] | None = None

    def receive(self, now: float) -> None:
        """Read what arrived; the newest valid setpoint reaches the far end."""
        newest: SetpointFrame | None = None
        while self.connected:
            try:
                data = os.read(self.master_fd, 4096)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                break  # EIO: no host has the slave open right now
            if not data:
                break
            for frame in self.decoder.feed(data):
                if not isinstance(frame, SetpointFrame):
                    continue
                if now - self._last_rx_t <= self.far.heartbeat_timeout_s and (
                    self._last_seq is not None and seq16_step(frame.seq, self._last_seq) <= 0
                ):
                    self.reject_sequence += 1
                    continue
                self._last_seq = frame.seq
                self._last_rx_t = now
                if newest is not None:
                    self.superseded += 1
                newest = frame
        if newest is not None:
            amps = self.amplifier.output_current(newest.dac_mv / 1000.0)
            self.far.command(amps, bool(newest.flags & FLAG_ENABLE), now)

    def send_frame(self) -> None:
        """Write the sensor frame of the seat as it is now."""
        acc_seat, acc_base, rel_disp, i_meas = self.far.measure()
        self.seq = (self.seq + 1) & 0xFFFF
        frame = pack_sensors(
            SensorsFrame(self.seq, acc_seat, acc_base, rel_disp, i_meas, self.far.status_bits)
        )
        if not self.connected:
            return
        try:
            os.write(self.master_fd, frame)
        except OSError:
            # EAGAIN: nobody reads the slave and its buffer is full; the frame is lost, as
            # it would be on a wire with nobody listening.
            self.dropped_writes += 1

    def run(self, duration_s: float | None = None) -> dict[str, Any]:
        """Pace at 1 kHz until ``duration_s`` or :attr:`stop_event`; returns the summary."""
        start = self.pacer.start()
        self.log.emit("start", start, period_s=self.period_s, port=self.port_path,
                      heartbeat_timeout_s=self.far.heartbeat_timeout_s)  # fmt: skip
        self.send_frame()
        end = None if duration_s is None else start + duration_s
        while not self.stop_event.is_set():
            now = self.pacer.wait()
            if end is not None and now >= end:
                break
            self.receive(now)
            self.far.advance(now)
            self.send_frame()
        self.summary = self.far.summary(
            rejects={**self.decoder.rejects, "sequence": self.reject_sequence},
            superseded=self.superseded,
            dropped_writes=self.dropped_writes,
            skipped_slots=self.pacer.skipped_slots,
            max_late_s=self.pacer.max_late_s,
            duration_s=time.monotonic() - start,
        )
        self.log.emit("summary", time.monotonic(), **self.summary)
        self.log.flush()
        return self.summary

    def write_raw(self, data: bytes) -> None:
        """Put arbitrary bytes on the wire to the host (corruption tests)."""
        os.write(self.master_fd, data)

    def disconnect(self) -> None:
        """Close both ends of the pty: the host's port is gone (EIO), as when unplugged."""
        if self.connected:
            self.connected = False
            with contextlib.suppress(OSError):
                os.close(self.master_fd)
            with contextlib.suppress(OSError):
                os.close(self._slave_fd)

    def start(self) -> None:
        """Run in a daemon thread."""
        self._thread = threading.Thread(target=self.run, name="fake-serial-board", daemon=True)
        self._thread.start()

    def stop(self, timeout_s: float = 5.0) -> dict[str, Any] | None:
        """Stop the thread, close the pty; returns the summary."""
        self.stop_event.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
        self.disconnect()
        return self.summary
