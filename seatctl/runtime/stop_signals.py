"""Every signal that would end the process becomes a request for the safe stop.

A signal whose default action terminates the process (signal(7): "Term" and "Core") would
kill the daemon between two ticks with the amplifier enabled and the recording open. While
:func:`stop_on_signals` is active, each such signal only records its name in a
:class:`StopFlag`; the loop sees the flag at its next tick and the lifecycle's safe stop
(0 A, amplifier disabled, recording closed, summary) runs as for the end of ``--duration``.

The handler never raises and does nothing else, so a second signal arriving during the
stop, the close or the summary cannot interrupt them: it is recorded (the first reason
wins) and ignored.

Left to the kernel's default on purpose:

- SIGKILL and SIGSTOP cannot be caught;
- SIGSEGV, SIGBUS, SIGILL and SIGFPE report a fault of this process's own code: a handler
  that returns runs the faulting instruction again, forever, so the process must die and
  the far end's heartbeat (0 A after 50 ms without a command) makes the seat safe;
- a signal already ignored when the guard is entered (``nohup`` ignores SIGHUP, a
  background job inherits SIGINT ignored) stays ignored: it cannot end the process. SIGINT,
  SIGTERM, SIGPIPE and SIGXFSZ are the exceptions: the first two are how a stop is asked
  for, and the interpreter itself ignores the other two at start-up, so their being
  ignored says nothing about what the user wanted.
"""

from __future__ import annotations

import signal
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType
from typing import Any

__all__ = ["TERMINATING_SIGNALS", "StopFlag", "signal_name", "stop_on_signals"]

_FAULT_SIGNALS = frozenset(
    getattr(signal, name)
    for name in ("SIGSEGV", "SIGBUS", "SIGILL", "SIGFPE")
    if hasattr(signal, name)
)

# signal(7), Linux: the signals whose default disposition is Term or Core.
_TERMINATING_NAMES = (
    "SIGHUP",
    "SIGINT",
    "SIGQUIT",
    "SIGILL",
    "SIGTRAP",
    "SIGABRT",
    "SIGBUS",
    "SIGFPE",
    "SIGUSR1",
    "SIGSEGV",
    "SIGUSR2",
    "SIGPIPE",
    "SIGALRM",
    "SIGTERM",
    "SIGSTKFLT",
    "SIGXCPU",
    "SIGXFSZ",
    "SIGVTALRM",
    "SIGPROF",
    "SIGIO",
    "SIGPWR",
    "SIGSYS",
)
#: Always handled, whatever the disposition inherited at start.
_ALWAYS = frozenset(
    getattr(signal, name)
    for name in ("SIGINT", "SIGTERM", "SIGPIPE", "SIGXFSZ")
    if hasattr(signal, name)
)


def _terminating_signals() -> tuple[int, ...]:
    found = {int(getattr(signal, name)) for name in _TERMINATING_NAMES if hasattr(signal, name)}
    if hasattr(signal, "SIGRTMIN") and hasattr(signal, "SIGRTMAX"):
        # Real-time signals terminate by default too.
        found.update(range(int(signal.SIGRTMIN), int(signal.SIGRTMAX) + 1))
    return tuple(sorted(found - {int(s) for s in _FAULT_SIGNALS}))


#: The signals :func:`stop_on_signals` turns into a safe stop, by number.
TERMINATING_SIGNALS: tuple[int, ...] = _terminating_signals()


def signal_name(signum: int) -> str:
    """``SIGHUP``, ``SIGRTMIN+3``, ... for a signal number (never raises)."""
    try:
        return signal.Signals(signum).name
    except ValueError:
        rtmin = int(getattr(signal, "SIGRTMIN", 0))
        if rtmin and signum > rtmin:
            return f"SIGRTMIN+{signum - rtmin}"
        return f"signal {signum}"


class StopFlag:
    """Set by a signal handler or a test; the loop checks it once per tick."""

    def __init__(self) -> None:
        self.reason: str | None = None

    def set(self, reason: str) -> None:
        """Ask the loop to stop at the next tick (the first reason is kept)."""
        if self.reason is None:
            self.reason = reason

    def __bool__(self) -> bool:
        return self.reason is not None


@contextmanager
def stop_on_signals(flag: StopFlag, *, final: bool = False) -> Iterator[None]:
    """Turn every terminating signal into ``flag.set(<signal name>)`` while active.

    Parameters
    ----------
    flag
        Set with the name of the first signal received (``"SIGTERM"``, ``"SIGHUP"``, ...).
    final
        The caller ends the process right after the guard (a command's handler). Once a
        signal has asked for the stop, the terminating signals are then left ignored
        instead of restored: one arriving while the interpreter shuts down (after the safe
        stop and the summary) would otherwise kill the process with its default action
        and turn a finished, safe stop into a death by signal.

    Notes
    -----
    Only possible in the main thread. The previous handlers are restored on exit.
    """
    # Names are looked up now: the handler must not allocate an enum lookup that can fail.
    names = {signum: signal_name(signum) for signum in TERMINATING_SIGNALS}
    received: list[int] = []

    def handler(signum: int, _frame: FrameType | None) -> None:
        if not received:
            received.append(signum)
        flag.set(names.get(signum, "signal"))

    previous: dict[int, Any] = {}
    try:
        for signum in TERMINATING_SIGNALS:
            old = signal.getsignal(signum)
            if old is signal.SIG_IGN and signum not in _ALWAYS:
                continue
            try:
                previous[signum] = signal.signal(signum, handler)
            except (OSError, ValueError):
                continue  # reserved by the C library on this system
        yield
    finally:
        leave_ignored = final and bool(received)
        for signum, old in previous.items():
            if leave_ignored:
                signal.signal(signum, signal.SIG_IGN)
            else:
                # None: the previous handler was installed outside Python; the default is
                # the closest this can restore.
                signal.signal(signum, signal.SIG_DFL if old is None else old)
