"""Issue 12, items 6-10 (recording): the attacks replayed against the real commands.

Each test runs the installed ``seatctl`` as a child process on real files: a daemon
recording cut short or altered on disk (items 7, 8), the bad inputs of item 9, a real
full filesystem under a running daemon (item 6).
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from datetime import datetime
from pathlib import Path
from typing import Any

import h5py
import pytest
from tmpfs_mount import mounted_tmpfs

#: A damaged file must be refused within this (before the fix: > 10 minutes).
REFUSE_WITHIN_S = 60.0


def _seatctl() -> list[str]:
    script = Path(sys.executable).with_name("seatctl")
    return [str(script)] if script.is_file() else [sys.executable, "-m", "seatctl.cli"]


def _env() -> dict[str, str]:
    drop = ("NOTIFY_SOCKET", "WATCHDOG_USEC", "WATCHDOG_PID")
    return {k: v for k, v in os.environ.items() if k not in drop}


def _seatctl_run(
    *args: str, timeout_s: float = REFUSE_WITHIN_S
) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [*_seatctl(), *args], capture_output=True, text=True, env=_env(), timeout=timeout_s
    )


@pytest.fixture(scope="module")
def daemon_recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A real 3 s daemon recording (virtual clock, sim backend)."""
    path = tmp_path_factory.mktemp("rec") / "run.h5"
    done = _seatctl_run(
        "run", "--backend", "sim", "--clock", "virtual", "--duration", "3",
        "--record", str(path), "--json",
        timeout_s=600.0,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    return path


def _copy(source: Path, target: Path, size: int | None = None) -> Path:
    data = source.read_bytes()
    target.write_bytes(data if size is None else data[:size])
    return target


def _refused(done: subprocess.CompletedProcess[str], path: Path | str, *words: str) -> None:
    assert done.returncode == 2, (done.returncode, done.stdout, done.stderr)
    assert str(path) in done.stderr
    assert "Traceback" not in done.stderr
    for word in words:
        assert word in done.stderr, done.stderr


# -- item 7: a truncated recording ----------------------------------------------------


@pytest.mark.parametrize("command", ["metrics", "report"])
@pytest.mark.parametrize("cut", ["half", "1000-bytes"])
def test_truncated_recording_is_refused_within_seconds(
    daemon_recording: Path, tmp_path: Path, command: str, cut: str
) -> None:
    size = daemon_recording.stat().st_size
    path = _copy(daemon_recording, tmp_path / "cut.h5", size // 2 if cut == "half" else 1000)
    args = [command, str(path)] + (["--out", str(tmp_path / "out")] if command == "report" else [])
    started = time.monotonic()
    done = _seatctl_run(*args)
    elapsed = time.monotonic() - started
    print(f"\n{command} on a {cut} recording: exit {done.returncode} after {elapsed:.2f} s")
    _refused(done, path, "truncated")


def _wait_until_open(child: subprocess.Popen[str], path: Path, timeout_s: float) -> bool:
    fd_dir = Path(f"/proc/{child.pid}/fd")
    deadline = time.monotonic() + timeout_s
    while child.poll() is None and time.monotonic() < deadline:
        with contextlib.suppress(OSError):
            if any(os.readlink(fd) == str(path) for fd in fd_dir.iterdir()):
                return True
        time.sleep(0.005)
    return False


def test_ctrl_c_while_reading_a_damaged_recording_is_served(
    daemon_recording: Path, tmp_path: Path
) -> None:
    path = _copy(daemon_recording, tmp_path / "cut.h5", daemon_recording.stat().st_size // 2)
    child = subprocess.Popen(
        [*_seatctl(), "metrics", str(path)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=_env(),
    )
    try:
        # SIGINT a second after the child opened the file (deep in reading it, before the
        # fix), unless it is done by then.
        opened = _wait_until_open(child, path, timeout_s=120.0)
        time.sleep(1.0)
        sent = time.monotonic()
        child.send_signal(signal.SIGINT)
        _, err = child.communicate(timeout=REFUSE_WITHIN_S)
        print(
            f"\nfile open: {opened}; exit {child.returncode} "
            f"{time.monotonic() - sent:.2f} s after SIGINT"
        )
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
    # Either it had already refused the file (2) or the interrupt ended it (130).
    assert child.returncode in (2, 130), err
    assert "Traceback" not in err


# -- item 8: corrupted data -----------------------------------------------------------


def _flip_inside_data(path: Path, nbytes: int = 5000) -> None:
    with h5py.File(path, "r") as f:
        dataset = f["data"]
        info = dataset.id.get_chunk_info(dataset.id.get_num_chunks() // 2)
    start = info.byte_offset + (info.size - nbytes) // 2
    with path.open("r+b") as handle:
        handle.seek(start)
        block = handle.read(nbytes)
        handle.seek(start)
        handle.write(bytes(b ^ 0xFF for b in block))


@pytest.mark.parametrize("command", ["metrics", "report"])
def test_flipped_bytes_inside_the_data_are_reported_not_read(
    daemon_recording: Path, tmp_path: Path, command: str
) -> None:
    path = _copy(daemon_recording, tmp_path / "flipped.h5")
    _flip_inside_data(path)
    args = [command, str(path), "--json"]
    if command == "report":
        args += ["--out", str(tmp_path / "out")]
    done = _seatctl_run(*args)
    _refused(done, path, "corrupt")
    assert "rms_rd" not in done.stdout


# -- item 9: report on ill-formed recordings and unwritable --out -----------------------


@pytest.mark.parametrize(
    ("attribute", "value", "words"),
    [
        ("period_s", "0.001", ("period_s", "not a number")),
        ("config_json", "{broken", ("config_json", "not valid JSON")),
    ],
    ids=["string-period_s", "bad-config_json"],
)
def test_report_on_ill_formed_attributes_exits_2_naming_them(
    daemon_recording: Path, tmp_path: Path, attribute: str, value: str, words: tuple[str, ...]
) -> None:
    path = _copy(daemon_recording, tmp_path / "bad.h5")
    with h5py.File(path, "r+") as f:
        f.attrs[attribute] = value
    done = _seatctl_run("report", str(path), "--out", str(tmp_path / "out"))
    _refused(done, path, *words)


@pytest.mark.parametrize("out", ["/proc/seatctl-report", "/proc/self/status/report"])
def test_report_out_where_nothing_can_be_written_exits_2(daemon_recording: Path, out: str) -> None:
    done = _seatctl_run("report", str(daemon_recording), "--out", out)
    assert done.returncode == 2, done.stderr
    assert out in done.stderr and "--out" in done.stderr
    assert "Traceback" not in done.stderr


# -- item 6: a full disk while recording -------------------------------------------------


def _events(stderr: str) -> list[dict[str, Any]]:
    out = []
    for line in stderr.splitlines():
        with contextlib.suppress(ValueError):
            event = json.loads(line)
            if isinstance(event, dict):
                out.append(event)
    return out


def _amplifier_log(path: Path) -> list[list[str]]:
    return [line.split() for line in path.read_text().splitlines()] if path.exists() else []


def test_full_disk_while_recording_is_loud_and_never_costs_the_stop(tmp_path: Path) -> None:
    applied = tmp_path / "amplifier.log"
    with mounted_tmpfs(tmp_path / "tiny", "size=400k") as tiny:
        record = tiny / "run.h5"
        env = {**_env(), "SEATCTL_SIM_APPLIED_LOG": str(applied)}
        done = subprocess.run(
            [*_seatctl(), "run", "--backend", "sim", "--duration", "4", "--record", str(record),
             "--json"],
            capture_output=True, text=True, env=env, timeout=300,
        )  # fmt: skip
        print(f"\nexit {done.returncode}; stderr tail:\n{done.stderr[-1500:]}")
        # No segfault, no traceback: the distinct exit status of a failed recording ...
        assert done.returncode == 1, done.stderr
        assert "Traceback" not in done.stderr
        # ... with the whole summary, the seat stopped safely.
        summary = json.loads(done.stdout)
        assert summary["stopped_by"] == "duration"
        assert summary["ticks"] == 4000
        assert summary["final_current_a"] == 0.0
        assert summary["amplifier_enabled_at_exit"] is False
        assert summary["recording_failed"] is True
        assert "No space left on device" in summary["record_error"]
        rows = summary["record_rows_written"]
        assert 0 < rows < 4000
        # Logged at once, while the loop still ran, with what is on disk.
        events = _events(done.stderr)
        failed = [e for e in events if e.get("event", "").startswith("recording failed;")]
        assert len(failed) == 1 and failed[0]["rows_on_disk"] == rows
        closed = next(e for e in events if e.get("event") == "recording failed")
        assert closed["rows_lost"] == 4000 - rows
        lag_s = (
            datetime.fromisoformat(closed["timestamp"])
            - datetime.fromisoformat(failed[0]["timestamp"])
        ).total_seconds()
        assert lag_s > 0.5, "the failure was only reported at the end"
        # The sim amplifier itself saw the safe stop.
        last = _amplifier_log(applied)[-1]
        assert last[1] == "safe" and last[3] == "0"
        # What reached the disk reads back: a clean prefix of the run.
        read = _seatctl_run("report", str(record), "--out", str(tmp_path / "report"), "--json")
        assert read.returncode == 0, read.stderr
        report = json.loads(read.stdout)
        # At least the rows flushed before the failure (a failed flush may land partly).
        assert report["rows"] >= rows and report["complete"] is False


# -- item 9: --record where nothing can be recorded --------------------------------------


def _refused_before_energising(tmp_path: Path, record: str, *words: str) -> None:
    applied = tmp_path / "amplifier.log"
    env = {**_env(), "SEATCTL_SIM_APPLIED_LOG": str(applied)}
    done = subprocess.run(
        [*_seatctl(), "run", "--backend", "sim", "--duration", "1", "--record", record],
        capture_output=True, text=True, env=env, timeout=300,
    )  # fmt: skip
    assert done.returncode == 2, (done.returncode, done.stderr)
    assert record in done.stderr and "--record" in done.stderr
    assert "Traceback" not in done.stderr
    for word in words:
        assert word in done.stderr, done.stderr
    assert not any(line[1] == "enable" for line in _amplifier_log(applied))


@pytest.mark.parametrize(
    ("target", "words"),
    [
        ("/dev/null", ("device",)),
        ("/proc/seatctl-run.h5", ("pseudo-filesystem", "proc")),
        ("/proc/self/status", ("pseudo-filesystem",)),
        ("/sys/kernel/seatctl-run.h5", ("pseudo-filesystem", "sysfs")),
        ("DIRECTORY", ("directory",)),
        ("MISSING/run.h5", ("does not exist",)),
    ],
    ids=["dev-null", "proc", "proc-file", "sys", "directory", "missing-folder"],
)
def test_record_where_nothing_can_be_recorded_exits_2_before_energising(
    tmp_path: Path, target: str, words: tuple[str, ...]
) -> None:
    if target == "DIRECTORY":
        target = str(tmp_path)
    elif target.startswith("MISSING"):
        target = str(tmp_path / "missing" / "run.h5")
    _refused_before_energising(tmp_path, target, *words)


def test_record_into_a_read_only_filesystem_exits_2_before_energising(tmp_path: Path) -> None:
    with mounted_tmpfs(tmp_path / "ro", "ro,size=100k") as folder:
        _refused_before_energising(tmp_path, str(folder / "run.h5"), "Read-only file system")
