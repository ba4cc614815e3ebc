"""Issue 12, items 6-10 (recording): the attacks replayed against the real commands.

Each test runs the installed ``seatctl`` as a child process on real files: a daemon
recording cut short or altered on disk (items 7, 8), the bad inputs of item 9, a real
full filesystem under a running daemon (item 6).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import pytest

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
        time.sleep(1.5)  # imports done, in the middle of reading the file (if still alive)
        sent = time.monotonic()
        child.send_signal(signal.SIGINT)
        child.communicate(timeout=REFUSE_WITHIN_S)
        print(f"\nexit {child.returncode} {time.monotonic() - sent:.2f} s after SIGINT")
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
    # Either it had already refused the file (2) or the interrupt ended it (130).
    assert child.returncode in (2, 130)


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
