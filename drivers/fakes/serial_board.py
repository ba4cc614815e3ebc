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
import tty
from typing import Any

from drivers.fakes.board import FakeBoard
from drivers.fakes.far_end import HEARTBEAT_TIMEOUT_S, EventLog
from drivers.sequence import SequenceTracker, seq16_step
from drivers.serial_protocol import (
    FLAG_ENABLE,
    TYPE_SETPOINT,
    FrameDecoder,
    SensorsFrame,
    SetpointFrame,
    pack_sensors,
)
from drivers.serial_settings import SERIAL_SETTINGS
from hal import BackendContext


class FakeSerialBoard(FakeBoard):
    """The fake board on the master side of a fresh pty pair.

    Parameters
    ----------
    context
        The seat model, the period, the current limit and ``backend.amplifier``.
    log
        Event log (see :mod:`drivers.fakes.far_end`).
    heartbeat_timeout_s
        Silence [s] after which the far end drops to 0 A.
    """

    thread_name = "fake-serial-board"
    settings = SERIAL_SETTINGS

    def __init__(self, context: BackendContext, log: EventLog,
                 heartbeat_timeout_s: float = HEARTBEAT_TIMEOUT_S) -> None:  # fmt: skip
        super().__init__(context, log, heartbeat_timeout_s)
        self.decoder = FrameDecoder(TYPE_SETPOINT)
        self.master_fd, self._slave_fd = os.openpty()
        # Raw before any host opens it: a cooked pty would echo the fake's own frames back.
        tty.setraw(self._slave_fd)
        os.set_blocking(self.master_fd, False)
        self.port_path = os.ttyname(self._slave_fd)
        self.connected = True
        self.setpoint_sequence = SequenceTracker(seq16_step, self.far.heartbeat_timeout_s)
        self.reject_sequence = 0
        self.dropped_writes = 0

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
                if not self.setpoint_sequence.accept(frame.seq, now):
                    self.reject_sequence += 1
                    continue
                if newest is not None:
                    self.superseded += 1
                newest = frame
        if newest is not None:
            amps = self.amplifier.coil_current(newest.dac_mv / 1000.0)
            self.far.command(amps, bool(newest.flags & FLAG_ENABLE), now)

    def send_frames(self) -> None:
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

    def start_fields(self) -> dict[str, Any]:
        """The pty slave's path, which the host opens."""
        return {"port": self.port_path}

    def link_counts(self) -> dict[str, Any]:
        """Decoder and sequence rejects, superseded setpoints, dropped writes."""
        return {
            "rejects": {**self.decoder.rejects, "sequence": self.reject_sequence},
            "superseded": self.superseded,
            "dropped_writes": self.dropped_writes,
        }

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

    def stop(self, timeout_s: float = 5.0) -> dict[str, Any] | None:
        """Stop the thread, close the pty; returns the summary."""
        summary = super().stop(timeout_s)
        self.disconnect()
        return summary
