"""The daemon's telemetry ring and its server process, with a real subscriber."""

from __future__ import annotations

import socket
import time
from pathlib import Path

import numpy as np
import pytest

from seatctl.kernels.watchdog import STATE_SIZE
from seatctl.runtime.loop import RECORD_CHANNELS
from seatctl.runtime.telemetry import WATCHDOG_COLUMNS, Telemetry, resolve_socket_path
from seatctl.scope.telemetry_client import Subscription, subscribe


def _subscribe(path: Path, timeout_s: float = 30.0) -> Subscription:
    deadline = time.monotonic() + timeout_s
    while True:
        sub = subscribe(path)
        if sub is not None:
            return sub
        assert time.monotonic() < deadline, "the telemetry server never answered"
        time.sleep(0.05)


def _row(value: float) -> np.ndarray:
    return np.full(len(RECORD_CHANNELS), value)


def test_subscriber_reads_every_row_and_the_watchdog_state(tmp_path: Path) -> None:
    path = tmp_path / "t.sock"
    telemetry = Telemetry(path, RECORD_CHANNELS, {"period_s": 0.001}, capacity=64)
    try:
        sub = _subscribe(path)
        wd = np.arange(STATE_SIZE, dtype=float)
        for n in range(10):
            telemetry.append(_row(n), wd)
        rows = sub.poll()
        assert list(rows["tick"]) == list(range(10))
        assert list(rows["acc_seat"]) == [float(n) for n in range(10)]
        assert [rows[name][-1] for name in WATCHDOG_COLUMNS] == list(wd)
        assert sub.header["channels"] == [*RECORD_CHANNELS, *WATCHDOG_COLUMNS]
        assert len(sub.poll()) == 0  # nothing new
        sub.close()
    finally:
        telemetry.close()


def test_rows_overwritten_before_they_were_read_are_counted_not_shown(tmp_path: Path) -> None:
    path = tmp_path / "t.sock"
    telemetry = Telemetry(path, RECORD_CHANNELS, {"period_s": 0.001}, capacity=16)
    try:
        sub = _subscribe(path)
        wd = np.zeros(STATE_SIZE)
        telemetry.append(_row(0), wd)
        sub.poll()
        for n in range(1, 41):
            telemetry.append(_row(n), wd)
        rows = sub.poll()
        # Rows 1..24 were overwritten; the newest 16 (25..40) are intact and in order.
        assert list(rows["tick"]) == list(range(25, 41))
        assert list(rows["acc_seat"]) == [float(n) for n in range(25, 41)]
        assert sub.lost_rows == 24
        sub.close()
    finally:
        telemetry.close()


def test_subscriber_mapping_is_read_only(tmp_path: Path) -> None:
    path = tmp_path / "t.sock"
    telemetry = Telemetry(path, RECORD_CHANNELS, {"period_s": 0.001}, capacity=16)
    try:
        sub = _subscribe(path)
        with pytest.raises((ValueError, TypeError)):
            sub.ring.blocks[0]["acc_seat"][0] = 1.0
        with pytest.raises((ValueError, TypeError)):
            sub.ring.header[0] = 5
        sub.close()
    finally:
        telemetry.close()


def test_close_marks_the_run_stopped_and_removes_the_socket(tmp_path: Path) -> None:
    path = tmp_path / "t.sock"
    telemetry = Telemetry(path, RECORD_CHANNELS, {"period_s": 0.001}, capacity=16)
    sub = _subscribe(path)
    assert sub.is_alive() and not sub.stopped
    telemetry.close()
    assert sub.stopped
    deadline = time.monotonic() + 10
    while sub.is_alive():
        assert time.monotonic() < deadline, "the subscriber never saw the daemon go"
        time.sleep(0.02)
    assert not path.exists()
    sub.close()


def test_a_stale_socket_is_reclaimed_and_a_live_one_is_left_alone(tmp_path: Path) -> None:
    path = tmp_path / "t.sock"
    stale = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    stale.bind(str(path))
    stale.close()  # a socket file nobody listens on: left by a killed daemon
    first = Telemetry(path, RECORD_CHANNELS, {"period_s": 0.001, "who": 1}, capacity=16)
    try:
        assert _subscribe(path).header["who"] == 1
        second = Telemetry(path, RECORD_CHANNELS, {"period_s": 0.001, "who": 2}, capacity=16)
        time.sleep(1.0)
        assert _subscribe(path).header["who"] == 1  # the running daemon keeps its socket
        second.close()
        assert path.exists()
    finally:
        first.close()


def test_socket_setting_resolves_auto_and_empty(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("RUNTIME_DIRECTORY", "/run/somewhere")
    assert resolve_socket_path("auto") == Path("/run/somewhere/telemetry.sock")
    assert resolve_socket_path("") is None
    assert resolve_socket_path("/x/y.sock") == Path("/x/y.sock")


def test_link_counters_reach_the_subscriber(tmp_path: Path) -> None:
    path = tmp_path / "t.sock"
    telemetry = Telemetry(path, RECORD_CHANNELS, {"period_s": 0.001}, capacity=16)
    try:
        sub = _subscribe(path)
        assert sub.counters() == {}
        telemetry.publish_counters({"rx_ok": 5, "rejected_auth": 2})
        assert sub.counters() == {"rx_ok": 5, "rejected_auth": 2}
        telemetry.publish_counters({"rx_ok": 6})
        assert sub.counters() == {"rx_ok": 6}  # a shorter text replaces a longer one
        sub.close()
    finally:
        telemetry.close()


def test_a_world_writable_folder_is_not_served_from(tmp_path: Path) -> None:
    folder = tmp_path / "shared"
    folder.mkdir()
    folder.chmod(0o777)  # like /tmp: anyone could replace the socket there
    path = folder / "t.sock"
    telemetry = Telemetry(path, RECORD_CHANNELS, {"period_s": 0.001}, capacity=16)
    try:
        time.sleep(1.0)
        assert not path.exists()
        assert subscribe(path) is None
    finally:
        telemetry.close()
