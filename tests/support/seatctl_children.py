"""Real ``seatctl`` child processes for the tests: the daemon, the fake target, their logs.

One helper for the whole test tree, imported by name: ``pyproject.toml`` puts
``tests/support`` on pytest's ``sys.path`` (the tests are not a package).

The daemon logs JSON lines on stderr when stderr is not a terminal; a reader thread keeps
them and notes when the ``activated`` line arrived. With ``SEATCTL_SIM_APPLIED_LOG`` the
sim backend's amplifier appends its state changes to a file (see :mod:`drivers.sim`),
which is how a test sees the last current written by a process it killed; the fake
target writes every applied current to its ``--status-file``.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from drivers.sim import APPLIED_LOG_ENV

REPO = Path(__file__).resolve().parents[2]


def seatctl_command() -> list[str]:
    """The installed ``seatctl`` console script beside this interpreter, or ``-m``."""
    script = Path(sys.executable).with_name("seatctl")
    if script.is_file():
        return [str(script)]
    return [sys.executable, "-m", "seatctl.cli"]


def child_env(**extra: str) -> dict[str, str]:
    """This environment without systemd's variables or an inherited applied log, plus
    ``extra``."""
    env = {
        k: v
        for k, v in os.environ.items()
        if k not in ("NOTIFY_SOCKET", "WATCHDOG_USEC", "WATCHDOG_PID", APPLIED_LOG_ENV)
    }
    env.update(extra)
    return env


def warm_kernels() -> None:
    """Run the daemon once so numba's on-disk caches are filled before anything is timed."""
    subprocess.run(
        [*seatctl_command(), "run", "--backend", "sim", "--duration", "0.5", "--json"],
        env=child_env(),
        capture_output=True,
        timeout=600,
        check=True,
    )


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def loopback_link_args() -> list[str]:
    """``--set`` arguments putting a daemon and a ``seatctl fake-target`` on two fresh UDP
    ports of 127.0.0.1 (the same list serves both: each side binds its own end)."""
    host_port, target_port = free_udp_port(), free_udp_port()
    return [
        "--set",
        f"backend.udp.bind=127.0.0.1:{host_port}",
        "--set",
        f"backend.udp.peer=127.0.0.1:{target_port}",
    ]


