"""The serial DAC board: the framed protocol, over a real pty pair, and a lost port."""

from __future__ import annotations

import time
from collections.abc import Iterator

import pytest
from drivers_support import rig_config

from drivers.fakes.far_end import EventLog
from drivers.fakes.serial_board import FakeSerialBoard
from drivers.serial_board import SerialBackend
from drivers.serial_protocol import (
    FRAME_SIZE,
    TYPE_SENSORS,
    TYPE_SETPOINT,
    FrameDecoder,
    SensorsFrame,
    SetpointFrame,
    crc16,
    load_fraction,
    pack_sensors,
    pack_setpoint,
)
from hal import HalConnectionError
from seatctl.runtime.backends import context_for


def test_crc16_is_ccitt_false() -> None:
    assert crc16(b"123456789") == 0x29B1  # the catalogued check value


def test_frame_sizes_and_the_baud_arithmetic() -> None:
    assert FRAME_SIZE[TYPE_SETPOINT] == 12 and FRAME_SIZE[TYPE_SENSORS] == 24
    # 24 B x 10 bit (8N1) x 1 kHz = 240 kbit/s on a 921.6 kBd line: 26 %.
    assert load_fraction(921600, 24) == pytest.approx(240000 / 921600)
    assert load_fraction(921600, 24) < 0.3 and load_fraction(921600, 12) < 0.15
    assert load_fraction(250000, 24) > 0.9  # why not 250 kBd


def test_decoder_resyncs_after_noise_and_a_corrupted_frame() -> None:
    frames = [pack_sensors(SensorsFrame(i, 1.0 * i, 0.0, 0.0, 0.0, 0)) for i in range(4)]
    corrupt = bytearray(frames[1])
    corrupt[8] ^= 0x10
    stream = b"\x00\xa5\xff" + frames[0] + bytes(corrupt) + b"\xa5" + frames[2] + frames[3]
    dec = FrameDecoder(TYPE_SENSORS)
    got = []
    for i in range(len(stream)):  # byte by byte: frames split at every possible point
        got += dec.feed(stream[i : i + 1])
    assert [f.seq for f in got] == [0, 2, 3]
    assert dec.rejects["crc"] >= 1


def test_decoder_refuses_the_other_direction() -> None:
    dec = FrameDecoder(TYPE_SENSORS)
    assert dec.feed(pack_setpoint(SetpointFrame(1, 1000, 2000, 1))) == []
    assert dec.rejects["type"] == 1


@pytest.fixture
def board_and_backend() -> Iterator[tuple[FakeSerialBoard, SerialBackend]]:
    board = FakeSerialBoard(context_for(FakeSerialBoard, rig_config()), EventLog())
    backend = SerialBackend.from_context(context_for(SerialBackend, rig_config(
        f"backend.serial.port={board.port_path}", "runtime.pacing=input")))  # fmt: skip
    backend.open()
    yield board, backend
    backend.close()
    board.stop()


def test_corrupted_frame_over_the_pty_is_rejected(
    board_and_backend: tuple[FakeSerialBoard, SerialBackend],
) -> None:
    board, backend = board_and_backend
    good = pack_sensors(SensorsFrame(1, 0.5, 0.25, 0.001, 0.0, 0))
    bad = bytearray(pack_sensors(SensorsFrame(2, 9.0, 9.0, 9.0, 0.0, 0)))
    bad[10] ^= 0x01
    board.write_raw(good + bytes(bad))
    sample = backend.sensors.read(0.5)
    assert sample is not None and sample.acc_seat == 0.5
    assert backend.sensors.read(0.05) is None  # the corrupted one never becomes a sample
    assert backend.counters()["reject_crc"] >= 1
    board.write_raw(pack_sensors(SensorsFrame(3, 0.75, 0.0, 0.0, 0.0, 0)))
    sample = backend.sensors.read(0.5)
    assert sample is not None and sample.acc_seat == 0.75


def test_disconnected_port_raises_and_safe_never_does(
    board_and_backend: tuple[FakeSerialBoard, SerialBackend],
) -> None:
    board, backend = board_and_backend
    board.start()
    backend.current.enable()
    deadline = time.monotonic() + 5
    while backend.sensors.read(0.01) is None:
        assert time.monotonic() < deadline
    backend.current.write(1.0)
    board.disconnect()
    with pytest.raises(HalConnectionError):
        for _ in range(100):  # the first read after the hang-up may still drain buffered bytes
            backend.sensors.read(0.01)
    assert backend.current.status().fault
    with pytest.raises(HalConnectionError):
        backend.current.write(1.0)
    backend.current.safe()
    backend.close()
    backend.close()


def test_write_on_a_lost_port_raises_before_any_read() -> None:
    board = FakeSerialBoard(context_for(FakeSerialBoard, rig_config()), EventLog())
    backend = SerialBackend.from_context(
        context_for(SerialBackend, rig_config(f"backend.serial.port={board.port_path}"))
    )
    backend.open()
    backend.current.enable()
    board.disconnect()
    with pytest.raises(HalConnectionError):
        for _ in range(10):
            backend.current.write(1.0)
    backend.current.safe()
    backend.close()
