"""Real ``seatctl run`` and ``seatctl fake-target`` processes for the loop's attack replays.

Imported by name (pytest puts this folder on sys.path; the tests are not a package). The
daemon logs JSON lines on stderr when stderr is not a terminal; a reader thread keeps them
and notes when ``activated`` arrived. The sim backend's amplifier logs its own state
changes to ``SEATCTL_SIM_APPLIED_LOG`` and the fake target every applied current to its
``--status-file``: that is where a test reads what reached the coil.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import threading
import time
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


def daemon_env(**extra: str) -> dict[str, str]:
    """This environment without systemd's variables or an inherited applied log."""
    env = {
        k: v
        for k, v in os.environ.items()
        if k not in ("NOTIFY_SOCKET", "WATCHDOG_USEC", "WATCHDOG_PID", APPLIED_LOG_ENV)
    }
    env.update(extra)
    return env


def warm_kernels() -> None:
    """Fill numba's on-disk caches so no test waits for a compile it did not time."""
    subprocess.run(
        [*seatctl_command(), "run", "--backend", "sim", "--duration", "0.3", "--json"],
        env=daemon_env(),
        capture_output=True,
        timeout=600,
        check=True,
    )


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class SeatctlProcess:
    """A ``seatctl`` child with its stderr read line by line in the background."""

    def __init__(self, args: list[str], env: dict[str, str]) -> None:
        self.proc = subprocess.Popen(
            [*seatctl_command(), *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
        )
        self.stderr_lines: list[str] = []
        self.activated = threading.Event()
        self._reader = threading.Thread(target=self._read_stderr, daemon=True)
        self._reader.start()

    def _read_stderr(self) -> None:
        assert self.proc.stderr is not None
        for line in self.proc.stderr:
            self.stderr_lines.append(line)
            if '"activated"' in line:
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

    def finish(self, timeout_s: float = 60.0) -> tuple[int, str, str]:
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
        """Make sure the child is gone (teardown)."""
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()


@dataclass(frozen=True, slots=True)
class SimAmplifierEvent:
    """One line of the sim amplifier's own log (``SEATCTL_SIM_APPLIED_LOG``)."""

    t_s: float
    kind: str  # "write", "enable" or "safe"
    applied_a: float
    enabled: bool


def read_sim_amplifier_log(path: Path) -> list[SimAmplifierEvent]:
    """Parse the sim amplifier's log (a torn last line is ignored)."""
    events: list[SimAmplifierEvent] = []
    if not path.exists():
        return events
    for line in path.read_text().splitlines():
        parts = line.split()
        try:
            if parts[1] == "write":
                events.append(
                    SimAmplifierEvent(float(parts[0]), "write", float(parts[4]), parts[6] == "1")
                )
            else:
                events.append(SimAmplifierEvent(float(parts[0]), parts[1], 0.0, parts[3] == "1"))
        except (IndexError, ValueError):
            continue
    return events


def read_json_lines(path: Path) -> list[dict[str, Any]]:
    """The fake target's status file, one event per line (a torn last line is ignored)."""
    events: list[dict[str, Any]] = []
    if not path.exists():
        return events
    for line in path.read_text().splitlines():
        try:
            events.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return events
