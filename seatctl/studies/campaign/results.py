"""The campaign's results directory: a crash-safe journal of Parquet parts, resume, compaction.

Layout of ``--out DIR``::

    campaign.json          what the campaign is (name, columns, spec), written first
    parts/part-*.parquet   rows as they arrive, one file per flushed batch
    results.parquet        every row, compacted and in spec order when the campaign ends
    results.csv            the same rows as CSV, for spreadsheets
    summary.json           this invocation's figures (runs computed, rate, status)
    invocations.jsonl      one line per invocation, appended

Each part is written to a temporary name, fsync'd and renamed into place, so a part is
either complete or absent: a crash (kill -9, power) loses at most the rows buffered
since the last flush, never a row already in a part, and never leaves a half-written
file that a reader would trip on. Rows are keyed by their ``run_id`` (a hash of their
inputs), so ``--resume`` skips every id already present, whichever order they came in.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.csv as pacsv
import pyarrow.parquet as pq

from seatctl.config import flatten
from seatctl.errors import UsageError
from seatctl.studies.campaign.spec import (
    ROW_CONTROLLER,
    ROW_ERROR,
    ROW_ID,
    ROW_TRIPS,
    CampaignSpec,
)

MANIFEST = "campaign.json"
PARTS = "parts"
RESULTS = "results.parquet"
RESULTS_CSV = "results.csv"
SUMMARY = "summary.json"
INVOCATIONS = "invocations.jsonl"


def _arrow_type(value: Any) -> pa.DataType:
    if isinstance(value, bool):
        return pa.bool_()
    if isinstance(value, int):
        return pa.int64()
    if isinstance(value, float):
        return pa.float64()
    return pa.string()


def row_schema(spec: CampaignSpec) -> pa.Schema:
    """Columns of a campaign's rows: id, controller, inputs, trips, error, metrics.

    Input types follow the config schema (the base config's value of each key).
    """
    base = flatten(spec.config)
    fields = [pa.field(ROW_ID, pa.string(), nullable=False), pa.field(ROW_CONTROLLER, pa.string())]
    fields += [pa.field(k, _arrow_type(base.get(k))) for k in spec.input_keys]
    fields += [pa.field(ROW_TRIPS, pa.int64()), pa.field(ROW_ERROR, pa.string())]
    fields += [pa.field(m, pa.float64()) for m in spec.metrics]
    return pa.schema(fields)


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def jsonable(value: Any) -> Any:
    """``value`` with NaN/inf as ``None`` and numpy scalars as Python ones (strict JSON)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if hasattr(value, "item") and callable(value.item):
        return jsonable(value.item())
    return value


def write_atomic(path: Path, write: Any) -> None:
    """Write a file through ``write(file_object)`` to a temporary name, fsync, rename."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "wb") as f:
        write(f)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    _fsync_dir(path.parent)


def write_json(path: Path, payload: Mapping[str, Any]) -> None:
    """Atomically write ``payload`` as JSON (NaN and inf as null)."""
    text = json.dumps(jsonable(payload), indent=2) + "\n"
    write_atomic(path, lambda f: f.write(text.encode()))


def check_out_dir(out_dir: Path, resume: bool) -> None:
    """Refuse an ``--out`` that is a file, or that holds rows when not resuming.

    Called before an executor starts, so the mistake costs nothing.
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out}: exists and is not a directory")
    has_rows = (out / RESULTS).exists() or any((out / PARTS).glob("part-*.parquet"))
    if has_rows and not resume:
        raise UsageError(
            f"--out {out}: already holds campaign results; "
            "add --resume to continue it, or choose another --out"
        )


