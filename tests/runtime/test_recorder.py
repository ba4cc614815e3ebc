"""HDF5 recorder: real files, a writer that falls behind, and a real kill -9."""

from __future__ import annotations

import json
import mmap
import os
import signal
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pytest
from tmpfs_mount import mounted_tmpfs

from seatctl import __version__
from seatctl.config import load_config
from seatctl.errors import InputFileError
from seatctl.io.recording import read_recording
from seatctl.runtime.recorder import Recorder, config_attrs

CHANNELS = ("t", "acc_seat", "i_cmd")


def _rows(n: int) -> np.ndarray:
    k = np.arange(n, dtype=np.float64)
    return np.column_stack([k * 1e-3, np.sin(k), k % 7])


def test_normal_close_keeps_every_row_and_marks_complete(tmp_path: Path) -> None:
    path = tmp_path / "run.h5"
    expected = _rows(1234)  # not a multiple of the block: the partial block must land
    config = load_config()
    row = np.zeros(len(CHANNELS))
    # Appending as fast as the test can is faster than real time: wait for the writer.
    rec = Recorder(
        path,
        CHANNELS,
        config_attrs(config),
        flush_interval_s=0.5,
        block_ticks=100,
        drop_when_behind=False,
    )
    for values in expected:
        row[:] = values
        rec.append(row)
    stats = rec.close()
    assert stats.ticks == stats.rows_written == 1234 and stats.dropped_blocks == 0
    assert rec.close() == stats  # idempotent

    recording = read_recording(path)
    assert recording.complete
    assert len(recording) == 1234
    assert recording.period_s == config.runtime.period_s
    np.testing.assert_array_equal(recording.tick, np.arange(1234))
    for i, name in enumerate(CHANNELS):
        np.testing.assert_array_equal(recording.channels[name], expected[:, i])
    assert recording.attrs["seatctl_version"] == __version__
    assert recording.attrs["ticks"] == 1234
    assert recording.attrs["channels"] == list(CHANNELS)
    assert recording.attrs["plant.mass_kg"] == config.plant.mass_kg
    assert recording.attrs["runtime.lock_memory"] in (0, 1)  # booleans as integers
    assert recording.config["controller"]["name"] == config.controller.name
    np.testing.assert_allclose(recording.time_s[:3], [0.0, 1e-3, 2e-3])


def test_file_is_plain_hdf5_for_other_readers(tmp_path: Path) -> None:
    path = tmp_path / "run.h5"
    attrs = {"period_s": 0.001, "note": {"a": 1}, "flag": True}
    with Recorder(path, CHANNELS, attrs, drop_when_behind=False) as rec:
        for values in _rows(10):
            rec.append(values)
    # What MATLAB's h5read('/data') and pandas.DataFrame(f['data'][()]) see: one
    # compound table with a named field per channel. A closed file opens without SWMR.
    with h5py.File(path, "r") as f:
        table = f["data"][()]
        assert table.dtype.names == ("tick", *CHANNELS)
        assert table["acc_seat"].dtype == np.float64
        assert f.attrs["complete"] == 1
        assert json.loads(f.attrs["note"]) == {"a": 1}
        assert f.attrs["flag"] == 1
        assert f.attrs["period_s"] == 0.001


def test_append_copies_the_row(tmp_path: Path) -> None:
    row = np.zeros(len(CHANNELS))
    with Recorder(
        tmp_path / "r.h5", CHANNELS, {"period_s": 0.001}, block_ticks=4, drop_when_behind=False
    ) as rec:
        for k in range(10):
            row[:] = k  # the loop reuses one preallocated row
            rec.append(row)
    got = read_recording(tmp_path / "r.h5").channels["t"]
    np.testing.assert_array_equal(got, np.arange(10.0))


def test_block_size_defaults_to_half_the_flush_interval(tmp_path: Path) -> None:
    with Recorder(tmp_path / "r.h5", CHANNELS, {}, 0.5, period_s=0.001) as rec:
        assert rec.block_ticks == 250
    assert read_recording(tmp_path / "r.h5").period_s == 0.001


