"""Side-by-side of every controller, the paper's cases, and the constant-current baseline.

``seatctl compare`` runs each controller under the paper's three excitations (2 Hz
harmonic, bump, ISO 7096 EM3), the mass sweep of its Table 4, and every EM class at the
configured mass and at 110 kg; beside them the passive seat at constant currents from 0 to
I_max, because a semi-active law that loses to a constant current is doing harm; and the
clairvoyant bound of each random case (``seatctl bound``), because a law is judged by the
share of what is possible that it captures, not only against the paper.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from seatctl.config import Config, with_overrides
from seatctl.config.controllers import COMPARED, MASS_SWEEP
from seatctl.kernels.simulation import SimulationTrace, simulate

#: The paper's three cases: excitation name, duration [s]. The evaluation window is the
#: config's (a bump is evaluated from 0 s: seatctl.config.evaluation_skip_s).
CASES: dict[str, tuple[str, float]] = {
    "harmonic": ("harmonic", 12.0),
    "bump": ("bump", 6.0),
    "random": ("em3", 60.0),
}

MASSES_KG: tuple[float, ...] = (50.0, 70.0, 90.0, 110.0)
EM_CLASSES: tuple[str, ...] = tuple(f"em{i}" for i in range(1, 10))
#: The heavy occupant at which every EM class is also run, beside the configured mass.
HEAVY_MASS_KG = 110.0
CONSTANT_CURRENTS_A: tuple[float, ...] = (0.0, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 1.75, 2.0)


@dataclass(frozen=True, slots=True)
class RunSummary:
    """Metrics of one simulated run and, for the plotted cases, its trace."""

    label: str
    case: str
    controller: str
    mass_kg: float
    current_a: float | None
    metrics: dict[str, float]
    trace: SimulationTrace | None = None


@dataclass(frozen=True, slots=True)
class BoundSummary:
    """The clairvoyant bound of one case (:func:`seatctl.studies.bound.compute_bound`)."""

    case: str
    mass_kg: float
    metrics: dict[str, float]
    best_constant_current_a: float
    elapsed_s: float


@dataclass(frozen=True, slots=True)
class ComparisonResult:
    """Everything ``compare`` measured."""

    runs: list[RunSummary]
    config: Config
    notes: list[str] = field(default_factory=list)
    bounds: list[BoundSummary] = field(default_factory=list)

    def bound(self, case: str, mass_kg: float | None = None) -> BoundSummary | None:
        """The bound of ``case`` at ``mass_kg`` (default mass), or None if not computed."""
        mass = self.config.plant.mass_kg if mass_kg is None else mass_kg
        for b in self.bounds:
            if b.case == case and b.mass_kg == mass:
                return b
        return None

    def headroom_share(
        self, case: str, controller: str, mass_kg: float | None = None
    ) -> float | None:
        """The share of the headroom ``controller`` captures on ``case`` (FW-RMS).

        (best constant - law) / (best constant - bound): 1 is the bound, 0 the best
        constant current, negative worse than it. None where the bound was not computed.
        """
        bound = self.bound(case, mass_kg)
        if bound is None:
            return None
        best = self.best_constant(case, "fw_rms", mass_kg).metrics["fw_rms"]
        law = self.find(case, controller, mass_kg).metrics["fw_rms"]
        return headroom_share(law, best, bound.metrics["fw_rms"])

    def find(
        self,
        case: str,
        controller: str,
        mass_kg: float | None = None,
        current_a: float | None = None,
    ) -> RunSummary:
        """The run of ``controller`` on ``case`` (default mass; constant current if given)."""
        mass = self.config.plant.mass_kg if mass_kg is None else mass_kg
        for run in self.runs:
            if (
                run.case == case
                and run.controller == controller
                and run.mass_kg == mass
                and run.current_a == current_a
            ):
                return run
        raise KeyError(f"no run {controller} on {case} at {mass} kg, current {current_a}")

    def constant_current_runs(self, case: str, mass_kg: float | None = None) -> list[RunSummary]:
        """The constant-current baseline runs of one case (default mass), by current."""
        mass = self.config.plant.mass_kg if mass_kg is None else mass_kg
        runs = [
            r for r in self.runs if r.case == case and r.current_a is not None and r.mass_kg == mass
        ]
        return sorted(runs, key=lambda r: r.current_a or 0.0)

    def best_constant(
        self, case: str, metric: str = "fw_rms", mass_kg: float | None = None
    ) -> RunSummary:
        """The constant current with the lowest ``metric`` on ``case`` (default mass)."""
        return min(self.constant_current_runs(case, mass_kg), key=lambda r: r.metrics[metric])


def _case_config(
    base: Config,
    excitation: str,
    duration_s: float,
    controller: str,
    mass_kg: float,
    current_a: float | None,
) -> Config:
    overrides: dict[str, Any] = {
        "excitation.name": excitation,
        "excitation.duration_s": duration_s,
        "controller.name": controller,
        "plant.mass_kg": mass_kg,
    }
    if current_a is not None:
        overrides["controller.passive_current_a"] = current_a
    return with_overrides(base, overrides)


def bound_cases(config: Config, *, quick: bool = False) -> list[tuple[str, float]]:
    """The (case, mass) pairs whose clairvoyant bound ``compare`` computes.

    Every random case at the configured mass and at :data:`HEAVY_MASS_KG`; ``quick`` keeps
    the paper's EM3 case at the configured mass only (a bound costs about ten seconds).
    """
    mass = config.plant.mass_kg
    if quick:
        return [("random", mass)]
    masses = [mass] + ([HEAVY_MASS_KG] if mass != HEAVY_MASS_KG else [])
    cases = ["random"] + [c for c in EM_CLASSES if c != "em3"]
    return [(case, m) for m in masses for case in cases]


def constant_currents(config: Config) -> list[float]:
    """The constant currents a law is judged against: :data:`CONSTANT_CURRENTS_A` up to
    the watchdog's limit [A].

    Parameters
    ----------
    config
        The configuration whose ``watchdog.i_max_a`` bounds them.
    """
    return [i for i in CONSTANT_CURRENTS_A if i <= config.watchdog.i_max_a]


def plan(config: Config, *, quick: bool = False) -> list[tuple[str, str, float, float | None]]:
    """The runs ``compare`` makes: (case, controller, mass, constant current or None)."""
    runs: list[tuple[str, str, float, float | None]] = []
    mass = config.plant.mass_kg
    constants = constant_currents(config)
    cases = list(CASES) + ([] if quick else [c for c in EM_CLASSES if c != "em3"])
    for case in cases:
        runs += [(case, name, mass, None) for name in COMPARED]
        runs += [(case, "passive", mass, i) for i in constants]
    # Every law and the constant baseline where a bound is computed at another mass.
    for case, m in bound_cases(config, quick=quick):
        if m != mass:
            runs += [(case, name, m, None) for name in COMPARED]
            runs += [(case, "passive", m, i) for i in constants]
    done = set(runs)
    for case in CASES:
        for m in MASSES_KG:
            if m != mass:
                runs += [
                    (case, name, m, None)
                    for name in MASS_SWEEP
                    if (case, name, m, None) not in done
                ]
    return runs


def _case_excitation(case: str) -> tuple[str, float]:
    return CASES.get(case, (case, 60.0))


def compute_bounds(
    config: Config,
    *,
    quick: bool = False,
    progress: Callable[[int], None] | None = None,
) -> list[BoundSummary]:
    """The clairvoyant bound of every case of :func:`bound_cases`.

    Parameters
    ----------
    config
        Base configuration; excitation and mass are set per case, as for the laws' runs.
    quick
        Only the paper's EM3 case at the configured mass.
    progress
        Called with 1 after each bound.

    Returns
    -------
    list of BoundSummary
        One per case, metrics as ``seatctl bound`` reports them.
    """
    from seatctl.studies.bound import compute_bound  # scipy's optimiser, only when asked

    bounds: list[BoundSummary] = []
    for case, mass in bound_cases(config, quick=quick):
        excitation, duration = _case_excitation(case)
        cfg = _case_config(config, excitation, duration, "passive", mass, None)
        result = compute_bound(cfg)
        bounds.append(
            BoundSummary(
                case=case,
                mass_kg=mass,
                metrics={k: float(v) for k, v in result.metrics.to_dict().items()},
                best_constant_current_a=result.best_constant_current_a,
                elapsed_s=result.elapsed_s,
            )
        )
        if progress is not None:
            progress(1)
    return bounds


def run_comparison(
    config: Config,
    *,
    quick: bool = False,
    progress: Callable[[int], None] | None = None,
    keep_traces: Sequence[str] = tuple(CASES),
    with_bounds: bool = True,
) -> ComparisonResult:
    """Run every comparison case.

    Parameters
    ----------
    config
        Base configuration (plant, sensors, controller gains); excitation, controller and
        mass are set per run.
    quick
        Leave out the EM classes other than EM3 (tests, a first look).
    progress
        Called with 1 after each run.
    keep_traces
        Cases whose controller traces (default mass) are kept for plots.
    with_bounds
        Also compute the clairvoyant bound of the random cases (:func:`compute_bounds`).

    Returns
    -------
    ComparisonResult
        One :class:`RunSummary` per run.
    """
    summaries: list[RunSummary] = []
    for case, controller, mass, current in plan(config, quick=quick):
        excitation, duration = _case_excitation(case)
        cfg = _case_config(config, excitation, duration, controller, mass, current)
        result = simulate(cfg)
        keep = case in keep_traces and mass == config.plant.mass_kg and current is None
        label = controller if current is None else f"{current:g} A"
        summaries.append(
            RunSummary(
                label=label,
                case=case,
                controller=controller,
                mass_kg=mass,
                current_a=current,
                metrics={k: float(v) for k, v in result.metrics.to_dict().items()},
                trace=result.trace if keep else None,
            )
        )
        if progress is not None:
            progress(1)
    bounds = compute_bounds(config, quick=quick, progress=progress) if with_bounds else []
    return ComparisonResult(runs=summaries, config=config, bounds=bounds)


def headroom_share(law: float, best_constant: float, bound: float) -> float:
    """The share of the headroom a law captures: (best constant - law) / (best - bound).

    Parameters
    ----------
    law, best_constant, bound
        The same metric (FW-RMS) of the law, of the best constant current, of the bound.

    Returns
    -------
    float
        1 at the bound, 0 at the best constant, negative when the law is worse than the
        best constant; NaN when there is no headroom to share (bound at the constant).
    """
    headroom = best_constant - bound
    # A bound within 0.01 % of the constant leaves nothing a share could be measured on.
    if not (np.isfinite(headroom) and headroom > 1e-4 * abs(best_constant)):
        return float("nan")
    return (best_constant - law) / headroom


def reduction_pct(value: float, reference: float) -> float:
    """How much lower ``value`` is than ``reference``, in percent (negative = higher)."""
    if not np.isfinite(reference) or reference == 0.0:
        return float("nan")
    return 100.0 * (1.0 - value / reference)
