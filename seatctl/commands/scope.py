"""``seatctl scope [--bind HOST:PORT] [--token T] [RUN.h5]``: the live scope's web page.

The first line on stdout is the page's URL (with ``?token=`` when one is needed). Bound
to anything but a loopback address the page requires a token, generated here when none
is given. Without a run file it shows the daemon on this machine (its telemetry socket,
``runtime.telemetry_socket`` of the default config unless ``--socket``), waiting for one
when none runs.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import ipaddress
import secrets
import signal
import sys
from pathlib import Path
from typing import Any

from seatctl.errors import InputFileError, UsageError

DEFAULT_BIND = "127.0.0.1:8470"


def parse_bind(text: str) -> tuple[str, int]:
    """``HOST:PORT`` (IPv6 as ``[::1]:PORT``) to a host and a port in 0..65535."""
    host, sep, port_text = text.rpartition(":")
    host = host.strip("[]")
    try:
        port = int(port_text)
    except ValueError:
        port = -1
    if not sep or not host or not 0 <= port <= 65535:
        raise UsageError(f"--bind: expected HOST:PORT with a port in 0..65535, got {text!r}")
    return host, port


def is_loopback(host: str) -> bool:
    """True for ``localhost`` and loopback addresses (no token needed there)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def register(sub: Any) -> None:
    """Add the ``scope`` subcommand to the CLI's subparsers."""
    parser = sub.add_parser(
        "scope",
        help="live web scope of the running daemon, or of a recording",
        description="Serve a read-only web page with strip charts, comfort figures, the "
        "watchdog's state and trip log, loop health and a transmissibility estimate: of "
        "the daemon running on this machine, or of RUN.h5 with a time slider. The first "
        "line printed is the page's URL.",
    )
    parser.add_argument("recording", nargs="?", metavar="RUN.h5", help="recording to show")
    parser.add_argument(
        "--bind",
        metavar="HOST:PORT",
        default=DEFAULT_BIND,
        help=f"address to serve on (default {DEFAULT_BIND}; a non-loopback host needs a "
        "token); port 0 picks a free one",
    )
    parser.add_argument(
        "--token",
        metavar="T",
        default=None,
        help="token every request must carry (default: none on loopback, generated otherwise)",
    )
    parser.add_argument(
        "--socket",
        metavar="PATH",
        default=None,
        help="the daemon's telemetry socket (default: runtime.telemetry_socket's auto path)",
    )
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Start the scope's server and serve until SIGINT/SIGTERM."""
    from seatctl.runtime.telemetry import default_socket_path
    from seatctl.scope.server import LiveSource, RecordingSource, serve

    host, port = parse_bind(args.bind)
    token: str | None = args.token
    if token is not None and not token:
        raise UsageError("--token: must not be empty")
    if token is None and not is_loopback(host):
        token = secrets.token_urlsafe(24)
    source: LiveSource | RecordingSource
    if args.recording is not None:
        path = Path(args.recording)
        if not path.is_file():
            raise InputFileError(str(path), "no such recording (allowed: a RUN.h5 file)")
        source = RecordingSource(path)
    else:
        socket_path = Path(args.socket) if args.socket else default_socket_path()
        source = LiveSource(socket_path)

    def ready(bound_port: int) -> None:
        shown = f"[{host}]" if ":" in host else host
        url = f"http://{shown}:{bound_port}/"
        if token is not None:
            url += f"?token={token}"
        print(url, flush=True)

    async def main() -> None:
        task = asyncio.create_task(serve(source, host, port, token, ready))
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(sig, task.cancel)
        with contextlib.suppress(asyncio.CancelledError):
            await task

    try:
        asyncio.run(main())
    except OSError as exc:
        print(f"seatctl scope: cannot serve on {args.bind}: {exc.strerror or exc}", file=sys.stderr)
        return 1
    return 0
