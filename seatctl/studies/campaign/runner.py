"""One campaign run → one result row, on the shared fast simulation path.

A :class:`RunTask` carries everything a worker needs (base config, overrides, the input
columns and the metrics to keep), so a task is self-contained on any process or host.
:func:`run_one` is a module-level function: the process pool and Dask pickle it by name.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from seatctl.config import Config, flatten, with_overrides
from seatctl.errors import SeatctlError
from seatctl.studies.campaign.spec import (
    ROW_CONTROLLER,
    ROW_ERROR,
    ROW_ID,
    ROW_TRIPS,
    CampaignSpec,
    Run,
)


@dataclass(frozen=True, slots=True)
class RunTask:
    """A run as shipped to a worker.

    Attributes
    ----------
    run_id
        Stable hash of the inputs (:func:`seatctl.studies.campaign.spec.run_id`).
    controller
        Controller label.
    config
        Base configuration the overrides apply to.
    overrides
        ``(dotted key, value)`` pairs, applied in order and validated.
    inputs
        Input columns copied into the row (every value that varies in the campaign).
    metrics
        Metric names to keep.
    """

    run_id: str
    controller: str
    config: Config
    overrides: tuple[tuple[str, Any], ...]
    inputs: tuple[tuple[str, Any], ...]
    metrics: tuple[str, ...]


def tasks_for(spec: CampaignSpec, runs: list[Run]) -> list[RunTask]:
    """Worker tasks for ``runs`` of ``spec``."""
    base = flatten(spec.config)
    keys = spec.input_keys
    out = []
    for run in runs:
        given = dict(run.overrides)
        inputs = tuple((k, given.get(k, base.get(k))) for k in keys)
        out.append(
            RunTask(run.run_id, run.controller, spec.config, run.overrides, inputs, spec.metrics)
        )
    return out


def simulate_metrics(config: Config) -> tuple[dict[str, float], int]:
    """Metrics of one simulated run and its total watchdog trips.

    Parameters
    ----------
    config
        Fully resolved configuration of the run.

    Returns
    -------
    metrics, trips
        Every field of :class:`seatctl.metrics.summary.Metrics` (SI units) and the
        number of watchdog trips (a run that tripped is not a fair comparison).
    """
    from seatctl.kernels.simulation import simulate

    result = simulate(config)
    metrics = {k: float(v) for k, v in result.metrics.to_dict().items()}
    return metrics, int(sum(result.trace.watchdog_trips.values()))


def run_one(task: RunTask) -> dict[str, Any]:
    """Simulate one run and return its row: id, controller, inputs, metrics, trips, error.

    A run that cannot be configured or simulated still returns a row (NaN metrics and
    the error text), so one bad corner of a large campaign does not lose the rest; the
    campaign reports failed rows and exits non-zero.
    """
    row: dict[str, Any] = {ROW_ID: task.run_id, ROW_CONTROLLER: task.controller}
    row.update(task.inputs)
    try:
        config = with_overrides(task.config, dict(task.overrides))
        metrics, trips = simulate_metrics(config)
        error = ""
    except (SeatctlError, ArithmeticError, ValueError) as exc:
        metrics, trips, error = {}, -1, f"{type(exc).__name__}: {exc}"
    row[ROW_TRIPS] = trips
    row[ROW_ERROR] = error
    for name in task.metrics:
        row[name] = metrics.get(name, math.nan)
    return row


def warm_up() -> None:
    """Load the compiled kernels in this process (a worker's first task is then not slow)."""
    from seatctl.config import load_config

    config = with_overrides(
        load_config(None), {"excitation.duration_s": 1.0, "metrics.skip_s": 0.0}
    )
    simulate_metrics(config)


def rows_equal(a: Mapping[str, Any], b: Mapping[str, Any]) -> bool:
    """Two rows hold the same inputs and the same numbers (NaN equal to NaN)."""
    if a.keys() != b.keys():
        return False
    for key, va in a.items():
        vb = b[key]
        both_nan = (
            isinstance(va, float) and isinstance(vb, float) and math.isnan(va) and math.isnan(vb)
        )
        if va != vb and not both_nan:
            return False
    return True
