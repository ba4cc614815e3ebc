"""The layout of a daemon recording file (HDF5), shared by its writer and its reader.

File layout (chosen so MATLAB's ``h5read`` and pandas need no glue):

- ``/data``: one resizable, chunked, 1-D dataset of a **compound** type, one row per
  tick: field ``tick`` (int64, the append count, so gaps from dropped blocks show) and
  one float64 field per channel, in the order given; every chunk carries a Fletcher-32
  checksum, so damage is found on reading. MATLAB:
  ``d = h5read('run.h5', '/data'); plot(d.tick, d.acc_seat)`` (a struct of column
  vectors). Python: ``pandas.DataFrame(h5py.File('run.h5')['data'][()])`` gives one
  column per channel, or :func:`seatctl.io.recording.read_recording`.
- Root attributes: ``seatctl_version``, ``channels`` (names, in order), ``period_s``,
  ``block_ticks``, ``flush_interval_s``, ``created_utc``, the caller's ``attrs`` (for a
  config: ``config_json`` plus one flat attribute per dotted key, see
  :func:`seatctl.runtime.recorder.config_attrs`), and, written by
  :meth:`seatctl.runtime.recorder.Recorder.close`, ``ticks``,
  ``rows_written``, ``dropped_blocks``, ``complete`` (1), ``closed_utc``. Booleans are
  stored as 0/1 integers, which every HDF5 reader understands alike.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

__all__ = ["DATASET", "TICK_FIELD", "attr_value", "row_dtype"]

#: The recording's table, and its first field (the append count of each row).
DATASET = "data"
TICK_FIELD = "tick"


def row_dtype(channels: Sequence[str]) -> np.dtype[np.void]:
    """The compound type of one row: ``tick`` (int64), then one float64 per channel.

    Parameters
    ----------
    channels
        Channel names, in the order of the row.

    Returns
    -------
    numpy.dtype
        The row's compound type.
    """
    return np.dtype([(TICK_FIELD, "<i8")] + [(name, "<f8") for name in channels])


def attr_value(value: Any) -> Any:
    """A root attribute's value as every HDF5 reader stores it alike.

    Parameters
    ----------
    value
        A Python or numpy value.

    Returns
    -------
    Any
        Booleans as 0/1, ``None`` as ``"null"``, mappings and sequences as JSON text,
        anything else (numbers, text, numpy scalars) unchanged.
    """
    # HDF5 has no portable boolean (h5py writes an enum that MATLAB shows oddly), and
    # nested values have no attribute type at all: 0/1 integers and JSON text instead.
    if isinstance(value, bool | np.bool_):
        return int(value)
    if value is None:
        return "null"
    if isinstance(value, Mapping | list | tuple):
        return json.dumps(value, default=str)
    return value
