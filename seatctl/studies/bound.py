"""The clairvoyant bound of a case: the best current plan any law could play.

A law that knew the true state and the whole future base motion could do no better than
the current plan I_cmd(t) in [0, I_max] that minimises the seat's FW-RMS over the run,
played through the actuator's transport delay and coil lag. This study finds that plan:

1. the plan is piecewise constant over blocks of ``bound.block_s``;
2. its objective, the mean square of the Wk-weighted seat acceleration over the metrics
   window, and the exact gradient come from the adjoint kernels
   (:mod:`seatctl.studies.plan_adjoint`), L-BFGS-B keeps the plan in its bounds;
3. several start plans (0 A, I_max, the best constant current, a clairvoyant skyhook) get
   a few iterations each and the best is refined to convergence. The searches run first on
   a coarser RK4 step (fewer sub-steps per tick, the same plant otherwise), which costs a
   quarter as much and lands next to the same optimum, and the refinement ends on the
   configured integration itself;
4. the plan is then played through the simulator's plant and sensor model and measured by
   the standard metrics code (:mod:`seatctl.studies.plan_playback`), so its FW-RMS
   compares directly with ``seatctl simulate``'s.

A plan found this way is achievable on the model, so its FW-RMS is an upper estimate of
the true optimum and a lower bound value is a better bound.
"""

from __future__ import annotations

import math
import os
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from threadpoolctl import threadpool_limits

from seatctl.config import Config, evaluation_skip_s, with_overrides
from seatctl.errors import ConfigError, UsageError
from seatctl.excitation import BaseMotion, make_excitation
from seatctl.kernels.model.plant import PlantParams, plant_params
from seatctl.kernels.simulation import SimulationTrace, simulate, simulate_trace, trace_metrics
from seatctl.metrics.summary import Metrics
from seatctl.metrics.weighting import wk_sos
from seatctl.studies.comparison import constant_currents
from seatctl.studies.plan_optimiser import PlanObjective, SearchResult, minimise_plan
from seatctl.studies.plan_playback import play_plan

#: A current this close to a bound [A] counts as sitting on it (time_at_0a, time_at_2a).
AT_BOUND_A = 0.01

#: Memory the searches may hold [bytes]: every RK4 stage of the run, per search.
MAX_STAGE_MEMORY_BYTES = 1 << 30


@dataclass(frozen=True, slots=True)
class StartResult:
    """How one start plan fared in the screening.

    Attributes
    ----------
    name
        Which start (``0 A``, ``2 A``, ``best constant``, ``skyhook``).
    start_fw_rms, fw_rms
        Noise-free FW-RMS [m/s²] of the start plan (on the plant's integration) and after
        its screening iterations (on the screening integration).
    iterations
        Screening iterations it got.
    """

    name: str
    start_fw_rms: float
    fw_rms: float
    iterations: int


@dataclass(frozen=True, slots=True)
class PlanStatistics:
    """How the plan uses the damper over the metrics window.

    Attributes
    ----------
    time_at_0a, time_at_imax
        Fractions of the window with the command within :data:`AT_BOUND_A` of 0 A and of
        I_max.
    switches_per_s
        Crossings of I_max / 2 per second.
    """

    time_at_0a: float
    time_at_imax: float
    switches_per_s: float


@dataclass(frozen=True, slots=True)
class BoundResult:
    """The bound of one case: the plan, its measured metrics, and how it was found.

    Attributes
    ----------
    trace
        The plan played through the simulator (channels as ``seatctl simulate``'s).
    metrics, base
        Seat and base metrics of that trace, by the standard metrics code.
    command_a
        The plan per tick [A].
    block_s
        The plan's block length [s].
    objective_fw_rms
        FW-RMS of the true (noise-free) seat acceleration the search minimised [m/s²].
    bang_bang_fw_rms
        The same for the plan rounded to {0, I_max} at I_max / 2 [m/s²].
    best_constant_current_a
        The constant current (of ``compare``'s grid) with the lowest FW-RMS.
    best_constant
        The passive seat at that current, simulated and measured like any law.
    starts
        The screening of every start plan.
    iterations, evaluations
        L-BFGS-B iterations and objective-and-gradient evaluations, every search counted.
    screen_substeps, substeps
        RK4 sub-steps per tick of the screening integration and of the plant.
    statistics
        How the plan uses the damper.
    elapsed_s
        Wall time of the whole computation [s].
    """

    trace: SimulationTrace
    metrics: Metrics
    base: Metrics
    command_a: NDArray[np.float64]
    block_s: float
    objective_fw_rms: float
    bang_bang_fw_rms: float
    best_constant_current_a: float
    best_constant: Metrics
    starts: tuple[StartResult, ...]
    iterations: int
    evaluations: int
    screen_substeps: int
    substeps: int
    statistics: PlanStatistics
    elapsed_s: float

    @property
    def headroom_fraction(self) -> float:
        """(best constant - bound) / best constant, on the measured FW-RMS."""
        best = self.best_constant.fw_rms
        return (best - self.metrics.fw_rms) / best


