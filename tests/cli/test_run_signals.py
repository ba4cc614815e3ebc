"""Real signals to a real ``seatctl run --record`` process (docs/design.md 8, issue 4).

SIGTERM and SIGINT: exit 0 within 2 s, the recording closed (``complete``) and readable,
and the amplifier's last state 0 A and disabled, as the sim amplifier itself logged it
(``SEATCTL_SIM_APPLIED_LOG``), not as the daemon believes. kill -9: no safe stop can run,
but the recording is readable and lacks at most the last second.
"""

from __future__ import annotations

import signal
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from seatctl_children import Daemon, child_env, json_payload, read_applied_log

from drivers.sim import APPLIED_LOG_ENV
from seatctl.commands.report import write_report
from seatctl.io.recording import read_recording
from seatctl.runtime.loop import RECORD_CHANNELS

RUN_FOR_S = 2.0


@pytest.fixture
def daemons() -> Iterator[list[Daemon]]:
    started: list[Daemon] = []
    yield started
    for daemon in started:
        daemon.kill()


def _start(tmp_path: Path, daemons: list[Daemon], *extra: str) -> tuple[Daemon, Path, Path]:
    record = tmp_path / "run.h5"
    applied = tmp_path / "amplifier.log"
    daemon = Daemon(
        ["run", "--backend", "sim", "--record", str(record), *extra],
        child_env(**{APPLIED_LOG_ENV: str(applied)}),
    )
    daemons.append(daemon)
    daemon.wait_activated()
    return daemon, record, applied


@pytest.mark.usefixtures("warm_caches")
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_signal_stops_safely_with_a_complete_recording(
    sig: signal.Signals, tmp_path: Path, daemons: list[Daemon]
) -> None:
    daemon, record, applied = _start(tmp_path, daemons, "--json")
    time.sleep(RUN_FOR_S)
    sent = time.monotonic()
    daemon.proc.send_signal(sig)
    code, out, err = daemon.finish(timeout_s=30.0)
    exit_s = time.monotonic() - sent
    print(f"\n{sig.name}: exit {code} after {exit_s:.3f} s")
    assert code == 0, err
    assert exit_s < 2.0

    payload = json_payload(out)
    assert payload["stopped_by"] == sig.name
    assert payload["final_current_a"] == 0.0
    assert payload["amplifier_enabled_at_exit"] is False

    events = read_applied_log(applied)
    assert [e.kind for e in events].count("enable") == 1
    last_energised = max(
        i for i, e in enumerate(events) if e.kind == "write" and e.applied_a != 0.0
    )
    after = events[last_energised + 1 :]
    assert any(e.kind == "safe" for e in after), "no safe stop after the last current"
    assert all(e.applied_a == 0.0 for e in after)
    assert events[-1].kind == "safe"
    assert events[-1].enabled is False

    recording = read_recording(record)
    assert recording.complete
    assert tuple(recording.channels) == RECORD_CHANNELS
    assert len(recording) == payload["ticks"]
    assert recording.attrs["rows_written"] == payload["ticks"]
    assert recording.attrs["controller"] == "abcc"
    # It ran about RUN_FOR_S: at least a second of ticks even on a loaded machine.
    assert len(recording) > 1000
    assert np.all(np.diff(recording.tick) == 1)


@pytest.mark.usefixtures("warm_caches")
def test_kill_9_leaves_a_readable_recording_missing_at_most_a_second(
    tmp_path: Path, daemons: list[Daemon]
) -> None:
    daemon, record, applied = _start(tmp_path, daemons)
    time.sleep(3.0)
    killed = time.monotonic()
    daemon.proc.send_signal(signal.SIGKILL)
    code, _, _ = daemon.finish(timeout_s=30.0)
    assert code == -signal.SIGKILL

    recording = read_recording(record)
    assert not recording.complete
    assert len(recording) > 0
    # The loop starts right after the amplifier is enabled (logged on CLOCK_MONOTONIC by
    # the amplifier itself). Slots the scheduler skipped are in the `missed` channel, so
    # rows + skipped slots is the time the recording covers, in periods.
    enabled_at = next(e.t_s for e in read_applied_log(applied) if e.kind == "enable")
    covered_s = (len(recording) + recording.channels["missed"].sum()) * recording.period_s
    lost_s = (killed - enabled_at) - covered_s
    print(
        f"\nkill -9 after {killed - enabled_at:.3f} s of loop: {len(recording)} rows, "
        f"recording covers {covered_s:.3f} s, lost {lost_s:.3f} s"
    )
    assert lost_s < 1.0
    assert covered_s > 0.5

    # What was saved is reportable, and the report says the file was never closed.
    report = write_report(record, tmp_path / "report")
    assert report.complete is False
    assert report.rows == len(recording)
    assert "not closed" in report.markdown.read_text()
