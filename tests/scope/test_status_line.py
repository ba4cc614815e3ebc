"""``seatctl run`` on a terminal: one live status line, redrawn at least twice a second."""

from __future__ import annotations

import os
import pty
import re
import select
import subprocess
import time
from pathlib import Path

from scope_support import child_env, seatctl_cmd

from seatctl.scope.figures import LiveFigures
from seatctl.scope.status_line import format_status


def test_status_line_on_a_tty_replaces_the_periodic_log_line(tmp_path: Path) -> None:
    master, slave = pty.openpty()
    env = {k: v for k, v in child_env().items() if k not in ("INVOCATION_ID", "JOURNAL_STREAM")}
    env["NO_COLOR"] = "1"
    sock = tmp_path / "t.sock"
    proc = subprocess.Popen(
        [*seatctl_cmd(), "run", "--backend", "sim", "--duration", "6",
         "--set", "runtime.status_interval_s=1", "--set", f"runtime.telemetry_socket={sock}"],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=slave,
        env=env,
    )  # fmt: skip
    os.close(slave)
    chunks: list[tuple[float, bytes]] = []
    try:
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline:
            ready, _, _ = select.select([master], [], [], 0.5)
            if ready:
                try:
                    data = os.read(master, 65536)
                except OSError:
                    break  # the terminal's other end closed
                if not data:
                    break
                chunks.append((time.monotonic(), data))
            elif proc.poll() is not None:
                break
        proc.wait(60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        os.close(master)
    assert proc.returncode == 0
    text = b"".join(c for _, c in chunks).decode("utf-8", "replace")
    # Each redraw returns to the line's start and clears it.
    draws = [(t, c) for t, c in chunks if b"\r\x1b[Kt " in c]
    lines = re.findall(r"\r\x1b\[K(t [^\r\n]*)", text)
    assert any("armed" in line and "FW-RMS(10 s)" in line and "A" in line for line in lines)
    assert any(re.search(r"wake p99 \d+ µs", line) for line in lines), lines[-3:]
    # A loaded machine may stall the loop into real trips; the line must count them either way.
    assert any("overruns" in line and re.search(r"trips \d+", line) for line in lines)
    span_s = draws[-1][0] - draws[0][0]
    print(f"{len(draws)} redraws in {span_s:.1f} s")
    assert len(draws) >= 2 * span_s * 0.8  # at least ~2 a second
    assert "[seatctl.daemon] total_ticks" not in text and " loop " not in text


def test_format_status_names_every_figure() -> None:
    import numpy as np

    from seatctl.kernels.watchdog import REASON_NAMES
    from seatctl.runtime.loop import RECORD_CHANNELS
    from seatctl.runtime.telemetry import WATCHDOG_COLUMNS, telemetry_dtype

    dtype = telemetry_dtype((*RECORD_CHANNELS, *WATCHDOG_COLUMNS))
    rows = np.zeros(100, dtype=dtype)
    rows["t"] = np.arange(100) * 0.001
    rows["fresh"] = 1.0
    rows["i_cmd"] = 1.5
    rows["wd_latched"][50:] = 1.0
    rows["wd_active_reason"][50:] = REASON_NAMES.index("stale")
    rows["wd_trips_stale"][50:] = 1.0
    figures = LiveFigures({"period_s": 0.001, "skip_s": 0.0, "reason_names": REASON_NAMES})
    figures.update(rows)
    line = format_status(figures)
    assert line.startswith("t 0.1 s  i 1.50 A  latched stale  FW-RMS(10 s) 0.000 m/s²")
    assert line.endswith("overruns 0  trips 1")