def test_a_writer_that_falls_behind_costs_blocks_not_loop_time(tmp_path: Path) -> None:
    rec = Recorder(
        tmp_path / "slow.h5",
        CHANNELS,
        {"period_s": 0.001},
        block_ticks=10,
        buffers=2,
        write_delay_s=0.2,
    )
    rec.wait_ready()
    row = np.ones(len(CHANNELS))
    start = time.perf_counter()
    for _ in range(205):  # 20.5 blocks into a pool of 2 while each write takes 0.2 s
        rec.append(row)
    appending_s = time.perf_counter() - start
    stats = rec.close()
    assert stats.dropped_blocks > 0
    assert stats.rows_written + 10 * stats.dropped_blocks == 205
    # Appending never waited for the writer (which needs >= 0.2 s per block).
    assert appending_s < 0.2 * stats.dropped_blocks
    recording = read_recording(tmp_path / "slow.h5")
    assert recording.attrs["dropped_blocks"] == stats.dropped_blocks
    assert np.all(np.diff(recording.tick) >= 1)  # holes show in the tick column
    assert recording.tick[-1] == 204  # close() waited to write the partial block


def test_bad_channel_names_and_intervals_are_refused(tmp_path: Path) -> None:
    for names in (["acc seat"], ["tick"], ["a", "a"], []):
        with pytest.raises(ValueError):
            Recorder(tmp_path / "x.h5", names, {})
    with pytest.raises(ValueError):
        Recorder(tmp_path / "x.h5", ["a"], {}, flush_interval_s=2.0)


def test_reading_something_else_is_an_input_file_error(tmp_path: Path) -> None:
    with pytest.raises(InputFileError):
        read_recording(tmp_path / "missing.h5")
    junk = tmp_path / "junk.h5"
    junk.write_text("not hdf5")
    with pytest.raises(InputFileError):
        read_recording(junk)
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as f:
        f["x"] = np.arange(3)
    with pytest.raises(InputFileError, match="not a seatctl recording"):
        read_recording(other)


# The child appends at ~1 kHz and publishes (appended rows, monotonic time of the last
# append) in a small shared file, so the parent knows exactly what was appended when
# it delivered SIGKILL, whatever the VM's scheduling did.
_CHILD = r"""
import mmap, struct, sys, time
import numpy as np
from seatctl.runtime.recorder import Recorder
path, progress = sys.argv[1], sys.argv[2]
fd = open(progress, "r+b")
shared = mmap.mmap(fd.fileno(), 16)
rec = Recorder(path, ["t_mono", "k"], {"period_s": 0.001}, flush_interval_s=0.5)
row = np.zeros(2)
print("started", flush=True)
next_t = time.monotonic()
k = 0
while True:
    now = time.monotonic()
    row[0] = now
    row[1] = k
    rec.append(row)
    k += 1
    shared[:16] = struct.pack("<qd", k, now)
    next_t += 0.001
    delay = next_t - time.monotonic()
    if delay > 0:
        time.sleep(delay)
    elif delay < -0.002:
        next_t = time.monotonic()  # after a stall, no catch-up burst: <= 1 row per ms
"""


