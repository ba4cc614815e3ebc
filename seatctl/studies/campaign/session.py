"""One invocation of a campaign: what is left to do, the executor loop, the journal, the summary.

:func:`run_campaign` expands the spec into runs, skips the ones already in the results
directory (``resume``), streams the rest through an executor into the journal as they
finish, and on every exit path (done, Ctrl-C, SIGTERM turned into KeyboardInterrupt, an
error) flushes the rows it has and writes ``summary.json`` saying how far it got.
"""

from __future__ import annotations

import datetime as dt
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from tqdm import tqdm

from seatctl import __version__
from seatctl.errors import UsageError
from seatctl.studies.campaign.results import ResultStore, row_schema
from seatctl.studies.campaign.runner import run_one, tasks_for
from seatctl.studies.campaign.spec import ROW_ERROR, CampaignSpec, config_digest
from seatctl.studies.executors import Executor


@dataclass(frozen=True, slots=True)
class CampaignSummary:
    """What one invocation did.

    Attributes
    ----------
    name
        Campaign name.
    status
        ``complete``, ``interrupted`` or ``failed``.
    runs_total
        Runs in the spec.
    runs_skipped
        Already in the results directory when this invocation started (``--resume``).
    runs_computed
        Simulated by this invocation.
    runs_failed
        Rows of this invocation whose run raised (their ``error`` column says why).
    rows_stored
        Rows on disk at the end, duplicates counted (equals the unique rows unless a
        run was computed twice).
    elapsed_s
        Wall time of the compute phase (executor already started).
    runs_per_s
        ``runs_computed / elapsed_s``.
    executor
        Description of the executor.
    workers
        Its worker count at the start.
    out_dir
        Results directory.
    started_at, finished_at
        ISO 8601 UTC timestamps.
    version
        seatctl version that computed the rows.
    """

    name: str
    status: str
    runs_total: int
    runs_skipped: int
    runs_computed: int
    runs_failed: int
    rows_stored: int
    elapsed_s: float
    runs_per_s: float
    executor: str
    workers: int
    out_dir: str
    started_at: str
    finished_at: str
    version: str = __version__

    def to_dict(self) -> dict[str, Any]:
        """As a plain mapping (``summary.json``)."""
        return asdict(self)


def _now() -> str:
    return dt.datetime.now(dt.UTC).isoformat(timespec="seconds")


def manifest(spec: CampaignSpec, spec_path: str | None) -> dict[str, Any]:
    """What ``campaign.json`` records about the campaign."""
    return {
        "name": spec.name,
        "spec": spec_path,
        "config": spec.config_path,
        "config_digest": config_digest(spec.config),
        "fixed": dict(spec.fixed),
        "controllers": [
            {"label": v.label, "name": v.name, "set": dict(v.overrides)} for v in spec.controllers
        ],
        "axes": {
            a.name: {"key": a.key, "values": list(a.values), "random": a.random}
            for a in spec.scenarios.axes
        },
        "samples": spec.scenarios.samples,
        "sample_seed": spec.scenarios.sample_seed,
        "metrics": list(spec.metrics),
    }


def run_campaign(
    spec: CampaignSpec,
    out_dir: str | Path,
    executor: Executor,
    *,
    resume: bool = False,
    spec_path: str | None = None,
    on_row: Callable[[Mapping[str, Any]], None] | None = None,
    report: bool = True,
    progress: bool | None = None,
    batch_rows: int = 64,
    flush_s: float = 2.0,
) -> CampaignSummary:
    """Run every run of ``spec`` not yet in ``out_dir`` and compact the results.

    Parameters
    ----------
    spec
        Validated campaign.
    out_dir
        Results directory (see :mod:`seatctl.studies.campaign.results`).
    executor
        Where runs execute (:mod:`seatctl.studies.executors`).
    resume
        Continue the campaign already in ``out_dir``, skipping its finished rows.
    spec_path
        Spec file, recorded in ``campaign.json``.
    on_row
        Called in this process with each row as it arrives (tests, live views).
    report
        Write ``report.md`` and its figures when the campaign completes.
    progress
        Draw the progress bar (``None``: only on a terminal).
    batch_rows, flush_s
        Journal batching: what a hard crash can lose at most.

    Returns
    -------
    CampaignSummary
        Also written to ``summary.json``. An interrupt still writes the summary and
        the rows finished so far, then propagates.
    """
    out = Path(out_dir)
    runs = spec.runs()
    store = ResultStore(
        out,
        row_schema(spec),
        manifest(spec, spec_path),
        resume=resume,
        batch_rows=batch_rows,
        flush_s=flush_s,
    )
    done = store.finished_ids()
    stray = done - {r.run_id for r in runs}
    if stray:
        raise UsageError(
            f"--out {out}: holds {len(stray)} row(s) of runs this spec does "
            "not contain (its grid shrank or its base config changed); "
            "choose another --out"
        )
    todo = [r for r in runs if r.run_id not in done]
    tasks = tasks_for(spec, todo)
    started_at = _now()
    workers = executor.workers
    computed = failed = 0
    status = "failed"
    t0 = time.monotonic()
    bar = (
        tqdm(
            total=len(todo),
            desc=spec.name,
            file=sys.stderr,
            # None: only on a terminal; True: also on a pipe (a CI log that wants it).
            disable=None if progress is None else not progress,
        )
        if progress is not False
        else None
    )
    try:
        for row in executor.imap_unordered(run_one, tasks):
            store.add(row)
            computed += 1
            if row[ROW_ERROR]:
                failed += 1
            if bar is not None:
                bar.update()
            if on_row is not None:
                on_row(row)
        status = "complete"
    except KeyboardInterrupt:
        status = "interrupted"
        raise
    finally:
        if bar is not None:
            bar.close()
        elapsed = time.monotonic() - t0
        store.flush()
        table = store.compact([r.run_id for r in runs]) if status == "complete" else None
        summary = CampaignSummary(
            name=spec.name,
            status=status,
            runs_total=len(runs),
            runs_skipped=len(done),
            runs_computed=computed,
            runs_failed=failed,
            rows_stored=store.rows_on_disk(),
            elapsed_s=elapsed,
            runs_per_s=computed / elapsed if elapsed > 0 else 0.0,
            executor=executor.description,
            workers=workers,
            out_dir=str(out),
            started_at=started_at,
            finished_at=_now(),
        )
        store.write_summary(summary.to_dict())
    if report and table is not None:
        from seatctl.studies.campaign.report import write_report

        write_report(table, spec, summary, out)
    return summary
