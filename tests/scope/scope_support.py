"""Real processes for the scope's tests: ``seatctl run``, ``seatctl scope``, chromium.

The daemon and the scope are child processes talking over a telemetry socket in the
test's folder; the browser is Debian's chromium driven by chromedriver (selenium). A test
that needs the browser is skipped, with the reason, only when chromium or chromedriver is
not installed.
"""

from __future__ import annotations

import json
import os
import shutil
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMEDRIVER = shutil.which("chromedriver")
#: When set, screenshots are also copied into this folder.
SCREENSHOT_ENV = "SEATCTL_SCOPE_SCREENSHOTS"


def seatctl_cmd() -> list[str]:
    """The ``seatctl`` console script beside this interpreter, or ``-m``."""
    script = Path(sys.executable).with_name("seatctl")
    return [str(script)] if script.is_file() else [sys.executable, "-m", "seatctl.cli"]


def child_env() -> dict[str, str]:
    """This environment without systemd's variables."""
    drop = ("NOTIFY_SOCKET", "WATCHDOG_USEC", "WATCHDOG_PID", "SEATCTL_SIM_APPLIED_LOG")
    return {k: v for k, v in os.environ.items() if k not in drop}


def free_udp_port() -> int:
    """A UDP port on loopback that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Child:
    """A seatctl child process with stderr collected in the background."""

    def __init__(self, args: list[str]) -> None:
        self.proc = subprocess.Popen(
            [*seatctl_cmd(), *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=child_env(),
        )
        self.stderr_lines: list[str] = []
        self.activated = threading.Event()
        self.activated_unix_s = float("nan")
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stderr is not None
        for line in self.proc.stderr:
            self.stderr_lines.append(line)
            if not self.activated.is_set() and '"activated"' in line:
                self.activated_unix_s = time.time()
                self.activated.set()

    def wait_activated(self, timeout_s: float = 180.0) -> None:
        """Block until the daemon logged ``activated``."""
        deadline = time.monotonic() + timeout_s
        while not self.activated.wait(0.05):
            if self.proc.poll() is not None or time.monotonic() > deadline:
                raise AssertionError("daemon did not activate:\n" + "".join(self.stderr_lines))

    def finish(self, timeout_s: float = 180.0) -> tuple[int, str]:
        """Wait for exit; ``(returncode, stdout)``."""
        # stdout here, stderr in the reader thread (communicate would read both).
        assert self.proc.stdout is not None
        try:
            self.proc.wait(timeout=timeout_s)
            out = self.proc.stdout.read()
        finally:
            self.kill()
        self._reader.join(5.0)
        return self.proc.returncode, out

    def summary(self, timeout_s: float = 180.0) -> dict[str, Any]:
        """The JSON summary of a ``run --json`` child, once it ended."""
        code, out = self.finish(timeout_s)
        assert code == 0, "".join(self.stderr_lines)
        payload: dict[str, Any] = json.loads(out)
        return payload

    def kill(self) -> None:
        """Make sure the child is gone."""
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()


class Scope(Child):
    """``seatctl scope`` with its URL (its first stdout line)."""

    def __init__(self, args: list[str]) -> None:
        super().__init__(["scope", "--bind", "127.0.0.1:0", *args])
        assert self.proc.stdout is not None
        self.url = self.proc.stdout.readline().strip()
        if not self.url:
            self.kill()
            raise AssertionError("scope printed no URL:\n" + "".join(self.stderr_lines))

    def stop(self) -> None:
        """SIGTERM, then wait."""
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.kill()


def run_args(sock: Path, *extra: str) -> list[str]:
    """``seatctl run`` on the sim backend, real time, telemetry on ``sock``."""
    return [
        "run",
        "--backend",
        "sim",
        "--json",
        "--set",
        f"runtime.telemetry_socket={sock}",
        *extra,
    ]


@contextmanager
def browser() -> Iterator[Any]:
    """A headless chromium (skips the test when chromium is not installed)."""
    if CHROMIUM is None or CHROMEDRIVER is None:
        pytest.skip("chromium and chromium-driver are not installed (apt-get install them)")
    from selenium import webdriver
    from selenium.webdriver.chrome.options import Options
    from selenium.webdriver.chrome.service import Service

    options = Options()
    options.binary_location = CHROMIUM
    for arg in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage"):
        options.add_argument(arg)
    options.add_argument("--window-size=1400,950")
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)
    try:
        yield driver
    finally:
        driver.quit()


def page_stats(driver: Any) -> dict[str, Any]:
    """The page's own counters (``window.scopeStats``)."""
    stats: dict[str, Any] = json.loads(driver.execute_script("return JSON.stringify(scopeStats)"))
    return stats


def metric(driver: Any, key: str) -> float | None:
    """The number an element ``data-metric=key`` shows (None for '–')."""
    text = driver.find_element("css selector", f'[data-metric="{key}"]').text
    try:
        return float(text)
    except ValueError:
        return None


def watchdog_text(driver: Any) -> str:
    """The text of the ``data-watchdog`` element."""
    return str(driver.find_element("css selector", "[data-watchdog]").text)


def wait_for(predicate: Any, timeout_s: float, what: str) -> None:
    """Poll ``predicate`` until true, else fail naming ``what``."""
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.05)


def save_screenshot(driver: Any, path: Path) -> Path:
    """Screenshot into ``path`` and, with ``$SEATCTL_SCOPE_SCREENSHOTS``, a copy there."""
    driver.save_screenshot(str(path))
    extra = os.environ.get(SCREENSHOT_ENV)
    if extra:
        Path(extra).mkdir(parents=True, exist_ok=True)
        shutil.copy(path, Path(extra) / path.name)
    return path
