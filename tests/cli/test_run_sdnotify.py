"""sd_notify end to end: the daemon process talks to a socket the test bound (docs/design.md 8).

The test plays systemd: it binds an ``AF_UNIX`` datagram socket, starts ``seatctl run``
with ``NOTIFY_SOCKET`` naming it and ``WATCHDOG_USEC`` set, and reads what arrives.
"""

from __future__ import annotations

import shutil
import signal
import socket
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from seatctl_children import Daemon, child_env

WATCHDOG_USEC = 200_000


@pytest.fixture
def notify_socket() -> Iterator[tuple[socket.socket, str]]:
    # A short directory: AF_UNIX paths are limited to 107 bytes, pytest's tmp_path is long.
    directory = Path(tempfile.mkdtemp(prefix="sdn", dir="/tmp"))
    path = str(directory / "notify")
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(path)
    sock.settimeout(0.2)
    yield sock, path
    sock.close()
    shutil.rmtree(directory, ignore_errors=True)


def _collect(sock: socket.socket, into: list[tuple[float, str]], until: float) -> None:
    while time.monotonic() < until:
        try:
            data = sock.recv(4096)
        except TimeoutError:
            continue
        into.append((time.monotonic(), data.decode()))


def _collect_to_the_end(
    sock: socket.socket, into: list[tuple[float, str]], daemon: Daemon, timeout_s: float = 30.0
) -> None:
    """Everything the daemon sends until it has exited and the socket is drained.

    Not a fixed collection time: a daemon descheduled during its stop sends STOPPING=1
    late, and the test must still see it, and anything sent after it.
    """
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        exited = daemon.proc.poll() is not None
        try:
            data = sock.recv(4096)
        except TimeoutError:
            if exited:
                return  # it had exited before this wait: nothing more can come
            continue
        into.append((time.monotonic(), data.decode()))
    raise AssertionError(f"the daemon did not exit within {timeout_s} s: {into[-3:]}")


@pytest.mark.usefixtures("warm_caches")
def test_daemon_notifies_ready_status_watchdog_and_stopping(
    notify_socket: tuple[socket.socket, str],
) -> None:
    sock, path = notify_socket
    daemon = Daemon(
        ["run", "--backend", "sim", "--set", "runtime.status_interval_s=0.5"],
        child_env(NOTIFY_SOCKET=path, WATCHDOG_USEC=str(WATCHDOG_USEC)),
    )
    messages: list[tuple[float, str]] = []
    try:
        # Nothing may claim readiness before the activation (offsets measured, amplifier on).
        deadline = time.monotonic() + 120.0
        while not messages and time.monotonic() < deadline and daemon.proc.poll() is None:
            _collect(sock, messages, time.monotonic() + 0.2)
        assert messages, "no notification arrived"
        assert messages[0][1].splitlines()[0] == "READY=1"
        daemon.wait_activated(timeout_s=10.0)
        _collect(sock, messages, time.monotonic() + 2.0)
        daemon.proc.send_signal(signal.SIGTERM)
        _collect_to_the_end(sock, messages, daemon)
        code, _, err = daemon.finish(timeout_s=30.0)
    finally:
        daemon.kill()
    assert code == 0, err

    texts = [text for _, text in messages]
    lines = [line for text in texts for line in text.splitlines()]
    assert lines.count("READY=1") == 1
    assert "STATUS=activated" in texts[0].splitlines()
    status = [line for line in lines if line.startswith("STATUS=ticks=")]
    assert status, texts
    assert "overruns=" in status[0] and "trips=" in status[0]
    # Pinged at half the interval: ~20 in 2 s; a loaded VM may lose a few, not most.
    pings = [t for t, text in messages if text == "WATCHDOG=1"]
    assert len(pings) >= 5, texts
    assert texts[-1] == "STOPPING=1"
    assert texts.count("STOPPING=1") == 1
    ready_at = messages[0][0]
    assert all(t >= ready_at for t in pings)


@pytest.mark.usefixtures("warm_caches")
def test_no_watchdog_pings_without_watchdog_usec(notify_socket: tuple[socket.socket, str]) -> None:
    sock, path = notify_socket
    daemon = Daemon(["run", "--backend", "sim", "--duration", "1.5"], child_env(NOTIFY_SOCKET=path))
    messages: list[tuple[float, str]] = []
    try:
        daemon.wait_activated()
        _collect_to_the_end(sock, messages, daemon)
        code, _, err = daemon.finish(timeout_s=30.0)
    finally:
        daemon.kill()
    assert code == 0, err
    texts = [text for _, text in messages]
    assert texts[0].startswith("READY=1")
    assert "WATCHDOG=1" not in texts
    assert texts[-1] == "STOPPING=1"
