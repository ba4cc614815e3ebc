"""Interrupting a real campaign process and resuming it: no row lost, none computed twice."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest
from campaign_helpers import small_spec

from seatctl.studies.campaign.results import ResultStore, read_results, row_schema
from seatctl.studies.campaign.spec import parse_campaign

#: 3 controllers x 9 classes x 6 seeds x 3 masses = 486 runs of 5 s.
SPEC = small_spec(
    set={"excitation.duration_s": 5.0, "metrics.skip_s": 1.0},
    controllers=["passive", "skyhook", "abcc"],
    axes={
        "excitation": [f"em{i}" for i in range(1, 10)],
        "seed": {"range": [1, 7]},
        "mass": [50, 80, 110],
    },
)


def _wait_for_rows(out: Path, proc: subprocess.Popen[str], timeout_s: float = 120.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if any((out / "parts").glob("part-*.parquet")):
            return
        if proc.poll() is not None:
            pytest.fail(f"campaign ended before it could be interrupted: {proc.stderr}")
        time.sleep(0.05)
    pytest.fail("no rows reached disk")


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_interrupted_campaign_resumes_without_recomputing(
    sig: signal.Signals, write_spec: Callable[..., Path], tmp_path: Path
) -> None:
    path = write_spec(SPEC)
    total = len(parse_campaign(SPEC).runs())
    out = tmp_path / "out"
    cmd = [
        sys.executable,
        "-m",
        "seatctl.cli",
        "campaign",
        str(path),
        "--out",
        str(out),
        "--workers",
        "2",
    ]
    # Started as a script starts a background job: with SIGINT ignored (`trap '' INT`),
    # which the campaign inherits; it must still stop on SIGINT.
    background = ["sh", "-c", 'trap "" INT; exec "$@"', "sh", *cmd]
    proc = subprocess.Popen(background, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _wait_for_rows(out, proc)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    first = json.loads((out / "summary.json").read_text())
    assert first["status"] == "interrupted"
    on_disk = read_results(out).num_rows
    # Every row this invocation computed was flushed on the way out.
    assert first["runs_computed"] == on_disk == first["rows_stored"]
    assert 0 < on_disk < total

    done = subprocess.run(
        [*cmd, "--resume", "--no-report"], capture_output=True, text=True, timeout=600, check=False
    )
    assert done.returncode == 0, done.stderr
    second = json.loads((out / "summary.json").read_text())
    assert second["status"] == "complete"
    assert second["runs_skipped"] == on_disk
    assert second["runs_computed"] == total - on_disk
    assert second["rows_stored"] == total  # no run id stored twice
    table = read_results(out)
    assert sorted(table.column("run_id").to_pylist()) == sorted(
        r.run_id for r in parse_campaign(SPEC).runs()
    )
    history = [json.loads(line) for line in (out / "invocations.jsonl").read_text().splitlines()]
    assert sum(h["runs_computed"] for h in history) == total
    store = ResultStore(out, row_schema(parse_campaign(SPEC)), {}, resume=True)
    assert store.rows_on_disk() == total
