"""Campaigns and gain tuning: many short simulations on the shared fast path.

A campaign spec (YAML) names controllers, scenario axes and the metrics to keep; it
expands into runs, each one task for an executor (local process pool or Dask), each
producing one result row keyed by a stable hash of its inputs, so an interrupted
campaign resumes where it stopped. ``tune`` searches controller gains with
differential evolution over a training set of scenarios, using the same executors.

Modules: :mod:`~seatctl.studies.campaign.spec` (parse and validate), :mod:`~.runner` (one run
to one row), :mod:`~.executors` (local, dask), :mod:`~.results` (journal, resume,
Parquet), :mod:`~.report` (Markdown and PNG), :mod:`~.tune` (gain search).
"""

from __future__ import annotations

from seatctl.studies.campaign.spec import CampaignSpec, ScenarioSet, SpecError, TuneSpec, load_spec

__all__ = ["CampaignSpec", "ScenarioSet", "SpecError", "TuneSpec", "load_spec"]
