"""Open an HDF5 file for reading without HDF5's unbounded waits on a damaged file.

A recording whose writer was killed is still marked "open for writing" and opens only in
SWMR read mode. In that mode HDF5 does not check the file's length against its
superblock, and every metadata block that fails its checksum is read again up to 100
times with a doubling sleep in between, inside one C call that Python's signal handlers
cannot interrupt: a truncated file kept ``seatctl report`` asleep for over ten minutes,
deaf to Ctrl-C. So before HDF5 sees the file, :func:`open_for_reading` reads the
superblock itself and refuses a file shorter than the end-of-file address recorded
there, opens a file that is not marked open for writing without SWMR (HDF5's own checks
then apply), and in SWMR mode lowers the metadata read attempts to one, so a damaged
block fails at once instead of being retried.
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py

from seatctl.errors import InputFileError

__all__ = ["Superblock", "is_checksum_error", "open_for_reading", "read_superblock"]

#: The 8-byte format signature, at 0 or at 512, 1024, 2048 ... (after a user block).
SIGNATURE = b"\x89HDF\r\n\x1a\n"
#: Superblock v2/v3 consistency flags: opened for writing, opened for SWMR writing.
_FLAG_WRITE = 0x01
_FLAG_SWMR_WRITE = 0x04
_UNDEFINED_ADDRESS = 0xFFFFFFFFFFFFFFFF


@dataclass(frozen=True, slots=True)
class Superblock:
    """What :func:`read_superblock` found.

    Attributes
    ----------
    offset
        Byte offset of the signature (the user block's size).
    version
        Superblock version (0 to 3 understood; others give ``eof_address`` None).
    eof_address
        Absolute end-of-file address the writer last recorded [bytes], or None.
    open_for_write
        True when the file is marked as still open by a writer (a killed writer).
    """

    offset: int
    version: int
    eof_address: int | None
    open_for_write: bool


def read_superblock(path: Path) -> Superblock:
    """Find and decode the superblock of an HDF5 file (HDF5 file format spec, part II.A).

    Parameters
    ----------
    path
        The file.

    Returns
    -------
    Superblock

    Raises
    ------
    InputFileError
        When the file cannot be read or carries no HDF5 signature.
    """
    try:
        with path.open("rb") as handle:
            size = handle.seek(0, 2)
            offset = 0
            while offset + len(SIGNATURE) <= size:
                handle.seek(offset)
                head = handle.read(96)
                if head.startswith(SIGNATURE):
                    return _decode(offset, head)
                offset = 512 if offset == 0 else offset * 2
    except OSError as exc:
        raise InputFileError(str(path), f"cannot read: {exc.strerror or exc}") from exc
    raise InputFileError(str(path), "not a readable HDF5 file (no HDF5 signature)")


def _decode(offset: int, head: bytes) -> Superblock:
    version = head[8] if len(head) > 8 else -1
    eof: int | None = None
    open_for_write = False
    try:
        if version in (0, 1):
            size_of_offsets = head[13]
            # v1 adds the indexed-storage K and two reserved bytes before the addresses.
            start = 24 if version == 0 else 28
            eof = _address(head, start + 2 * size_of_offsets, size_of_offsets)
        elif version in (2, 3):
            size_of_offsets = head[9]
            flags = head[11]
            open_for_write = bool(flags & (_FLAG_WRITE | _FLAG_SWMR_WRITE))
            eof = _address(head, 12 + 2 * size_of_offsets, size_of_offsets)
            base = _address(head, 12, size_of_offsets)
            if eof is not None and base is not None:
                eof += base
    except IndexError:
        eof = None
    return Superblock(offset, version, eof, open_for_write)


def _address(head: bytes, start: int, size: int) -> int | None:
    if size not in (2, 4, 8) or start + size > len(head):
        return None
    value = int.from_bytes(head[start : start + size], "little")
    return None if value == _UNDEFINED_ADDRESS else value


def _hdf5_library() -> Any:
    # h5py does not expose H5Pset_metadata_read_attempts; call it in the very libhdf5
    # h5py has loaded (found in this process's memory map), never in another copy.
    try:
        with open("/proc/self/maps", encoding="utf-8") as maps:
            paths = {line.split()[-1] for line in maps if "/libhdf5" in line}
    except OSError:
        return None
    for candidate in sorted(paths):
        if "_hl" in Path(candidate).name:
            continue
        try:
            lib = ctypes.CDLL(candidate)
            setter = lib.H5Pset_metadata_read_attempts
        except (OSError, AttributeError):
            continue
        setter.argtypes = [ctypes.c_int64, ctypes.c_uint]
        setter.restype = ctypes.c_int
        return setter
    return None


def open_for_reading(path: Path) -> h5py.File:
    """Open an HDF5 file read-only, failing fast on a truncated or damaged file.

    Parameters
    ----------
    path
        The file.

    Returns
    -------
    h5py.File
        Open for reading (in SWMR mode when a writer's mark is still on the file).

    Raises
    ------
    InputFileError
        Not HDF5, shorter than its superblock says (truncated), or unreadable.
    """
    superblock = read_superblock(path)
    size = path.stat().st_size
    if superblock.eof_address is not None and size < superblock.eof_address:
        raise InputFileError(
            str(path),
            f"truncated: the file has {size} bytes, its HDF5 superblock says "
            f"{superblock.eof_address} (a partial copy or download?)",
        )
    try:
        if not superblock.open_for_write:
            return h5py.File(path, "r")
        fapl = h5py.h5p.create(h5py.h5p.FILE_ACCESS)
        fapl.set_libver_bounds(h5py.h5f.LIBVER_LATEST, h5py.h5f.LIBVER_LATEST)
        fapl.set_fclose_degree(h5py.h5f.CLOSE_STRONG)
        setter = _hdf5_library()
        if setter is not None:
            setter(fapl.id, 1)
        fid = h5py.h5f.open(
            str(path).encode(), h5py.h5f.ACC_RDONLY | h5py.h5f.ACC_SWMR_READ, fapl=fapl
        )
        return h5py.File(fid)
    except OSError as exc:
        raise InputFileError(str(path), f"not a readable HDF5 file ({_reason(exc)})") from exc


def _reason(exc: BaseException) -> str:
    # HDF5's messages run to several lines with timestamps; the first line says enough.
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__


def is_checksum_error(exc: BaseException) -> bool:
    """True when an HDF5 error says a block failed its checksum (corruption)."""
    text = str(exc).lower()
    return "checksum" in text or "fletcher32" in text
