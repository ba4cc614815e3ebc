"""The same campaign locally and on a real dask.distributed LocalCluster; a killed worker.

Each run is 5 s of simulated time so that 500+ runs take a few minutes on 2 cores.
"""

from __future__ import annotations

import os
import signal
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pyarrow as pa
import pytest
from campaign_helpers import small_spec

from seatctl.studies.campaign.results import read_results
from seatctl.studies.campaign.session import run_campaign
from seatctl.studies.campaign.spec import CampaignSpec, parse_campaign
from seatctl.studies.executors import DaskExecutor, LocalExecutor

pytestmark = pytest.mark.slow

#: 3 controllers x 9 classes x 4 seeds x 3 masses x 2 delays = 648 runs of 5 s.
SPEC = small_spec(
    name="identity",
    set={"excitation.duration_s": 5.0, "metrics.skip_s": 1.0},
    controllers=["passive", "skyhook", "abcc"],
    axes={
        "excitation": [f"em{i}" for i in range(1, 10)],
        "seed": {"range": [1, 5]},
        "mass": [50, 80, 110],
        "set": {"plant.delay_s": {"uniform": [0.02, 0.06]}},
    },
    samples=2,
    sample_seed=11,
    metrics=["fw_rms", "vdv", "mtvv", "crest", "rms_rd", "acc_pp", "seat", "i_mean"],
)


@pytest.fixture(scope="module")
def spec() -> CampaignSpec:
    return parse_campaign(SPEC)


@pytest.fixture(scope="module")
def local_table(spec: CampaignSpec, tmp_path_factory: pytest.TempPathFactory) -> pa.Table:
    out = tmp_path_factory.mktemp("local")
    with LocalExecutor(2) as executor:
        summary = run_campaign(spec, out, executor, report=False)
    assert summary.status == "complete" and summary.runs_computed == len(spec.runs()) >= 500
    return read_results(out)


def _by_id(table: pa.Table) -> dict[str, dict[str, Any]]:
    return {row["run_id"]: row for row in table.to_pylist()}


def test_local_cluster_rows_are_identical_to_local_rows(
    spec: CampaignSpec, local_table: pa.Table, tmp_path: Path
) -> None:
    with DaskExecutor(workers=3) as executor:
        assert executor.workers == 3
        summary = run_campaign(spec, tmp_path, executor, report=False)
    assert summary.status == "complete" and summary.runs_failed == 0
    dask_table = read_results(tmp_path)
    assert dask_table.num_rows == local_table.num_rows == len(spec.runs())
    assert dask_table.schema == local_table.schema
    # Same seeds, same numbers: bit for bit, not approximately.
    assert _by_id(dask_table) == _by_id(local_table)
    # And in the same (spec) order once compacted.
    assert dask_table.column("run_id").to_pylist() == [r.run_id for r in spec.runs()]


def test_killed_worker_loses_no_row(
    spec: CampaignSpec, local_table: pa.Table, tmp_path: Path
) -> None:
    from distributed import LocalCluster

    with (
        LocalCluster(
            n_workers=3, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
        DaskExecutor(cluster.scheduler_address, workers=3) as executor,
    ):
        before = executor.client.run(os.getpid)
        killed: list[int] = []
        seen = 0

        def kill_one_worker(row: Mapping[str, Any]) -> None:
            nonlocal seen
            seen += 1
            if seen == 100 and not killed:
                # SIGKILL: no goodbye to the scheduler; the nanny notices and restarts it.
                pid = sorted(before.values())[0]
                os.kill(pid, signal.SIGKILL)
                killed.append(pid)

        summary = run_campaign(spec, tmp_path, executor, on_row=kill_one_worker, report=False)
        after = executor.client.run(os.getpid)
    assert killed and killed[0] not in after.values()
    assert summary.status == "complete"
    assert summary.runs_computed == len(spec.runs())
    table = read_results(tmp_path)
    assert table.num_rows == len(spec.runs())
    assert _by_id(table) == _by_id(local_table)
