"""The results journal: atomic parts, refusal to overwrite, resume, de-duplication, compaction."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pyarrow.parquet as pq
import pytest
from campaign_helpers import small_spec

from seatctl.errors import UsageError
from seatctl.studies.campaign.results import (
    PARTS,
    RESULTS,
    ResultStore,
    read_results,
    row_schema,
)
from seatctl.studies.campaign.spec import CampaignSpec, parse_campaign


def _fake_row(spec: CampaignSpec, i: int) -> dict[str, Any]:
    run = spec.runs()[i]
    row: dict[str, Any] = {"run_id": run.run_id, "controller": run.controller}
    row.update(spec.input_values(run))
    row.update({"watchdog_trips": 0, "error": ""})
    row.update({m: float(i) for m in spec.metrics})
    return row


@pytest.fixture
def spec() -> CampaignSpec:
    return parse_campaign(small_spec())


def test_schema_types_follow_the_config(spec: CampaignSpec) -> None:
    schema = row_schema(spec)
    assert str(schema.field("plant.mass_kg").type) == "double"
    assert str(schema.field("excitation.seed").type) == "int64"
    assert str(schema.field("excitation.name").type) == "string"
    assert schema.names[:2] == ["run_id", "controller"]
    assert schema.names[-3:] == list(spec.metrics)


def test_rows_reach_disk_in_parts_before_compaction(spec: CampaignSpec, tmp_path: Path) -> None:
    store = ResultStore(tmp_path, row_schema(spec), {}, batch_rows=3, flush_s=1e9)
    for i in range(7):
        store.add(_fake_row(spec, i))
    parts = sorted((tmp_path / PARTS).glob("part-*.parquet"))
    assert len(parts) == 2  # 6 rows flushed, 1 still buffered: what a kill -9 would lose
    assert sum(pq.read_metadata(p).num_rows for p in parts) == 6
    assert not list((tmp_path / PARTS).glob(".*.tmp"))
    store.flush()
    assert read_results(tmp_path).num_rows == 7


def test_existing_results_are_refused_without_resume(spec: CampaignSpec, tmp_path: Path) -> None:
    store = ResultStore(tmp_path, row_schema(spec), {})
    store.add(_fake_row(spec, 0))
    store.flush()
    with pytest.raises(UsageError, match="--resume"):
        ResultStore(tmp_path, row_schema(spec), {})
    again = ResultStore(tmp_path, row_schema(spec), {}, resume=True)
    assert again.finished_ids() == {spec.runs()[0].run_id}


def test_resume_with_other_columns_is_refused(spec: CampaignSpec, tmp_path: Path) -> None:
    store = ResultStore(tmp_path, row_schema(spec), {})
    store.add(_fake_row(spec, 0))
    store.flush()
    other = parse_campaign(small_spec(metrics=["fw_rms"]))
    with pytest.raises(UsageError, match="other columns"):
        ResultStore(tmp_path, row_schema(other), {}, resume=True)


def test_stray_temporary_file_is_ignored_and_removed(spec: CampaignSpec, tmp_path: Path) -> None:
    (tmp_path / PARTS).mkdir(parents=True)
    stray = tmp_path / PARTS / ".part-x.parquet.123.tmp"
    stray.write_bytes(b"half a parquet file")
    store = ResultStore(tmp_path, row_schema(spec), {})
    assert not stray.exists()
    assert store.finished_ids() == set()


def test_compaction_orders_deduplicates_and_keeps_every_row(
    spec: CampaignSpec, tmp_path: Path
) -> None:
    runs = spec.runs()
    store = ResultStore(tmp_path, row_schema(spec), {}, batch_rows=2)
    for i in (5, 3, 1, 0, 2, 4):
        store.add(_fake_row(spec, i))
    store.flush()
    # A crash between writing results.parquet and deleting the parts leaves duplicates.
    table = store.compact([r.run_id for r in runs])
    store.add(_fake_row(spec, 2))
    store.flush()
    assert store.rows_on_disk() == 7
    merged = store.compact([r.run_id for r in runs])
    assert merged.num_rows == 6 == table.num_rows
    assert merged.column("run_id").to_pylist() == [r.run_id for r in runs[:6]]
    assert merged.column("fw_rms").to_pylist() == [float(i) for i in range(6)]
    assert not list((tmp_path / PARTS).glob("part-*"))
    assert (tmp_path / RESULTS).exists() and (tmp_path / "results.csv").exists()
    assert all(not math.isnan(v) for v in merged.column("vdv").to_pylist())
