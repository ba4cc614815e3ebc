"""The CAN board link: the DBC's scaling and limits, and faults leading to the safe state."""

from __future__ import annotations

import time

import can
import cantools
import pytest
from drivers_support import rig_config

from drivers.can import CanBackend
from drivers.can_protocol import BoardCodec, SensorFrame, Setpoint
from hal import HalConnectionError
from seatctl.runtime.backends import context_for


@pytest.fixture
def codec() -> BoardCodec:
    return BoardCodec()


def test_setpoint_bytes_follow_the_dbc_scaling(codec: BoardCodec) -> None:
    data = codec.encode_setpoint(Setpoint(1.5, -2.0, True, False, 5))
    # By hand: 1500 mA little-endian in bytes 0-1, -2000 mV two's complement in 2-3,
    # Enable bit 32, alive counter 5 in bits 36-39.
    assert data[0:2] == (1500).to_bytes(2, "little")
    assert data[2:4] == (-2000).to_bytes(2, "little", signed=True)
    assert data[4] == 0x01 | (5 << 4)
    back = codec.decode_setpoint(data)
    assert back.current_a == pytest.approx(1.5) and back.amp_volts == pytest.approx(-2.0)
    assert back.enable and not back.host_safe and back.alive == 5


@pytest.mark.parametrize("amps", [0.0, 0.0004, 0.7531, 1.9995, 2.0])
def test_setpoint_round_trip_within_one_milliamp(codec: BoardCodec, amps: float) -> None:
    back = codec.decode_setpoint(codec.encode_setpoint(Setpoint(amps, 0.0, True, False, 0)))
    assert abs(back.current_a - amps) <= 0.0005 + 1e-12


def test_setpoint_above_the_dbc_limit_is_refused(codec: BoardCodec) -> None:
    with pytest.raises(cantools.database.EncodeError):
        codec.encode_setpoint(Setpoint(2.5, 0.0, True, False, 0))


def test_sensor_channels_round_trip_and_saturate(codec: BoardCodec) -> None:
    back = codec.decode_sensors(codec.encode_sensors(SensorFrame(-3.217, 4.5, 0.01234, 70000)))
    assert back.acc_seat == pytest.approx(-3.217, abs=0.001)  # 2 mm/s^2 per bit
    assert back.rel_disp == pytest.approx(0.01234, abs=2.5e-6)  # 5 um per bit
    assert back.seq == 70000 % 65536
    sat = codec.decode_sensors(codec.encode_sensors(SensorFrame(500.0, -500.0, 1.0, 0)))
    assert sat.acc_seat == pytest.approx(65.534) and sat.acc_base == pytest.approx(-65.536)


def test_v_max_beyond_the_dbc_range_is_a_configuration_error() -> None:
    from hal import HalConfigurationError

    with pytest.raises(HalConfigurationError, match="v_max"):
        CanBackend.from_context(context_for(CanBackend, rig_config("backend.amplifier.v_max=12.0")))
    with pytest.raises(HalConfigurationError, match="v_min"):
        CanBackend.from_context(
            context_for(CanBackend, rig_config("backend.amplifier.v_min=-12.0"))
        )


def _open(channel: str) -> tuple[CanBackend, can.BusABC]:
    backend = CanBackend.from_context(context_for(CanBackend, rig_config(
        "backend.can.interface=virtual", f"backend.can.channel={channel}",
        "runtime.pacing=clock")))  # fmt: skip
    backend.open()
    return backend, can.Bus(interface="virtual", channel=channel)


@pytest.mark.parametrize("error", [can.CanOperationError("tx failed"),
                                   can.CanTimeoutError("tx timeout")])  # fmt: skip
