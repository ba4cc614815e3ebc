"""A fake CAN amplifier board: the simulated seat behind the DBC messages.

Each tick (1 kHz on absolute deadlines) the board drains its bus, keeps the newest valid
``SEAT_SETPOINT`` (one that decodes and whose alive counter moved), advances the seat with
the current the setpoint's ``AmpVolts`` make through the OPA549 stage (0 A after 50 ms
without a setpoint, with E/S low, or in thermal shutdown), then sends
``SEAT_BOARD_STATUS`` and ``SEAT_SENSORS`` for the new tick.

It runs on any python-can bus; tests give it a ``virtual`` bus, in a thread of the test
process. To reach it from another process (a host that is killed with SIGKILL),
:class:`drivers.fakes.socketcand.SocketcandServer` serves the same virtual channel over
the socketcand protocol on 127.0.0.1, and the host opens ``interface: socketcand``.
"""

from __future__ import annotations

from typing import Any

import can

from drivers.can_protocol import BoardCodec, BoardStatus, SensorFrame
from drivers.can_settings import CAN_SETTINGS, CanSettings
from drivers.fakes.board import FakeBoard
from drivers.fakes.far_end import HEARTBEAT_TIMEOUT_S, EventLog
from hal import BackendContext


class FakeCanBoard(FakeBoard):
    """The fake board on ``bus``.

    Parameters
    ----------
    context
        The seat model, the period, the current limit, ``backend.amplifier`` and
        ``backend.can``.
    bus
        The python-can bus the board sits on (owned by the caller).
    log
        Event log (see :mod:`drivers.fakes.far_end`).
    dbc
        DBC file, empty for the packaged one.
    heartbeat_timeout_s
        Silence [s] after which the far end drops to 0 A.
    """

    thread_name = "fake-can-board"
    settings = CAN_SETTINGS

    def __init__(self, context: BackendContext, bus: can.BusABC, log: EventLog, dbc: str = "",
                 heartbeat_timeout_s: float = HEARTBEAT_TIMEOUT_S) -> None:  # fmt: skip
        super().__init__(context, log, heartbeat_timeout_s)
        self.bus = bus
        self.codec = BoardCodec(dbc or context.section("can", CanSettings).dbc)
        self.rejects = {"decode": 0, "alive": 0}
        self.send_errors = 0
        self._alive = 0
        self._last_setpoint_alive: int | None = None

    def receive(self, now: float) -> None:
        """Drain the bus; the newest valid setpoint reaches the far end."""
        newest = None
        while True:
            msg = self.bus.recv(timeout=0.0)
            if msg is None:
                break
            if msg.is_error_frame or msg.arbitration_id != self.codec.setpoint_id:
                continue
            try:
                setpoint = self.codec.decode_setpoint(bytes(msg.data))
            except Exception:
                self.rejects["decode"] += 1
                continue
            # A frozen alive counter is a host that hangs while its CAN controller keeps
            # retransmitting: not a heartbeat.
            if setpoint.alive == self._last_setpoint_alive:
                self.rejects["alive"] += 1
                continue
            self._last_setpoint_alive = setpoint.alive
            if newest is not None:
                self.superseded += 1
            newest = setpoint
        if newest is not None:
            amps = self.amplifier.coil_current(newest.amp_volts)
            self.far.command(amps, newest.enable, now)

    def send_frames(self) -> None:
        """Status and sensor frames of the seat as it is now."""
        acc_seat, acc_base, rel_disp, i_meas = self.far.measure()
        far = self.far
        self._alive = (self._alive + 1) & 0xF
        self.seq = (self.seq + 1) & 0xFFFF
        status = BoardStatus(
            measured_a=min(max(i_meas, -3.0), 3.0),
            thermal=far.thermal,
            amp_enabled=far.enabled and not far.timed_out and not far.thermal,
            heartbeat_timeout=far.timed_out,
            faults=0,
            alive=self._alive,
        )
        frames = (
            (self.codec.status_id, self.codec.encode_status(status)),
            (self.codec.sensors_id,
             self.codec.encode_sensors(SensorFrame(acc_seat, acc_base, rel_disp, self.seq))),
        )  # fmt: skip
        for arbitration_id, data in frames:
            try:
                self.bus.send(can.Message(arbitration_id=arbitration_id, data=data,
                                          is_extended_id=False))  # fmt: skip
            except can.CanError:
                self.send_errors += 1

    def link_counts(self) -> dict[str, Any]:
        """Decode and alive-counter rejects, superseded setpoints, failed sends."""
        return {
            "rejects": dict(self.rejects),
            "superseded": self.superseded,
            "send_errors": self.send_errors,
        }
