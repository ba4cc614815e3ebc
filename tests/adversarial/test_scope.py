"""Attacks on the live scope: no token, writes, and subscribers that stall or die.

Real processes throughout: ``seatctl run`` (sim backend, real time) with its telemetry
socket in the test's folder, ``seatctl scope`` as a child, raw Unix-socket subscribers,
and WebSocket clients over loopback TCP.
"""

from __future__ import annotations

import asyncio
import os
import signal
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.parse
import urllib.request
from pathlib import Path

import aiohttp
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scope"))
from scope_support import Child, Scope, run_args, seatctl_cmd

PATHS = ("/", "/api/info", "/api/frame", "/ws", "/static/scope.js")
#: Trips a busy shared VM can cause by descheduling the loop, whoever runs beside it.
TIMING_REASONS = frozenset({"stall", "overrun"})


def _data_trips(summary: dict[str, object]) -> dict[str, int]:
    trips = summary["watchdog_trips"]
    assert isinstance(trips, dict)
    return {k: v for k, v in trips.items() if v and k not in TIMING_REASONS}


def _status(url: str, method: str = "GET") -> int:
    request = urllib.request.Request(url, method=method, data=b"x" if method != "GET" else None)
    try:
        with urllib.request.urlopen(request, timeout=10) as response:
            return int(response.status)
    except urllib.error.HTTPError as exc:
        return int(exc.code)


def _wait_socket(path: Path, timeout_s: float = 120.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not path.exists():
        assert time.monotonic() < deadline, f"{path} never appeared"
        time.sleep(0.05)


def test_non_loopback_bind_refuses_every_request_without_the_token(tmp_path: Path) -> None:
    proc = subprocess.Popen(
        [*seatctl_cmd(), "scope", "--bind", "0.0.0.0:0", "--socket", str(tmp_path / "t.sock")],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    try:
        assert proc.stdout is not None
        url = proc.stdout.readline().strip()
        parsed = urllib.parse.urlsplit(url)
        token = urllib.parse.parse_qs(parsed.query)["token"][0]
        assert len(token) >= 20  # generated, printed in the first line's URL
        base = f"http://127.0.0.1:{parsed.port}"
        for path in PATHS:
            assert _status(base + path) == 403, path
            assert _status(f"{base}{path}?token=wrong{token}") == 403, path
        assert _status(f"{base}/?token={token}") == 200
        assert _status(f"{base}/api/info?token={token}") == 200

        async def websocket_without_token() -> int:
            async with aiohttp.ClientSession() as session:
                try:
                    async with session.ws_connect(f"{base}/ws"):
                        return 101
                except aiohttp.WSServerHandshakeError as exc:
                    return exc.status

        assert asyncio.run(websocket_without_token()) == 403
    finally:
        proc.terminate()
        proc.wait(10)


def test_bad_bind_and_missing_recording_are_usage_errors(tmp_path: Path) -> None:
    for args in (["--bind", "nonsense"], ["--bind", "127.0.0.1:99999"], [str(tmp_path / "x.h5")]):
        out = subprocess.run([*seatctl_cmd(), "scope", *args], capture_output=True, text=True)
        assert out.returncode == 2, out
        assert ("--bind" in out.stderr) or ("x.h5" in out.stderr), out.stderr


def _maps_of_telemetry(pid: int) -> list[str]:
    with open(f"/proc/{pid}/maps", encoding="utf-8") as maps:
        return [line for line in maps if "seatctl-telemetry" in line]


def test_no_endpoint_writes_and_websocket_input_is_ignored(tmp_path: Path) -> None:
    sock = tmp_path / "t.sock"
    scope = Scope(["--socket", str(sock)])
    daemon = Child(run_args(sock, "--duration", "8"))
    try:
        daemon.wait_activated()
        for path in PATHS:
            for method in ("POST", "PUT", "DELETE", "PATCH"):
                assert _status(scope.url.rstrip("/") + path, method) in (403, 405), (method, path)

        async def chatty_client() -> int:
            frames = 0
            url = scope.url.rstrip("/") + "/ws"
            async with aiohttp.ClientSession() as session, session.ws_connect(url) as ws:
                for _ in range(50):
                    await ws.send_str('{"set": "controller.passive_current_a=2"}')
                    await ws.send_bytes(os.urandom(64))
                    message = await ws.receive(timeout=10)
                    assert message.type == aiohttp.WSMsgType.TEXT, message
                    frames += 1
            return frames

        assert asyncio.run(chatty_client()) == 50
        # The scope sees the daemon's ring only through a read-only mapping.
        maps = _maps_of_telemetry(scope.proc.pid)
        assert maps, "the scope has no mapping of the telemetry"
        assert all(line.split()[1][1] == "-" for line in maps), maps
        summary = daemon.summary()
    finally:
        daemon.kill()
        scope.stop()
    assert summary["stopped_by"] == "duration"
    print("trips:", summary["watchdog_trips"])
    assert _data_trips(summary) == {}  # nothing the scope sent reached the seat's data


def test_stalled_and_killed_subscribers_change_nothing_for_the_daemon(tmp_path: Path) -> None:
    sock = tmp_path / "t.sock"
    daemon = Child(run_args(sock, "--duration", "10"))
    stalled: list[socket.socket] = []
    scope = None
    try:
        daemon.wait_activated()
        _wait_socket(sock)
        # Subscribers that connect and never read, not even the header.
        for _ in range(20):
            s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
            s.connect(str(sock))
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1024)
            stalled.append(s)
        # A scope with a WebSocket client that stops reading, then the scope killed -9.
        scope = Scope(["--socket", str(sock)])

        async def stop_reading() -> None:
            session = aiohttp.ClientSession()
            ws = await session.ws_connect(scope.url.rstrip("/") + "/ws")
            await asyncio.sleep(3.0)  # frames pile up on its side; it never reads them
            scope.proc.send_signal(signal.SIGKILL)
            await asyncio.sleep(0.5)
            await ws.close()
            await session.close()

        asyncio.run(stop_reading())
        # The daemon's server still serves a new subscriber at once.
        from seatctl.scope.telemetry_client import subscribe

        sub = subscribe(sock)
        assert sub is not None
        before = sub.published
        # The loop goes on: 300 more rows (0.3 s at 1 kHz) reach the new subscriber. Polled,
        # not counted over a fixed 0.5 s that a descheduled daemon or test may spend off the
        # CPU; 5 s covers a 2 s pause, and a loop the stalled subscribers block or slow
        # below 60 Hz still misses it.
        deadline = time.monotonic() + 5.0
        while sub.published - before <= 300 and daemon.proc.poll() is None:
            assert time.monotonic() < deadline, f"only {sub.published - before} rows in 5 s"
            time.sleep(0.01)
        assert sub.published - before > 300, "the daemon ended before 300 more rows"
        sub.close()
        summary = daemon.summary()
    finally:
        for s in stalled:
            s.close()
        daemon.kill()
        if scope is not None:
            scope.kill()
    assert summary["stopped_by"] == "duration"
    assert summary["ticks"] == pytest.approx(10_000, abs=5)
    print("trips:", summary["watchdog_trips"])
    assert _data_trips(summary) == {}
    print("with stalled/killed subscribers:", summary["timing"])
