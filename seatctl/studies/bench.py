"""Speed measurements behind ``seatctl bench``: medians of repeated runs, never asserted.

- plant: the passive seat (0 A) on EM3, as a multiple of real time;
- closed loop: ABC-C with estimator and watchdog on EM3, as a multiple of real time;
- controller tick: one :func:`~seatctl.kernels.tick.control_tick` call from Python, the
  way the daemon makes it, through the compiled entry bound to its bundles
  (:func:`seatctl.kernels.jit.bound_entry`; median and p99 of per-call times);
- the closed loop and the tick again for the predictive law (mpc), whose search is the
  costly tick;
- whole simulate: what one more simulated second costs ``seatctl simulate`` end to end
  (excitation, closed loop and metrics), from runs of two lengths, beside the kernel's.
"""

from __future__ import annotations

import statistics
import time
from dataclasses import dataclass

import numpy as np

from seatctl.config import Config, with_overrides
from seatctl.excitation import make_excitation
from seatctl.kernels.control.controller import Controller
from seatctl.kernels.control.estimator import ESTIMATE_SIZE, estimator_params, new_estimator_state
from seatctl.kernels.jit import bound_entry
from seatctl.kernels.simulation import simulate, simulate_trace
from seatctl.kernels.tick import TickInputs, TickOutputs, TickParams, TickState, control_tick
from seatctl.kernels.watchdog import new_watchdog_state, watchdog_params


@dataclass(frozen=True, slots=True)
class SpeedResult:
    """Median wall time of a simulated run and its ratio to real time."""

    what: str
    simulated_s: float
    repeats: int
    median_wall_s: float
    min_wall_s: float
    max_wall_s: float

    @property
    def realtime_factor(self) -> float:
        """Simulated seconds per wall-clock second (median)."""
        return self.simulated_s / self.median_wall_s


@dataclass(frozen=True, slots=True)
class TickResult:
    """Per-call time of the daemon's controller tick."""

    controller: str
    calls: int
    median_s: float
    p99_s: float
    max_s: float


def _simulation_speed(config: Config, what: str, repeats: int) -> SpeedResult:
    motion = make_excitation(config.excitation, config.runtime.period_s)
    simulate_trace(config, motion=motion)  # compile or load the cached kernels first
    walls = []
    for _ in range(repeats):
        start = time.perf_counter()
        simulate_trace(config, motion=motion)
        walls.append(time.perf_counter() - start)
    return SpeedResult(
        what=what,
        simulated_s=config.excitation.duration_s,
        repeats=repeats,
        median_wall_s=statistics.median(walls),
        min_wall_s=min(walls),
        max_wall_s=max(walls),
    )


def plant_speed(config: Config, repeats: int = 7, duration_s: float = 60.0) -> SpeedResult:
    """The passive seat at 0 A on EM3: plant, sensors and a trivial controller."""
    cfg = with_overrides(
        config,
        {
            "controller.name": "passive",
            "excitation.name": "em3",
            "excitation.duration_s": duration_s,
        },
    )
    return _simulation_speed(cfg, "plant (passive 0 A, EM3)", repeats)


def closed_loop_speed(
    config: Config, repeats: int = 7, duration_s: float = 60.0, controller: str = "abcc"
) -> SpeedResult:
    """The full closed loop (estimator, controller, watchdog, plant) on EM3."""
    cfg = with_overrides(
        config,
        {
            "controller.name": controller,
            "excitation.name": "em3",
            "excitation.duration_s": duration_s,
        },
    )
    return _simulation_speed(cfg, f"closed loop ({controller}, EM3)", repeats)


@dataclass(frozen=True, slots=True)
class MarginalCost:
    """Median wall time of the whole simulation at two durations, and their difference."""

    what: str
    short_s: float
    long_s: float
    repeats: int
    median_short_wall_s: float
    median_long_wall_s: float

    @property
    def ms_per_simulated_s(self) -> float:
        """Wall milliseconds per additional simulated second (medians)."""
        extra_wall_s = self.median_long_wall_s - self.median_short_wall_s
        return 1e3 * extra_wall_s / (self.long_s - self.short_s)


def whole_simulate_cost(
    config: Config,
    repeats: int = 7,
    short_s: float = 10.0,
    long_s: float = 310.0,
    controller: str = "abcc",
) -> MarginalCost:
    """What one more simulated second costs :func:`~seatctl.kernels.simulation.simulate`.

    Excitation synthesis, closed loop and both metrics sets, as ``seatctl simulate`` runs
    them on EM3; the difference of a long and a short run leaves out what every run pays
    once (kernel loading, configuration), so the figure compares with the closed loop's
    ``1000 / realtime_factor``. Short and long runs alternate, so a change in the
    machine's load reaches both.
    """
    cfgs = [
        with_overrides(
            config,
            {
                "controller.name": controller,
                "excitation.name": "em3",
                "excitation.duration_s": duration_s,
            },
        )
        for duration_s in (short_s, long_s)
    ]
    simulate(cfgs[0])  # compile or load the cached kernels first
    walls: tuple[list[float], list[float]] = ([], [])
    for _ in range(repeats):
        for cfg, wall in zip(cfgs, walls, strict=True):
            start = time.perf_counter()
            simulate(cfg)
            wall.append(time.perf_counter() - start)
    return MarginalCost(
        what=f"whole simulate ({controller}, EM3, {long_s:g} s - {short_s:g} s)",
        short_s=short_s,
        long_s=long_s,
        repeats=repeats,
        median_short_wall_s=statistics.median(walls[0]),
        median_long_wall_s=statistics.median(walls[1]),
    )


def controller_tick_time(
    config: Config, calls: int = 20000, controller: str = "abcc"
) -> TickResult:
    """Time one control tick as the daemon's loop calls it (Python -> compiled kernel)."""
    cfg = with_overrides(config, {"controller.name": controller})
    period_s = cfg.runtime.period_s
    ctrl = Controller(cfg)
    params = TickParams(
        estimator_params(cfg.estimator, period_s), ctrl.params, watchdog_params(cfg.watchdog)
    )
    state = TickState(new_estimator_state(), ctrl.state, new_watchdog_state())
    outputs = TickOutputs(np.zeros(ESTIMATE_SIZE), ctrl.record)
    rng = np.random.default_rng(0)
    samples = rng.standard_normal((calls, 3)) * np.array([1.0, 1.0, 0.002])
    times = np.empty(calls)
    perf = time.perf_counter
    # Bound to its compiled entry as the daemon's loop binds it (seatctl.kernels.jit.bound_entry).
    tick = bound_entry(
        control_tick, params, state, TickInputs(True, 0.0, 0.0, 0.0, 0.0, False, False), outputs
    )
    tick(params, state, TickInputs(True, 0.0, 0.0, 0.0, 0.0, False, False), outputs)
    for k in range(calls):
        a, b, c = float(samples[k, 0]), float(samples[k, 1]), float(samples[k, 2])
        start = perf()
        tick(params, state, TickInputs(True, 0.0, a, b, c, False, False), outputs)
        times[k] = perf() - start
    return TickResult(
        controller=controller,
        calls=calls,
        median_s=float(np.median(times)),
        p99_s=float(np.percentile(times, 99)),
        max_s=float(times.max()),
    )