class ResultStore:
    """The journal of one campaign's rows in ``out_dir``.

    Parameters
    ----------
    out_dir
        Results directory (created).
    schema
        Row columns (:func:`row_schema`).
    manifest
        Description of the campaign, stored in ``campaign.json``.
    resume
        Continue a campaign already in ``out_dir``; without it, a directory that
        already holds rows is refused (nothing is overwritten by accident).
    batch_rows, flush_s
        A part is written when this many rows are buffered or this many seconds
        have passed since the last one, whichever comes first: what a crash can lose.

    Raises
    ------
    UsageError
        Rows already present without ``resume``, or rows of different columns.
    """

    def __init__(
        self,
        out_dir: Path,
        schema: pa.Schema,
        manifest: Mapping[str, Any],
        *,
        resume: bool = False,
        batch_rows: int = 64,
        flush_s: float = 2.0,
    ) -> None:
        self.out_dir = Path(out_dir)
        self.schema = schema
        self.batch_rows = max(1, batch_rows)
        self.flush_s = flush_s
        self.parts_dir = self.out_dir / PARTS
        self._buffer: list[dict[str, Any]] = []
        self._last_flush = time.monotonic()
        self._seq = 0
        self.rows_written = 0
        check_out_dir(self.out_dir, resume)
        has_rows = (self.out_dir / RESULTS).exists() or any(self._part_files())
        self.parts_dir.mkdir(parents=True, exist_ok=True)
        for stray in self.parts_dir.glob(".*.tmp"):
            stray.unlink()  # an interrupted write; its rows are recomputed
        old = self._read_manifest()
        if has_rows and old is not None and old.get("columns") != schema.names:
            raise UsageError(
                f"--out {self.out_dir}: holds rows with other columns "
                f"({', '.join(old.get('columns', []))}); the spec's axes, "
                "controllers' overrides or metrics changed: choose another --out"
            )
        write_json(self.out_dir / MANIFEST, {**manifest, "columns": schema.names})
        # Part names start with a per-invocation stamp, so parts of a resumed campaign
        # never collide with the ones already on disk.
        self._stamp = f"{time.time_ns():020d}-{os.getpid()}"

    def _read_manifest(self) -> dict[str, Any] | None:
        path = self.out_dir / MANIFEST
        if not path.exists():
            return None
        try:
            data = json.loads(path.read_text())
        except (OSError, ValueError):
            return None
        return data if isinstance(data, dict) else None

    def _part_files(self) -> list[Path]:
        if not self.parts_dir.is_dir():
            return []
        return sorted(self.parts_dir.glob("part-*.parquet"))

    def read_all(self) -> pa.Table:
        """Every row on disk (compacted file and parts), one per ``run_id``."""
        tables = []
        if (self.out_dir / RESULTS).exists():
            tables.append(pq.read_table(self.out_dir / RESULTS))
        tables += [pq.read_table(p) for p in self._part_files()]
        tables = [t.select(self.schema.names).cast(self.schema) for t in tables]
        if not tables:
            return self.schema.empty_table()
        table = pa.concat_tables(tables)
        return _unique(table)

    def rows_on_disk(self) -> int:
        """Rows stored, counting duplicates (a duplicate would mean a recomputed run)."""
        n = 0
        if (self.out_dir / RESULTS).exists():
            n += pq.read_metadata(self.out_dir / RESULTS).num_rows
        return n + sum(pq.read_metadata(p).num_rows for p in self._part_files())

    def finished_ids(self) -> set[str]:
        """``run_id`` of every row on disk."""
        return set(self.read_all().column(ROW_ID).to_pylist())

    def add(self, row: Mapping[str, Any]) -> None:
        """Buffer a row; write a part when the batch is full or the flush time is due."""
        self._buffer.append(dict(row))
        if (
            len(self._buffer) >= self.batch_rows
            or time.monotonic() - self._last_flush >= self.flush_s
        ):
            self.flush()

    def flush(self) -> None:
        """Write the buffered rows as one part file (atomic; nothing if empty)."""
        self._last_flush = time.monotonic()
        if not self._buffer:
            return
        table = pa.Table.from_pylist(self._buffer, schema=self.schema)
        path = self.parts_dir / f"part-{self._stamp}-{self._seq:06d}.parquet"
        write_atomic(path, lambda f: pq.write_table(table, f))
        self._seq += 1
        self.rows_written += len(self._buffer)
        self._buffer.clear()

    def compact(self, order: Sequence[str]) -> pa.Table:
        """Merge every row into ``results.parquet`` (+ CSV) in ``order`` of run ids.

        The merged file is in place before any part is removed, so a crash at any
        point leaves every row readable (duplicates are dropped on read).
        """
        self.flush()
        table = self.read_all()
        rank = {rid: i for i, rid in enumerate(order)}
        ids = table.column(ROW_ID).to_pylist()
        keys = pa.array([rank.get(rid, len(rank) + i) for i, rid in enumerate(ids)])
        table = table.take(pc.sort_indices(keys))
        write_atomic(self.out_dir / RESULTS, lambda f: pq.write_table(table, f))
        write_atomic(self.out_dir / RESULTS_CSV, lambda f: pacsv.write_csv(table, f))
        for part in self._part_files():
            part.unlink()
        return table

    def write_summary(self, summary: Mapping[str, Any]) -> None:
        """Write ``summary.json`` and append the same object to ``invocations.jsonl``."""
        write_json(self.out_dir / SUMMARY, summary)
        with open(self.out_dir / INVOCATIONS, "a", encoding="utf-8") as f:
            f.write(json.dumps(jsonable(summary)) + "\n")
            f.flush()
            os.fsync(f.fileno())


def _unique(table: pa.Table) -> pa.Table:
    """First row of each ``run_id`` (a row can be on disk twice only after a crash
    between writing ``results.parquet`` and removing the parts it merged)."""
    ids = table.column(ROW_ID).to_pylist()
    seen: set[str] = set()
    keep = []
    for i, rid in enumerate(ids):
        if rid not in seen:
            seen.add(rid)
            keep.append(i)
    if len(keep) == len(ids):
        return table
    return table.take(pa.array(keep, type=pa.int64()))


def read_results(out_dir: str | Path) -> pa.Table:
    """A campaign's rows from its directory, compacted or not (for reports and tests)."""
    out = Path(out_dir)
    tables = []
    if (out / RESULTS).exists():
        tables.append(pq.read_table(out / RESULTS))
    tables += [pq.read_table(p) for p in sorted((out / PARTS).glob("part-*.parquet"))]
    if not tables:
        raise UsageError(f"{out}: no campaign results")
    return _unique(pa.concat_tables(tables, promote_options="default"))


def finite(values: Sequence[Any]) -> list[float]:
    """The finite numbers of a column (NaN and nulls left out)."""
    return [float(v) for v in values if v is not None and math.isfinite(float(v))]