class Daemon:
    """A running ``seatctl`` child with its stderr read line by line in the background.

    Parameters
    ----------
    args
        Arguments after ``seatctl``.
    env
        Environment of the child (see :func:`child_env`).
    """

    def __init__(self, args: list[str], env: dict[str, str]) -> None:
        self.launched_monotonic_s = time.monotonic()
        self.proc = subprocess.Popen(
            [*seatctl_command(), *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
        )
        self.stderr_lines: list[str] = []
        self.activated = threading.Event()
        self.activated_seen_s = float("nan")
        self._reader = threading.Thread(target=self._read_stderr, daemon=True)
        self._reader.start()

    def _read_stderr(self) -> None:
        assert self.proc.stderr is not None
        for line in self.proc.stderr:
            self.stderr_lines.append(line)
            if not self.activated.is_set() and '"activated"' in line:
                self.activated_seen_s = time.monotonic()
                self.activated.set()

    def wait_activated(self, timeout_s: float = 120.0) -> None:
        """Block until the daemon logged ``activated``; fail with its stderr if it died."""
        deadline = time.monotonic() + timeout_s
        while not self.activated.wait(0.05):
            if self.proc.poll() is not None or time.monotonic() > deadline:
                self._reader.join(2.0)
                raise AssertionError(
                    f"daemon did not activate (rc={self.proc.poll()}):\n"
                    + "".join(self.stderr_lines)
                )

    def finish(self, timeout_s: float = 120.0) -> tuple[int, str, str]:
        """Wait for exit; returns ``(returncode, stdout, stderr)``."""
        try:
            out, _ = self.proc.communicate(timeout=timeout_s)
        finally:
            if self.proc.poll() is None:
                self.proc.kill()
                self.proc.wait()
        self._reader.join(5.0)
        return self.proc.returncode, out, "".join(self.stderr_lines)

    def kill(self) -> None:
        """Make sure the child is gone (test teardown)."""
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()


@dataclass(frozen=True, slots=True)
class AmplifierEvent:
    """One line of the sim amplifier's state log (``SEATCTL_SIM_APPLIED_LOG``)."""

    t_s: float
    kind: str  # "write", "enable" or "safe"
    commanded_a: float
    applied_a: float
    enabled: bool


def read_applied_log(path: Path) -> list[AmplifierEvent]:
    """Parse the file ``SEATCTL_SIM_APPLIED_LOG`` named (a torn last line is ignored)."""
    events: list[AmplifierEvent] = []
    if not path.exists():
        return events
    for line in path.read_text().splitlines():
        parts = line.split()
        try:
            if parts[1] == "write":
                events.append(
                    AmplifierEvent(
                        float(parts[0]), "write", float(parts[2]), float(parts[4]), parts[6] == "1"
                    )
                )
            else:
                events.append(AmplifierEvent(float(parts[0]), parts[1], 0.0, 0.0, parts[3] == "1"))
        except (IndexError, ValueError):
            continue
    return events


def read_json_lines(path: Path) -> list[dict[str, Any]]:
    """The fake target's status file, one event per line (a torn last line is ignored)."""
    events: list[dict[str, Any]] = []
    if not path.exists():
        return events
    for line in path.read_text(encoding="utf-8").splitlines():
        try:
            events.append(json.loads(line))
        except json.JSONDecodeError:  # a line still being written
            continue
    return events


def json_payload(stdout: str) -> dict[str, Any]:
    """The ``--json`` object printed on stdout."""
    payload: dict[str, Any] = json.loads(stdout)
    return payload


class FakeTargetChild:
    """A ``seatctl fake-target`` child; ``stderr`` holds what it said once it has exited."""

    def __init__(self, proc: subprocess.Popen[str]) -> None:
        self.proc = proc
        self.stderr = ""
        self._stopped = False

    def stop(self) -> None:
        """SIGTERM (its safe stop), SIGKILL after 30 s; keeps its stderr."""
        if self._stopped:
            return
        self._stopped = True
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        try:
            _, err = self.proc.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            _, err = self.proc.communicate()
        self.stderr = err or ""


@contextmanager
def running_fake_target(
    args: Sequence[str],
    status_file: Path,
    *,
    env: dict[str, str] | None = None,
    start_timeout_s: float = 120.0,
) -> Iterator[FakeTargetChild]:
    """A ``seatctl fake-target`` child, up once its status file has its ``start`` line.

    Parameters
    ----------
    args
        Arguments after ``fake-target`` (config, link, case), without ``--status-file``.
    status_file
        Where the fake writes its events; read it after the block for what it applied.
    env
        Environment of the child (default :func:`child_env`).
    start_timeout_s
        How long the fake may take to write ``start`` (numba compiles on a cold cache).

    Yields
    ------
    FakeTargetChild
        The child; on leaving the block it is stopped (:meth:`FakeTargetChild.stop`), so
        its safe stop has run when the status file is read.
    """
    fake = FakeTargetChild(
        subprocess.Popen(
            [*seatctl_command(), "fake-target", *args, "--status-file", str(status_file)],
            cwd=REPO,
            env=child_env() if env is None else env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
    )
    try:
        deadline = time.monotonic() + start_timeout_s
        while not (status_file.exists() and '"start"' in status_file.read_text()):
            if fake.proc.poll() is not None or time.monotonic() > deadline:
                fake.stop()
                raise AssertionError(f"fake target did not start:\n{fake.stderr}")
            time.sleep(0.05)
        yield fake
    finally:
        fake.stop()
