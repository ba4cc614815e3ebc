"""Side-by-side of every controller, the paper's cases, and the constant-current baseline.

``seatctl compare`` runs each controller under the paper's three excitations (2 Hz
harmonic, bump, ISO 7096 EM3), the mass sweep of its Table 4, and every EM class; and
beside them the passive seat at constant currents from 0 to I_max, because a semi-active
law that loses to a constant current is doing harm.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from seatctl.config import Config, with_overrides
from seatctl.simulation import SimulationTrace, simulate

#: Controllers compared, in the paper's order plus ours.
CONTROLLERS: tuple[str, ...] = ("passive", "skyhook", "abc", "abcc", "abcc-paper", "mpc")

#: The paper's three cases: excitation name, duration [s]. The evaluation window is the
#: config's (a bump is evaluated from 0 s: seatctl.config.evaluation_skip_s).
CASES: dict[str, tuple[str, float]] = {
    "harmonic": ("harmonic", 12.0),
    "bump": ("bump", 6.0),
    "random": ("em3", 60.0),
}

MASSES_KG: tuple[float, ...] = (50.0, 70.0, 90.0, 110.0)
EM_CLASSES: tuple[str, ...] = tuple(f"em{i}" for i in range(1, 10))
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
class ComparisonResult:
    """Everything ``compare`` measured."""

    runs: list[RunSummary]
    config: Config
    notes: list[str] = field(default_factory=list)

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

    def constant_current_runs(self, case: str) -> list[RunSummary]:
        """The constant-current baseline runs of one case, by current."""
        runs = [
            r
            for r in self.runs
            if r.case == case and r.current_a is not None and r.mass_kg == self.config.plant.mass_kg
        ]
        return sorted(runs, key=lambda r: r.current_a or 0.0)

    def best_constant(self, case: str, metric: str = "fw_rms") -> RunSummary:
        """The constant current with the lowest ``metric`` on ``case``."""
        return min(self.constant_current_runs(case), key=lambda r: r.metrics[metric])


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


def plan(config: Config, *, quick: bool = False) -> list[tuple[str, str, float, float | None]]:
    """The runs ``compare`` makes: (case, controller, mass, constant current or None)."""
    runs: list[tuple[str, str, float, float | None]] = []
    mass = config.plant.mass_kg
    cases = list(CASES) + ([] if quick else [c for c in EM_CLASSES if c != "em3"])
    for case in cases:
        runs += [(case, name, mass, None) for name in CONTROLLERS]
        runs += [
            (case, "passive", mass, i) for i in CONSTANT_CURRENTS_A if i <= config.watchdog.i_max_a
        ]
    for case in CASES:
        for m in MASSES_KG:
            if m != mass:
                runs += [
                    (case, "passive", m, None),
                    (case, "abcc", m, None),
                    (case, "abc", m, None),
                ]
    return runs


def run_comparison(
    config: Config,
    *,
    quick: bool = False,
    progress: Callable[[int], None] | None = None,
    keep_traces: Sequence[str] = tuple(CASES),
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

    Returns
    -------
    ComparisonResult
        One :class:`RunSummary` per run.
    """
    summaries: list[RunSummary] = []
    for case, controller, mass, current in plan(config, quick=quick):
        excitation, duration = CASES.get(case, (case, 60.0))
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
    return ComparisonResult(runs=summaries, config=config)


def reduction_pct(value: float, reference: float) -> float:
    """How much lower ``value`` is than ``reference``, in percent (negative = higher)."""
    if not np.isfinite(reference) or reference == 0.0:
        return float("nan")
    return 100.0 * (1.0 - value / reference)
