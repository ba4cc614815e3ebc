"""Real signals to a real ``seatctl run --record`` process (docs/design.md 8, issue 4).

SIGTERM and SIGINT: 0 A and the amplifier disabled within a tick of the signal (as the
sim amplifier itself logged it, ``SEATCTL_SIM_APPLIED_LOG``, not as the daemon believes),
exit 0, the recording closed (``complete``) and readable. kill -9: no safe stop can run,
but the recording is readable and lacks at most the last second.
"""

from __future__ import annotations

import itertools
import signal
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from seatctl_children import AmplifierEvent, Daemon, child_env, json_payload, read_applied_log

from drivers.sim import APPLIED_LOG_ENV
from seatctl.commands.report import write_report
from seatctl.io.recording import read_recording
from seatctl.runtime.loop import RECORD_CHANNELS

RUN_FOR_S = 2.0
#: Signal to the amplifier's safe state: the loop sees the stop at its next tick (1 ms);
#: far inside this unless the daemon was off the CPU, which its amplifier's log shows.
SAFE_STOP_S = 0.1
#: Signal to exit: a hang guard only. Closing the recording, the metrics and the
#: interpreter's exit are not what a loaded host runs on time.
EXIT_GUARD_S = 15.0


@pytest.fixture
def daemons() -> Iterator[list[Daemon]]:
    started: list[Daemon] = []
    yield started
    for daemon in started:
        daemon.kill()


def _longest_gap_s(events: list[AmplifierEvent], since: float, until: float) -> float:
    """The longest silence of the sim amplifier's log around ``since``..``until`` [s].

    abcc changes the current every tick and every change is logged, so the log has a line
    every period while the daemon runs; a gap is a daemon off the CPU (or a current held
    still, which only makes the bound below looser).
    """
    times = [e.t_s for e in events if e.t_s <= until]
    first = max((i for i, t in enumerate(times) if t <= since), default=0)
    return max((b - a for a, b in itertools.pairwise(times[first:])), default=0.0)


def _recorder_pid(daemon_pid: int) -> int | None:
    """The daemon's recorder process (a child running the recorder writer), from /proc."""
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            ppid = int(stat.read_text().rsplit(")", 1)[1].split()[1])
            cmdline = (stat.parent / "cmdline").read_bytes()
        except (OSError, IndexError, ValueError):
            continue  # gone meanwhile
        if ppid == daemon_pid and b"recorder_writer" in cmdline:
            return int(stat.parent.name)
    return None


def _wait_exited(pid: int, timeout_s: float) -> None:
    """Until ``pid`` has exited (gone, or a zombie nobody reaped yet)."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except (OSError, IndexError):
            return
        if state in ("Z", "X"):
            return
        assert time.monotonic() < deadline, f"the recorder process {pid} did not finish"
        time.sleep(0.01)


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
    daemon.proc.send_signal(sig)
    # Stamped after the signal went out: a test descheduled in between cannot lengthen
    # the latencies measured from here.
    sent = time.monotonic()
    code, out, err = daemon.finish(timeout_s=30.0)
    exit_s = time.monotonic() - sent
    assert code == 0, err
    assert exit_s < EXIT_GUARD_S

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
    # The stop's latency as the amplifier saw it: 0 A and disabled at the next tick. The
    # deadline moves only by a pause the amplifier's own log shows around the signal.
    safe_t = next(e.t_s for e in after if e.kind == "safe")
    safe_s = safe_t - sent
    pause_s = _longest_gap_s(events, sent, safe_t)
    print(
        f"\n{sig.name}: safe state {safe_s * 1e3:.1f} ms after the signal (longest gap in "
        f"the amplifier's log {pause_s * 1e3:.1f} ms), exit {code} after {exit_s:.3f} s"
    )
    assert safe_s < SAFE_STOP_S + pause_s

    recording = read_recording(record)
    assert recording.complete
    assert tuple(recording.channels) == RECORD_CHANNELS
    assert len(recording) == payload["ticks"]
    assert recording.attrs["rows_written"] == payload["ticks"]
    assert recording.attrs["controller"] == "abcc"
    # It ran about RUN_FOR_S: at least a second of slots, recorded as rows or, where a
    # loaded machine made the scheduler skip them, counted in the `missed` channel.
    assert len(recording) + recording.channels["missed"].sum() > 1000
    assert np.all(np.diff(recording.tick) == 1)


@pytest.mark.usefixtures("warm_caches")
def test_kill_9_leaves_a_readable_recording_missing_at_most_a_second(
    tmp_path: Path, daemons: list[Daemon]
) -> None:
    daemon, record, applied = _start(tmp_path, daemons)
    time.sleep(3.0)
    writer = _recorder_pid(daemon.proc.pid)
    assert writer is not None, "the daemon has no recorder process"
    daemon.proc.send_signal(signal.SIGKILL)
    code, _, _ = daemon.finish(timeout_s=30.0)
    assert code == -signal.SIGKILL
    # The recorder process outlives the daemon: it sees the pipe close, writes the blocks
    # handed off and closes the file. Read before it is done, the file lacks what it was
    # still writing, and the more so the more loaded the host.
    _wait_exited(writer, timeout_s=60.0)

    recording = read_recording(record)
    assert not recording.complete
    assert len(recording) > 0
    # What the kill lost: the loop's run, from its first tick to its last (the amplifier
    # logs every change of state on CLOCK_MONOTONIC: the first write after the enable is
    # the first tick's, and abcc changes the current every tick), against what the file
    # holds: its rows and the slots the scheduler skipped (the `missed` channel). Blocks
    # dropped while a starved writer was behind count as lost too (the gaps in `tick` are
    # printed). Measured from the daemon's own last tick, not from the test's signal, a
    # test descheduled around the kill changes nothing here.
    events = read_applied_log(applied)
    enabled = next(i for i, e in enumerate(events) if e.kind == "enable")
    ticks = [e.t_s for e in events[enabled + 1 :] if e.kind == "write"]
    assert ticks, "the amplifier logged no tick"
    loop_s = ticks[-1] - ticks[0] + recording.period_s
    covered_s = (len(recording) + recording.channels["missed"].sum()) * recording.period_s
    lost_s = loop_s - covered_s
    holes = int(recording.tick[-1] + 1 - len(recording))
    print(
        f"\nkill -9 after {loop_s:.3f} s of loop: {len(recording)} rows ({holes} in dropped "
        f"blocks), recording covers {covered_s:.3f} s, lost {lost_s:.3f} s"
    )
    assert lost_s < 1.0
    assert covered_s > 0.5

    # What was saved is reportable, and the report says the file was never closed.
    report = write_report(record, tmp_path / "report")
    assert report.complete is False
    assert report.rows == len(recording)
    assert "not closed" in report.markdown.read_text()
