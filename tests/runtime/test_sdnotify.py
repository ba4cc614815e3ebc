"""sd_notify against real AF_UNIX datagram sockets (path and abstract namespace)."""

from __future__ import annotations

import os
import socket
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from seatctl.runtime.sdnotify import SdNotifier, watchdog_interval_s


class RecordingLog:
    """Stands in for a structlog logger; keeps the events."""

    def __init__(self) -> None:
        self.events: list[tuple[str, str, dict[str, Any]]] = []

    def warning(self, event: str, **kw: Any) -> None:
        self.events.append(("warning", event, kw))

    def info(self, event: str, **kw: Any) -> None:
        self.events.append(("info", event, kw))


@pytest.fixture
def listener(tmp_path: Path) -> Iterator[tuple[socket.socket, str]]:
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    path = str(tmp_path / "notify.sock")
    sock.bind(path)
    sock.settimeout(2.0)
    yield sock, path
    sock.close()


def _received(sock: socket.socket) -> str:
    return sock.recv(4096).decode()


def test_messages_arrive_on_a_path_socket(listener: tuple[socket.socket, str]) -> None:
    sock, path = listener
    with SdNotifier({"NOTIFY_SOCKET": path}) as notifier:
        assert notifier.enabled
        assert notifier.ready(status="activated")
        assert _received(sock) == "READY=1\nSTATUS=activated"
        notifier.watchdog()
        assert _received(sock) == "WATCHDOG=1"
        notifier.status("ticks=10\nwake_p99=12us")
        assert _received(sock) == "STATUS=ticks=10 wake_p99=12us"
        notifier.stopping()
        assert _received(sock) == "STOPPING=1"
        assert notifier.sent == 4 and notifier.errors == 0


def test_messages_arrive_on_an_abstract_socket() -> None:
    name = f"seatctl-test-{uuid.uuid4().hex}"
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind("\0" + name)
    sock.settimeout(2.0)
    try:
        notifier = SdNotifier({"NOTIFY_SOCKET": "@" + name})
        assert notifier.ready()
        assert _received(sock) == "READY=1"
        notifier.close()
        assert not notifier.watchdog()  # closed: a no-op, not an error
        assert notifier.errors == 0
    finally:
        sock.close()


def test_without_notify_socket_everything_is_a_no_op() -> None:
    notifier = SdNotifier({})
    assert not notifier.enabled
    assert not notifier.ready()
    assert not notifier.watchdog()
    assert notifier.errors == 0 and notifier.sent == 0


def test_send_failures_are_counted_and_logged_once(tmp_path: Path) -> None:
    log = RecordingLog()
    gone = str(tmp_path / "nobody-listens.sock")
    notifier = SdNotifier({"NOTIFY_SOCKET": gone}, log=log)
    for _ in range(5):
        assert notifier.watchdog() is False  # never raises into the loop
    assert notifier.errors == 5
    assert "FileNotFoundError" in notifier.last_error or "ConnectionRefused" in notifier.last_error
    warnings = [e for e in log.events if e[0] == "warning"]
    assert len(warnings) == 1
    assert warnings[0][2]["reason"]


def test_a_full_queue_does_not_block_the_caller(tmp_path: Path) -> None:
    # Nobody reads this socket: once its queue fills, sends fail with EAGAIN at once
    # instead of blocking the loop.
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    path = str(tmp_path / "full.sock")
    sock.bind(path)
    try:
        notifier = SdNotifier({"NOTIFY_SOCKET": path})
        for _ in range(5000):
            notifier.watchdog()
            if notifier.errors:
                break
        assert notifier.errors >= 1
        assert "BlockingIOError" in notifier.last_error
    finally:
        sock.close()


def test_malformed_socket_name_is_an_error_not_a_crash() -> None:
    log = RecordingLog()
    notifier = SdNotifier({"NOTIFY_SOCKET": "relative/path"}, log=log)
    assert not notifier.enabled
    assert notifier.errors == 1 and len(log.events) == 1


def test_watchdog_interval_and_ping_at_half() -> None:
    env = {"WATCHDOG_USEC": "2000000", "WATCHDOG_PID": str(os.getpid())}
    assert watchdog_interval_s(env) == pytest.approx(2.0)
    assert SdNotifier({}).ping_interval_s(env) == pytest.approx(1.0)
    assert watchdog_interval_s({"WATCHDOG_USEC": "500000"}) == pytest.approx(0.5)


@pytest.mark.parametrize(
    "env",
    [
        {},
        {"WATCHDOG_USEC": "2000000", "WATCHDOG_PID": "1"},  # someone else's watchdog
        {"WATCHDOG_USEC": "soon"},
        {"WATCHDOG_USEC": "0"},
    ],
)
def test_no_watchdog_for_this_process(env: dict[str, str]) -> None:
    if env.get("WATCHDOG_PID") == "1" and os.getpid() == 1:
        pytest.skip("running as pid 1")
    assert watchdog_interval_s(env) is None


def test_unset_environment_hides_the_socket_from_children(
    monkeypatch: pytest.MonkeyPatch, listener: tuple[socket.socket, str]
) -> None:
    _sock, path = listener
    monkeypatch.setenv("NOTIFY_SOCKET", path)
    monkeypatch.setenv("WATCHDOG_USEC", "1000000")
    notifier = SdNotifier(unset_environment=True)
    assert notifier.enabled
    assert "NOTIFY_SOCKET" not in os.environ and "WATCHDOG_USEC" not in os.environ
    assert notifier.ping_interval_s() == pytest.approx(0.5)
    notifier.close()
