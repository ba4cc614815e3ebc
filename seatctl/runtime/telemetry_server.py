"""The telemetry server process: hands the daemon's telemetry memfd to local subscribers.

Started by :class:`seatctl.runtime.telemetry.Telemetry` as
``python -m seatctl.runtime.telemetry_server FD``; its stdin's first line is the spec
(``socket`` path and the subscribers' ``header``). It runs in its own process so that
accepting and serving never takes the control loop's GIL.

Each subscriber that connects receives one message: the header as JSON (one line) with
the memfd attached (SCM_RIGHTS). After that nothing more is ever sent; the connection
stays open only so that its end tells the subscriber the daemon is gone (this process
exits when its stdin ends, i.e. the daemon stopped or died). Whatever a subscriber sends
is read and discarded. A subscriber that does not read cannot hold anything up: the one
send is non-blocking and a subscriber whose socket cannot take it is dropped.
"""

from __future__ import annotations

import contextlib
import json
import os
import select
import signal
import socket
import stat
import sys
from pathlib import Path

#: At most this many subscribers at once (each costs a descriptor here, nothing else).
MAX_SUBSCRIBERS = 64


def _claim(path: Path) -> socket.socket | None:
    """Bind the listening socket, unless a live daemon already serves ``path``."""
    path.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
    folder = path.parent.stat()
    if folder.st_uid != os.getuid() or folder.st_mode & 0o002:
        # Someone else's folder (a pre-made /tmp/seatctl-UID) could swap the socket.
        print(
            f"seatctl telemetry: {path.parent} is not this user's own folder; not serving",
            file=sys.stderr,
        )
        return None
    if path.exists() or path.is_symlink():
        if not stat.S_ISSOCK(path.lstat().st_mode):
            print(f"seatctl telemetry: {path} exists and is not a socket", file=sys.stderr)
            return None
        probe = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            probe.settimeout(0.5)
            probe.connect(str(path))
        except OSError:
            path.unlink()  # left behind by a daemon that was killed
        else:
            print(f"seatctl telemetry: {path} is served by another daemon", file=sys.stderr)
            return None
        finally:
            probe.close()
    listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    listener.bind(str(path))
    # Local users of the daemon's group may watch; nobody else.
    os.chmod(path, 0o660)
    listener.listen(16)
    listener.setblocking(False)
    return listener


def serve(fd: int) -> None:
    """Serve the memfd ``fd`` until stdin ends."""
    line = sys.stdin.buffer.readline()
    if not line:
        return
    spec = json.loads(line)
    path = Path(spec["socket"])
    message = (json.dumps(spec["header"]) + "\n").encode()
    try:
        listener = _claim(path)
    except OSError as exc:
        print(f"seatctl telemetry: cannot serve on {path}: {exc}", file=sys.stderr)
        listener = None
    stdin = sys.stdin.fileno()
    clients: set[socket.socket] = set()
    try:
        while True:
            watched: list[int | socket.socket] = [stdin, *clients]
            if listener is not None:
                watched.append(listener)
            ready, _, _ = select.select(watched, [], [])
            if stdin in ready and not os.read(stdin, 4096):
                return  # the daemon closed the pipe or died
            if listener is not None and listener in ready:
                _accept(listener, clients, message, fd)
            for client in [c for c in clients if c in ready]:
                try:
                    data = client.recv(4096)
                except OSError:
                    data = b""
                if not data:
                    clients.discard(client)
                    client.close()
    finally:
        for client in clients:
            client.close()
        if listener is not None:
            listener.close()
            with contextlib.suppress(OSError):
                path.unlink()


def _accept(listener: socket.socket, clients: set[socket.socket], message: bytes, fd: int) -> None:
    try:
        client, _ = listener.accept()
    except OSError:
        return
    client.setblocking(False)
    if len(clients) >= MAX_SUBSCRIBERS:
        client.close()
        return
    try:
        sent = socket.send_fds(client, [message], [fd])
    except OSError:
        sent = 0
    if sent != len(message):
        client.close()  # a subscriber that cannot take one message is not served
        return
    clients.add(client)


def main() -> None:
    """Entry point: ``python -m seatctl.runtime.telemetry_server FD``."""
    # The daemon's signals are the daemon's: this process ends with its pipe.
    for name in ("SIGINT", "SIGHUP", "SIGTSTP"):
        signal.signal(getattr(signal, name), signal.SIG_IGN)
    signal.signal(signal.SIGPIPE, signal.SIG_IGN)
    serve(int(sys.argv[1]))


if __name__ == "__main__":
    main()