def test_kill_9_leaves_a_readable_file_missing_at_most_the_last_second(tmp_path: Path) -> None:
    path = tmp_path / "killed.h5"
    progress = tmp_path / "progress.bin"
    progress.write_bytes(b"\0" * 16)
    child = subprocess.Popen(
        [sys.executable, "-c", _CHILD, str(path), str(progress)],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert child.stdout is not None
        assert child.stdout.readline().strip() == "started"
        started = time.monotonic()
        time.sleep(2.5)
        child.send_signal(signal.SIGKILL)
        child.wait(timeout=10)
        elapsed = time.monotonic() - started
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
    assert child.returncode == -signal.SIGKILL
    with open(progress, "r+b") as fd, mmap.mmap(fd.fileno(), 16) as shared:
        appended, last_append_t = struct.unpack("<qd", shared[:16])
    assert appended > 0

    recording = read_recording(path)
    assert not recording.complete
    rows = len(recording)
    k = recording.channels["k"]
    np.testing.assert_array_equal(k, np.arange(rows))  # a clean prefix, no garbage
    # Loss measured in the child's own time: every row appended more than 1 s before
    # its last append is on disk ...
    assert rows > 0
    assert recording.channels["t_mono"][-1] >= last_append_t - 1.0
    # ... and, in rows, at most one second's worth at 1 kHz (the child never exceeds
    # one row per millisecond) is missing.
    assert rows >= appended - 1001
    assert elapsed >= 2.5
    # The killed file still opens with h5py (in SWMR read mode).
    with h5py.File(path, "r", swmr=True) as f:
        # The recorder process may still be writing what was handed off before the kill.
        assert f["data"].shape[0] >= rows


def test_virtual_pacing_waits_for_the_writer_instead_of_dropping(tmp_path: Path) -> None:
    rec = Recorder(
        tmp_path / "v.h5",
        ["a"],
        {"period_s": 0.001},
        block_ticks=10,
        buffers=2,
        drop_when_behind=False,
        write_delay_s=0.01,
    )
    for k in range(100):
        rec.append(np.array([float(k)]))
    stats = rec.close()
    assert stats.dropped_blocks == 0 and stats.rows_written == 100
    np.testing.assert_array_equal(read_recording(tmp_path / "v.h5").channels["a"], np.arange(100))


def test_stats_before_close_count_appends(tmp_path: Path) -> None:
    rec = Recorder(tmp_path / "r.h5", ["a"], {}, block_ticks=1000)
    rec.append(np.zeros(1))
    stats: Any = rec.stats()
    assert stats.ticks == 1 and stats.rows_written == 0
    rec.close()
    assert os.path.getsize(tmp_path / "r.h5") > 0


def test_a_full_disk_is_reported_in_the_stats_not_raised(tmp_path: Path) -> None:
    with mounted_tmpfs(tmp_path / "tiny", "size=200k") as tiny:
        path = tiny / "full.h5"
        rec = Recorder(path, CHANNELS, {"period_s": 0.001}, drop_when_behind=False)
        row = np.zeros(len(CHANNELS))
        for k in range(20000):  # 640 kB of rows into 200 kB
            row[:] = (k * 1e-3, 0.5, 1.0)
            rec.append(row)
        stats = rec.close()  # must not raise
        assert stats.failed and "No space left on device" in stats.writer_error
        assert 0 < stats.rows_written < 20000
        assert stats.dropped_blocks > 0
        # What reached the disk is a clean prefix, at least the rows flushed before the
        # failure (the failed flush itself may have landed in part).
        recording = read_recording(path)
        assert len(recording) >= stats.rows_written
        np.testing.assert_array_equal(recording.tick, np.arange(len(recording)))


def test_a_dead_recorder_process_costs_the_recording_not_the_loop(tmp_path: Path) -> None:
    rec = Recorder(tmp_path / "r.h5", CHANNELS, {"period_s": 0.001}, block_ticks=10, buffers=2)
    rec.wait_ready()
    row = np.zeros(len(CHANNELS))
    for _ in range(100):
        rec.append(row)
    os.kill(rec._proc.pid, signal.SIGKILL)
    rec._proc.wait()
    start = time.perf_counter()
    for _ in range(1000):  # the ring fills; appending goes on, dropping blocks
        rec.append(row)
    appending_s = time.perf_counter() - start
    stats = rec.close()
    print(f"\n1000 appends after the writer died: {appending_s * 1e3:.2f} ms")
    assert stats.failed and "signal 9" in stats.writer_error
    assert stats.dropped_blocks > 0
    assert appending_s < 5.0  # never waited for the dead process


def test_the_loop_process_runs_no_recorder_thread(tmp_path: Path) -> None:
    before = threading.active_count()
    with Recorder(tmp_path / "r.h5", CHANNELS, {"period_s": 0.001}) as rec:
        rec.wait_ready()
        for _ in range(600):
            rec.append(np.zeros(len(CHANNELS)))
        # h5py runs in the recorder process: nothing here can take the loop's GIL.
        assert threading.active_count() == before
        assert rec._proc.pid != os.getpid()


@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason="needs two CPUs")
def test_the_recorder_process_keeps_off_the_loops_cpu(tmp_path: Path) -> None:
    loop_cpu = min(os.sched_getaffinity(0))
    with Recorder(tmp_path / "r.h5", CHANNELS, {"period_s": 0.001}, avoid_cpu=loop_cpu) as rec:
        rec.wait_ready()
        allowed = os.sched_getaffinity(rec._proc.pid)
    assert loop_cpu not in allowed and allowed
