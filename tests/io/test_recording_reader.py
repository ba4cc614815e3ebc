"""Reading recordings back: truncated, corrupted and ill-formed files fail fast and say why.

Every damaged file here is a real recording (written by the recorder) cut or altered on
disk, the way a partial copy, a full disk or a bad sector leaves one.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from seatctl.errors import InputFileError
from seatctl.io.hdf5_open import read_superblock
from seatctl.io.recording import read_recording
from seatctl.runtime.recorder import Recorder

CHANNELS = ("t", "acc_seat", "fresh")
ROWS = 5000
#: Reading a damaged file must fail in well under this (it hung for > 10 min).
FAST_S = 10.0


def _write(path: Path, rows: int = ROWS) -> Path:
    with Recorder(
        path, CHANNELS, {"period_s": 0.001}, block_ticks=250, drop_when_behind=False
    ) as rec:
        row = np.zeros(len(CHANNELS))
        for k in range(rows):
            row[:] = (k * 1e-3, np.sin(k * 1e-2), 1.0)
            rec.append(row)
    return path


_KILLED = r"""
import os, sys, time
import numpy as np
from seatctl.runtime.recorder import Recorder
rec = Recorder(sys.argv[1], ["t", "acc_seat", "fresh"], {"period_s": 0.001}, block_ticks=250,
               drop_when_behind=False)
for k in range(5000):
    rec.append(np.array([k * 1e-3, 0.0, 1.0]))
time.sleep(1.5)  # the writer has flushed every handed-off block
# Both processes killed at once, as systemd's final SIGKILL to the service's cgroup.
os.kill(rec._proc.pid, 9)
os.kill(os.getpid(), 9)
"""


def _write_killed(path: Path) -> Path:
    # Daemon and recorder process killed by SIGKILL: the file keeps HDF5's "open for
    # writing" mark.
    subprocess.run([sys.executable, "-c", _KILLED, str(path)], check=False, timeout=120)
    deadline = time.monotonic() + 20.0
    while not path.exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    return path


def _truncated(source: Path, target: Path, size: int | None = None) -> Path:
    data = source.read_bytes()
    target.write_bytes(data[: len(data) // 2 if size is None else size])
    return target


def _flip_inside_data(path: Path, nbytes: int = 5000) -> None:
    with h5py.File(path, "r") as f:
        dataset = f["data"]
        info = dataset.id.get_chunk_info(dataset.id.get_num_chunks() // 2)
        offset, size = info.byte_offset, info.size
    assert size > nbytes
    with path.open("r+b") as handle:
        handle.seek(offset + (size - nbytes) // 2)
        chunk = bytearray(handle.read(nbytes))
        handle.seek(offset + (size - nbytes) // 2)
        handle.write(bytes(b ^ 0xFF for b in chunk))


def _read_fails(path: Path, *words: str) -> str:
    started = time.monotonic()
    with pytest.raises(InputFileError) as info:
        read_recording(path)
    elapsed = time.monotonic() - started
    assert elapsed < FAST_S, f"took {elapsed:.1f} s"
    message = str(info.value)
    assert str(path) in message
    for word in words:
        assert word in message
    return message


@pytest.mark.parametrize("size", [None, 1000, 100], ids=["half", "1000-bytes", "100-bytes"])
def test_a_truncated_closed_recording_is_refused_at_once(tmp_path: Path, size: int | None) -> None:
    whole = _write(tmp_path / "whole.h5")
    cut = _truncated(whole, tmp_path / "cut.h5", size)
    if size == 100:  # too short even for the superblock's addresses
        _read_fails(cut)
    else:
        _read_fails(cut, "truncated", str(cut.stat().st_size))


@pytest.mark.parametrize("size", [None, 1000], ids=["half", "1000-bytes"])
def test_a_truncated_killed_recording_is_refused_at_once(tmp_path: Path, size: int | None) -> None:
    killed = _write_killed(tmp_path / "killed.h5")
    assert read_superblock(killed).open_for_write
    assert len(read_recording(killed)) > 0  # the whole killed file reads
    cut = _truncated(killed, tmp_path / "cut.h5", size)
    _read_fails(cut, "truncated")


def test_flipped_bytes_in_the_data_are_reported_as_corrupt(tmp_path: Path) -> None:
    path = _write(tmp_path / "flipped.h5")
    assert read_recording(path).checksummed
    _flip_inside_data(path)
    _read_fails(path, "corrupt", "checksum")


def test_damaged_metadata_of_a_killed_file_fails_fast_not_after_retries(tmp_path: Path) -> None:
    # In SWMR mode HDF5 would retry each damaged metadata block 100 times with a
    # doubling sleep; zeroing the end of the file (where the chunk index and the last
    # object headers live) damages metadata without shortening the file.
    path = _write_killed(tmp_path / "killed.h5")
    size = path.stat().st_size
    with path.open("r+b") as handle:
        handle.seek(size // 2)
        handle.write(b"\0" * (size - size // 2))
    _read_fails(path)


def test_legacy_file_without_checksums_is_still_checked_for_damage(tmp_path: Path) -> None:
    # A recording from before the checksums: a damaged tick column betrays it.
    path = tmp_path / "legacy.h5"
    dtype = np.dtype([("tick", "<i8"), ("acc_seat", "<f8"), ("fresh", "<f8")])
    table = np.zeros(100, dtype=dtype)
    table["tick"] = np.arange(100)
    table["fresh"] = 1.0
    table["tick"][40] = -123456789
    with h5py.File(path, "w") as f:
        f.create_dataset("data", data=table, chunks=(50,), maxshape=(None,))
        f.attrs["period_s"] = 0.001
        f.attrs["seatctl_version"] = "0.1.0"
    message = _read_fails(path, "corrupt", "tick")
    assert "row 40" in message


@pytest.mark.parametrize(
    ("value", "words"),
    [
        ("0.001", ("period_s", "not a number")),
        (np.nan, ("period_s", "finite")),
        (-1.0, ("period_s", "> 0")),
    ],
    ids=["string", "nan", "negative"],
)
def test_a_period_that_is_not_a_positive_number_is_refused(
    tmp_path: Path, value: object, words: tuple[str, ...]
) -> None:
    path = _write(tmp_path / "r.h5", rows=10)
    with h5py.File(path, "r+") as f:
        f.attrs["period_s"] = value
    _read_fails(path, *words)


@pytest.mark.parametrize(
    ("value", "words"),
    [("{not json", ("config_json", "not valid JSON")), ("[1, 2]", ("config_json", "list"))],
    ids=["bad-json", "not-an-object"],
)
def test_bad_config_json_is_refused(tmp_path: Path, value: str, words: tuple[str, ...]) -> None:
    path = _write(tmp_path / "r.h5", rows=10)
    with h5py.File(path, "r+") as f:
        f.attrs["config_json"] = value
    _read_fails(path, *words)


def test_directories_and_devices_are_not_recordings(tmp_path: Path) -> None:
    _read_fails(tmp_path, "directory")
    if os.path.exists("/dev/null"):
        _read_fails(Path("/dev/null"), "not a regular file")