def block_ticks(config: Config) -> int:
    """Ticks per plan block, from ``bound.block_s`` and ``runtime.period_s``.

    Raises
    ------
    ConfigError
        When the block is not a whole number (at least one) of control periods.
    """
    period_s = config.runtime.period_s
    ticks = round(config.bound.block_s / period_s)
    if ticks < 1 or abs(ticks * period_s - config.bound.block_s) > 1e-9 * max(1.0, ticks):
        raise ConfigError(
            "bound.block_s",
            f"{config.bound.block_s:g} s is not a whole number of control periods",
            f"a multiple of runtime.period_s = {period_s:g} s",
        )
    return int(ticks)


def screen_substeps(plant: PlantParams) -> int:
    """RK4 sub-steps per tick of the cheaper integration the searches start on.

    A quarter of the plant's, but with a step no longer than the coil lag, so that RK4
    stays well inside its stability region on the lag's equation.
    """
    steps = max(1, plant.substeps // 4)
    if plant.lag_s > 0.0:
        steps = max(steps, math.ceil(plant.period_s / plant.lag_s - 1e-9))
    return min(steps, plant.substeps)


def plan_statistics(
    command_a: NDArray[np.float64], start: int, period_s: float, i_max_a: float
) -> PlanStatistics:
    """Time at the bounds and switching rate of a per-tick plan over its metrics window.

    Parameters
    ----------
    command_a
        Current per tick [A].
    start
        First tick of the window.
    period_s
        Control period [s].
    i_max_a
        Upper bound of the current [A].
    """
    window = np.asarray(command_a[start:], dtype=np.float64)
    high = window > 0.5 * i_max_a
    switches = int(np.count_nonzero(high[1:] != high[:-1]))
    return PlanStatistics(
        time_at_0a=float(np.mean(window <= AT_BOUND_A)),
        time_at_imax=float(np.mean(window >= i_max_a - AT_BOUND_A)),
        switches_per_s=switches / (window.size * period_s),
    )


#: Start plans at most: 0 A, I_max, the best constant, the skyhook.
_MAX_STARTS = 4


def _check_memory(n_ticks: int, period_s: float, substeps_held: int) -> None:
    per_tick = 4 * 3 * 8 * substeps_held  # [q, qd, i] per RK4 stage, float64
    if n_ticks * per_tick > MAX_STAGE_MEMORY_BYTES:
        longest_s = MAX_STAGE_MEMORY_BYTES // per_tick * period_s
        raise UsageError(
            f"the bound keeps every RK4 stage of the run in memory: "
            f"{n_ticks * period_s:g} s need {n_ticks * per_tick / 2**30:.1f} GiB, more than "
            f"the {MAX_STAGE_MEMORY_BYTES / 2**30:g} GiB it may use; run at most "
            f"{longest_s:g} s (--duration, excitation.duration_s)"
        )


def _skyhook_command(config: Config, motion: BaseMotion, delay_ticks: int) -> NDArray[np.float64]:
    # On-off skyhook on the true state of a plant without the transport delay, then sent
    # that much earlier: what a skyhook that could see the future would command.
    trace = simulate_trace(
        with_overrides(config, {"controller.name": "skyhook", "plant.delay_s": 0.0}),
        ideal_sensors=True,
        motion=motion,
    )
    command = trace.channel("i_cmd")
    if delay_ticks <= 0:
        return command
    return np.concatenate([command[delay_ticks:], np.full(delay_ticks, command[-1])])


def _search_all(
    objectives: list[PlanObjective],
    starts: list[tuple[str, NDArray[np.float64]]],
    i_max_a: float,
    iterations: int,
    tolerance: float,
    workers: int,
) -> list[SearchResult]:
    cancel = threading.Event()

    def run(index: int) -> SearchResult:
        return minimise_plan(
            objectives[index],
            starts[index][1],
            i_max_a,
            max_iterations=iterations,
            tolerance=tolerance,
            cancel=cancel,
        )

    if workers <= 1 or len(starts) <= 1:
        return [run(i) for i in range(len(starts))]
    # The kernels release the GIL, so the starts' searches overlap on several cores.
    with ThreadPoolExecutor(max_workers=workers) as pool:
        try:
            return list(pool.map(run, range(len(starts))))
        except BaseException:
            # Ctrl-C lands in this thread; the workers stop at their next iteration
            # instead of finishing their searches before the pool lets go.
            cancel.set()
            raise


@dataclass(frozen=True, slots=True)
class _Search:
    plan_a: NDArray[np.float64]
    screened: list[SearchResult]
    searches: list[SearchResult]


def _start_plans(
    config: Config, motion: BaseMotion, exact: PlanObjective, best_current_a: float
) -> list[tuple[str, NDArray[np.float64]]]:
    i_max = config.watchdog.i_max_a
    starts: list[tuple[str, NDArray[np.float64]]] = [("0 A", np.zeros(exact.n_blocks))]
    if i_max > 0.0:
        starts.append((f"{i_max:g} A", np.full(exact.n_blocks, i_max)))
    if 0.0 < best_current_a < i_max:
        starts.append(("best constant", np.full(exact.n_blocks, best_current_a)))
    delay_ticks = int(math.floor(exact.plant.delay_ticks + 1e-9))
    starts.append(("skyhook", exact.blocks(_skyhook_command(config, motion, delay_ticks))))
    return starts


def _search(
    config: Config,
    exact: PlanObjective,
    coarse: PlantParams,
    starts: list[tuple[str, NDArray[np.float64]]],
    workers: int,
) -> _Search:
    # Screen every start, refine the best on the cheaper integration, finish on the plant's.
    bc = config.bound
    i_max = config.watchdog.i_max_a
    screen = [
        PlanObjective(coarse, exact.zdd, exact.sos, exact.start, exact.block_ticks) for _ in starts
    ]
    if bc.screen_iterations > 0:
        screened = _search_all(screen, starts, i_max, bc.screen_iterations, 0.0, workers)
    else:
        screened = [
            SearchResult(plan, math.sqrt(screen[0].mean_square(screen[0].command(plan))), 0, 0)
            for _, plan in starts
        ]
    winner = min(range(len(starts)), key=lambda i: screened[i].fw_rms)
    searches = list(screened)
    plan = screened[winner].plan_a
    levels = [screen[winner], exact] if coarse.substeps < exact.plant.substeps else [exact]
    for objective in levels:
        searches.append(
            minimise_plan(
                objective, plan, i_max, max_iterations=bc.max_iterations, tolerance=bc.tolerance
            )
        )
        plan = searches[-1].plan_a
    return _Search(plan_a=plan, screened=screened, searches=searches)


def _window_start(config: Config, n_ticks: int) -> int:
    # The first sample compute_metrics evaluates, by the same rule.
    period_s = config.runtime.period_s
    skip_s = evaluation_skip_s(config)
    start = max(0, math.ceil(skip_s * (1.0 / period_s) - 1e-9))
    if start >= n_ticks:
        raise UsageError(
            f"a run of {n_ticks * period_s:g} s leaves nothing after skipping the first "
            f"{skip_s:g} s: run longer (--duration, excitation.duration_s) or skip less "
            "(metrics.skip_s)"
        )
    return start


def compute_bound(
    config: Config, *, motion: BaseMotion | None = None, workers: int | None = None
) -> BoundResult:
    """The clairvoyant bound of the configured case (``seatctl bound``).

    Parameters
    ----------
    config
        Resolved configuration: the case (plant, excitation, metrics window), the current
        limit ``watchdog.i_max_a`` and the search settings ``bound.*``.
    motion
        Base motion instead of generating ``config.excitation``.
    workers
        Threads for the screening of the start plans (default: the CPUs there are).

    Returns
    -------
    BoundResult
        The plan, its metrics as ``seatctl simulate`` computes them, and the search.

    Raises
    ------
    UsageError
        When the run leaves nothing after the metrics skip, is too long to hold in
        memory, ``bound.block_s`` is not a whole number of control periods, or the
        plant's integration diverges.
    """
    t_start = time.perf_counter()
    period_s = config.runtime.period_s
    i_max = config.watchdog.i_max_a
    plant = plant_params(config.plant, period_s)
    coarse = plant._replace(substeps=screen_substeps(plant))
    held = plant.substeps + _MAX_STARTS * coarse.substeps
    if motion is None:
        if not config.excitation.name.startswith("file:"):
            # Refused before a long excitation is generated, not after.
            _check_memory(round(config.excitation.duration_s / period_s), period_s, held)
        motion = make_excitation(config.excitation, period_s)
    n = len(motion.t) - 1
    start = _window_start(config, n)
    blocks = block_ticks(config)
    _check_memory(n, period_s, held)
    exact = PlanObjective(plant, motion.zdd, wk_sos(1.0 / period_s), start, blocks)

    constants = constant_currents(config) or [0.0]
    constant_ms = [exact.mean_square(np.full(n, c)) for c in constants]
    if not all(math.isfinite(v) for v in constant_ms):
        raise UsageError(
            "the plant's integration diverges at a constant current: give it more RK4 "
            f"sub-steps (plant.substeps = {config.plant.substeps}) for this coil lag "
            f"(plant.current_lag_s = {config.plant.current_lag_s:g} s) and mass"
        )
    best_index = int(np.argmin(constant_ms))
    best_current = constants[best_index]
    if coarse.substeps < plant.substeps:
        probe = PlanObjective(coarse, exact.zdd, exact.sos, start, blocks)
        if not all(math.isfinite(probe.mean_square(np.full(n, c))) for c in (0.0, i_max)):
            coarse = plant  # the cheaper step is too long for this plant: search on its own

    starts = _start_plans(config, motion, exact, best_current)
    start_fw = [math.sqrt(exact.mean_square(exact.command(plan))) for _, plan in starts]
    # L-BFGS-B's vector operations are small BLAS calls; a threaded BLAS spends more on
    # waking its threads than on the work (5x the CPU per iteration, measured), and
    # competes with the screening threads for the cores.
    with threadpool_limits(limits=1, user_api="blas"):
        search = _search(config, exact, coarse, starts, workers or os.cpu_count() or 1)
    command = exact.command(search.plan_a)
    objective_ms = exact.mean_square(command)
    if not objective_ms <= constant_ms[best_index]:
        # A search can end anywhere; the bound is never worse than a constant current.
        command = np.full(n, best_current)
        objective_ms = constant_ms[best_index]

    trace = play_plan(config, motion, command, label="bound")
    seat, base = trace_metrics(trace, config)
    constant_case = with_overrides(
        config, {"controller.name": "passive", "controller.passive_current_a": best_current}
    )
    best_constant = simulate(constant_case, motion=motion).metrics
    bang_bang = np.where(command > 0.5 * i_max, i_max, 0.0)
    return BoundResult(
        trace=trace,
        metrics=seat,
        base=base,
        command_a=command,
        block_s=blocks * period_s,
        objective_fw_rms=math.sqrt(objective_ms),
        bang_bang_fw_rms=math.sqrt(exact.mean_square(bang_bang)),
        best_constant_current_a=best_current,
        best_constant=best_constant,
        starts=tuple(
            StartResult(name, fw, result.fw_rms, result.iterations)
            for (name, _), fw, result in zip(starts, start_fw, search.screened, strict=True)
        ),
        iterations=sum(s.iterations for s in search.searches),
        evaluations=sum(s.evaluations for s in search.searches),
        screen_substeps=coarse.substeps,
        substeps=plant.substeps,
        statistics=plan_statistics(command, start, period_s, i_max),
        elapsed_s=time.perf_counter() - t_start,
    )
