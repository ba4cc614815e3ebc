"""Speed measurements behind ``seatctl bench``: medians of repeated runs, never asserted.

- plant: the passive seat (0 A) on EM3, as a multiple of real time;
- closed loop: ABC-C with estimator and watchdog on EM3, as a multiple of real time;
- controller tick: one :func:`~seatctl.runtime.tick.control_tick` call from Python, the
  way the daemon makes it, through the compiled entry bound to its bundles
  (:func:`seatctl.jit.bound_entry`; median and p99 of per-call times).
"""

from __future__ import annotations

import statistics
import time
from dataclasses import dataclass

import numpy as np

from seatctl.config import Config, with_overrides
from seatctl.control.controller import Controller
from seatctl.control.estimator import ESTIMATE_SIZE, estimator_params, new_estimator_state
from seatctl.excitation import make_excitation
from seatctl.jit import bound_entry
from seatctl.runtime.tick import TickInputs, TickOutputs, TickParams, TickState, control_tick
from seatctl.runtime.watchdog import new_watchdog_state, watchdog_params
from seatctl.simulation import simulate_trace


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
    # Bound to its compiled entry as the daemon's loop binds it (seatctl.jit.bound_entry).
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
