"""The systemd notification protocol (``sd_notify``), spoken directly on the socket.

systemd passes the address of an ``AF_UNIX`` datagram socket in ``NOTIFY_SOCKET`` (a path,
or an abstract-namespace name written with a leading ``@``); each notification is one
datagram of newline-separated ``KEY=VALUE`` assignments. Twenty lines of socket code
avoid a C dependency and keep the failure behaviour ours: a send never raises into the
control loop, and failures are counted and the first one logged, never swallowed
silently (docs/design.md 8).
"""

from __future__ import annotations

import os
import socket
from collections.abc import Mapping
from typing import Any

from hal.resource import Resource

__all__ = ["SdNotifier", "watchdog_interval_s"]


def _address(raw: str) -> str:
    # '@name' is systemd's spelling of the Linux abstract namespace, whose addresses
    # start with a NUL byte.
    return "\0" + raw[1:] if raw.startswith("@") else raw


def watchdog_interval_s(env: Mapping[str, str] | None = None) -> float | None:
    """The service watchdog interval systemd expects pings within [s], or None.

    Parameters
    ----------
    env
        Environment to read (default ``os.environ``): ``WATCHDOG_USEC`` and, when set,
        ``WATCHDOG_PID``, which must be this process (otherwise the watchdog belongs to
        another process, e.g. a parent shell script, and we must not ping it).

    Returns
    -------
    float or None
        ``WATCHDOG_USEC`` in seconds; None when there is no watchdog for this process or
        the variables are malformed. Ping at half of it (:meth:`SdNotifier.ping_interval_s`).
    """
    env = os.environ if env is None else env
    usec = env.get("WATCHDOG_USEC")
    if not usec:
        return None
    pid = env.get("WATCHDOG_PID")
    try:
        if pid and int(pid) != os.getpid():
            return None
        value = int(usec)
    except ValueError:
        return None
    return value * 1e-6 if value > 0 else None


class SdNotifier(Resource):
    """Send ``READY=1``, ``WATCHDOG=1``, ``STATUS=...`` and ``STOPPING=1`` to systemd.

    A no-op when ``NOTIFY_SOCKET`` is unset (running by hand, in tests, in CI).

    Parameters
    ----------
    env
        Environment to read (default ``os.environ``).
    log
        structlog logger for the first send failure; ``None`` stays quiet (the count
        :attr:`errors` still rises).
    unset_environment
        Remove ``NOTIFY_SOCKET``, ``WATCHDOG_USEC`` and ``WATCHDOG_PID`` from ``os.environ``
        so child processes (latency-test load, helpers) do not inherit them, like
        ``sd_notify(unset_environment=1, ...)``.
    """

    __slots__ = ("_address", "_log", "_sock", "_watchdog_s", "errors", "last_error", "sent")

    _WATCHDOG = b"WATCHDOG=1"
    _STOPPING = b"STOPPING=1"

    def __init__(
        self,
        env: Mapping[str, str] | None = None,
        log: Any = None,
        unset_environment: bool = False,
    ) -> None:
        env = os.environ if env is None else env
        raw = env.get("NOTIFY_SOCKET", "")
        self._log = log
        self._sock: socket.socket | None = None
        self._address = ""
        #: Datagrams sent successfully.
        self.sent = 0
        #: Sends that failed (socket gone, queue full, ...).
        self.errors = 0
        #: Text of the most recent failure, for the status line.
        self.last_error = ""
        if raw and (raw.startswith(("/", "@"))):
            self._address = _address(raw)
            # Non-blocking: if systemd's queue is full the loop must not wait on it.
            self._sock = socket.socket(
                socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC | socket.SOCK_NONBLOCK
            )
        elif raw:
            self._failed(f"NOTIFY_SOCKET {raw!r} is neither a path nor an @abstract name")
        # Read now: unset_environment removes the variables below.
        self._watchdog_s = watchdog_interval_s(env)
        if unset_environment:
            for key in ("NOTIFY_SOCKET", "WATCHDOG_USEC", "WATCHDOG_PID"):
                os.environ.pop(key, None)

    @property
    def enabled(self) -> bool:
        """True when there is a notification socket to talk to."""
        return self._sock is not None

    def ping_interval_s(self, env: Mapping[str, str] | None = None) -> float | None:
        """Half the watchdog interval [s]: how often the loop should call :meth:`watchdog`.

        Parameters
        ----------
        env
            Environment to read; default: the one seen at construction.

        Returns
        -------
        float or None
            None when systemd runs no watchdog for this process.
        """
        interval = self._watchdog_s if env is None else watchdog_interval_s(env)
        return None if interval is None else interval / 2.0

    def notify(self, message: str | bytes) -> bool:
        """Send one raw notification (``KEY=VALUE`` lines); True when it was sent."""
        sock = self._sock
        if sock is None:
            return False
        data = message.encode("utf-8") if isinstance(message, str) else message
        try:
            sock.sendto(data, self._address)
        except OSError as exc:
            self._failed(f"{type(exc).__name__}: {exc}")
            return False
        self.sent += 1
        return True

    def ready(self, status: str | None = None) -> bool:
        """``READY=1`` (after activate), optionally with a ``STATUS=`` line."""
        message = "READY=1" if status is None else f"READY=1\nSTATUS={_one_line(status)}"
        return self.notify(message)

    def watchdog(self) -> bool:
        """``WATCHDOG=1``: the loop is alive (pre-encoded; safe to call from the loop)."""
        return self.notify(self._WATCHDOG)

    def status(self, text: str) -> bool:
        """``STATUS=text``, shown by ``systemctl status`` (newlines become spaces)."""
        return self.notify(f"STATUS={_one_line(text)}")

    def stopping(self) -> bool:
        """``STOPPING=1``: shutdown has begun."""
        return self.notify(self._STOPPING)

    def close(self) -> None:
        """Close the socket; later calls are no-ops."""
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    def _failed(self, reason: str) -> None:
        self.errors += 1
        self.last_error = reason
        if self.errors == 1 and self._log is not None:
            # Only the first: a vanished socket would otherwise log at the ping rate.
            self._log.warning("sd_notify failed", reason=reason, note="further failures counted")


def _one_line(text: str) -> str:
    return " ".join(text.splitlines())