def test_bus_that_raises_on_send_leads_to_the_safe_state(
    error: can.CanError, monkeypatch: pytest.MonkeyPatch
) -> None:
    backend, board = _open(f"raise-{type(error).__name__}")
    try:
        port = backend.current
        port.enable()
        port.write(1.0)
        assert backend.link.last_setpoint is not None

        def refuse(*args: object, **kwargs: object) -> None:
            raise error

        monkeypatch.setattr(backend.transport, "send", refuse)
        port.write(1.0)  # no exception: the port holds the safe state instead
        status = port.status()
        assert status.fault and not status.enabled
        key = "tx_timeouts" if isinstance(error, TimeoutError) else "tx_errors"
        assert backend.counters()[key] == 1
        port.write(1.5)
        assert port.last_written_a == 0.0
        port.safe()  # never raises
        monkeypatch.undo()
    finally:
        backend.close()
        board.shutdown()


def test_bus_off_error_frame_faults_the_link() -> None:
    backend, board = _open("busoff")
    try:
        backend.current.enable()
        board.send(can.Message(arbitration_id=0x40, is_error_frame=True, data=bytes(8),
                               is_extended_id=True))  # fmt: skip
        backend.sensors.read(0.0)
        counters = backend.counters()
        assert counters["error_frames"] == 1 and counters["bus_off"] == 1
        assert backend.current.status().fault
        backend.current.write(1.0)
        assert backend.link.last_setpoint is not None
        assert backend.link.last_setpoint.current_a == 0.0
        assert not backend.link.last_setpoint.enable
    finally:
        backend.close()
        board.shutdown()


def test_receive_failure_raises_a_hal_error(monkeypatch: pytest.MonkeyPatch) -> None:
    backend, board = _open("recvfail")
    try:

        def fail(*args: object, **kwargs: object) -> None:
            raise can.CanOperationError("bus gone")

        monkeypatch.setattr(backend.transport, "recv", fail)
        with pytest.raises(HalConnectionError):
            backend.sensors.read(0.0)
        assert backend.current.status().fault
        monkeypatch.undo()
    finally:
        backend.close()
        board.shutdown()


def test_sensor_frames_with_stale_seq_are_refused_and_a_frame_is_never_returned_twice() -> None:
    backend, board = _open("seq")
    codec = backend.codec
    try:
        for seq in (10, 11, 11, 9):
            data = codec.encode_sensors(SensorFrame(0.1, 0.2, 0.0, seq))
            board.send(
                can.Message(arbitration_id=codec.sensors_id, is_extended_id=False, data=data)
            )
        sample = backend.sensors.read(0.0)
        assert sample is not None
        assert backend.sensors.read(0.0) is None
        assert backend.counters()["reject_sequence"] == 2
        assert backend.counters()["rx_ok"] == 2
    finally:
        backend.close()
        board.shutdown()


def test_status_frames_with_a_frozen_alive_counter_are_no_fresh_status() -> None:
    """A board whose status task hung keeps sending the same status frame (its alive
    counter frozen) while its sensor frames still flow: that status says nothing new, so
    after ``status_timeout_s`` it is stale and the port holds 0 A with E/S low."""
    from drivers.can_protocol import BoardStatus

    backend, board = _open("frozen-alive")
    codec = backend.codec
    frozen = codec.encode_status(BoardStatus(0.0, False, True, False, 0, 7))
    timeout_s = backend.current.status_timeout_s
    try:
        port = backend.current
        port.enable()
        start = time.monotonic()
        seq = 0
        # At least three status timeouts of wall time (sleep never returns early).
        while time.monotonic() - start < 3 * timeout_s:
            seq += 1
            sensors = codec.encode_sensors(SensorFrame(0.0, 0.0, 0.0, seq))
            for ident, data in ((codec.status_id, frozen), (codec.sensors_id, sensors)):
                board.send(can.Message(arbitration_id=ident, is_extended_id=False, data=data))
            assert backend.sensors.read(0.0) is not None
            port.write(1.0)
            time.sleep(0.001)
        counters = backend.counters()
        assert counters["rx_status"] == seq and counters["status_alive_errors"] == seq - 1
        assert port.status().fault and counters["amp_status_stale"] == 1
        assert backend.link.last_setpoint is not None
        assert backend.link.last_setpoint.current_a == 0.0
        assert not backend.link.last_setpoint.enable
    finally:
        backend.close()
        board.shutdown()
