"""The bound's optimisation problem: a block-wise current plan, its objective and L-BFGS-B.

The plan holds one current per block of ticks; the plant sees it per tick, through its
delay and lag. The objective and its exact gradient come from the kernels of
:mod:`seatctl.studies.plan_adjoint`; this module owns the scratch buffers, the mapping
between blocks and ticks, and the bounded quasi-Newton search.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import Bounds, OptimizeResult, minimize

from seatctl.kernels.model.plant import PlantParams
from seatctl.studies.plan_adjoint import (
    backward_pass,
    forward_pass,
    sos_filter_transposed,
    weighted_mean_square,
)

#: Iterations over which the relative improvement is measured for the stopping test.
PROGRESS_WINDOW = 10


class PlanObjective:
    """Mean square of the Wk-weighted seat acceleration of one case, as a plan's function.

    Parameters
    ----------
    plant
        Plant parameters (their ``substeps`` set the integration this objective uses).
    zdd
        Base acceleration per tick edge [m/s^2], n + 1 samples.
    sos
        Wk sections at the control rate.
    start
        First tick of the metrics window.
    block_ticks
        Ticks per plan block.
    """

    def __init__(
        self,
        plant: PlantParams,
        zdd: NDArray[np.float64],
        sos: NDArray[np.float64],
        start: int,
        block_ticks: int,
    ) -> None:
        self.plant = plant
        self.zdd = np.ascontiguousarray(zdd, dtype=np.float64)
        self.sos = np.ascontiguousarray(sos, dtype=np.float64)
        self.n_ticks = self.zdd.shape[0] - 1
        if not 0 <= start < self.n_ticks:
            raise ValueError(f"window start {start} outside the run of {self.n_ticks} ticks")
        self.start = start
        self.block_ticks = block_ticks
        self.n_blocks = -(-self.n_ticks // block_ticks)
        self._block_starts = np.arange(0, self.n_ticks, block_ticks)
        self._stages = np.empty((self.n_ticks, plant.substeps, 4, 3))
        self._acc = np.empty(self.n_ticks)
        self._acc_w = np.empty(self.n_ticks)
        self._g_w = np.zeros(self.n_ticks)
        self._g_acc = np.empty(self.n_ticks)
        self._grad = np.empty(self.n_ticks)
        self.evaluations = 0

    def command(self, plan_a: NDArray[np.float64]) -> NDArray[np.float64]:
        """The per-tick command of a block plan [A]."""
        return np.repeat(np.asarray(plan_a, dtype=np.float64), self.block_ticks)[: self.n_ticks]

    def blocks(self, command_a: NDArray[np.float64]) -> NDArray[np.float64]:
        """The block plan nearest (in the mean) to a per-tick command [A]."""
        sums = np.add.reduceat(np.asarray(command_a, dtype=np.float64), self._block_starts)
        counts = np.diff(np.append(self._block_starts, self.n_ticks))
        return np.asarray(sums / counts)

    def mean_square(self, command_a: NDArray[np.float64]) -> float:
        """mean(a_w²) over the window [m²/s⁴] for a per-tick command."""
        forward_pass(
            np.ascontiguousarray(command_a, dtype=np.float64),
            self.zdd,
            self.plant,
            self._stages,
            self._acc,
        )
        return float(weighted_mean_square(self._acc, self.sos, self.start, self._acc_w))

    def value_and_gradient(self, plan_a: NDArray[np.float64]) -> tuple[float, NDArray[np.float64]]:
        """mean(a_w²) and its exact gradient with respect to the block plan.

        Parameters
        ----------
        plan_a
            Current per block [A].

        Returns
        -------
        tuple
            The mean square [m²/s⁴] and d/d(plan) [m²/(s⁴ A)], one value per block.
        """
        self.evaluations += 1
        command = self.command(plan_a)
        value = self.mean_square(command)
        window = self.n_ticks - self.start
        self._g_w[self.start :] = (2.0 / window) * self._acc_w[self.start :]
        sos_filter_transposed(self.sos, self._g_w, self._g_acc)
        backward_pass(command, self.plant, self._stages, self._g_acc, self._grad)
        return value, np.add.reduceat(self._grad, self._block_starts)


@dataclass(frozen=True, slots=True)
class SearchResult:
    """Where one bounded search ended.

    Attributes
    ----------
    plan_a
        Current per block [A].
    fw_rms
        √(mean(a_w²)) of the plan on the search's objective [m/s²].
    iterations, evaluations
        L-BFGS-B iterations and objective-and-gradient evaluations spent.
    """

    plan_a: NDArray[np.float64]
    fw_rms: float
    iterations: int
    evaluations: int


class _Converged(StopIteration):
    pass


def minimise_plan(
    objective: PlanObjective,
    plan_a: NDArray[np.float64],
    i_max_a: float,
    *,
    max_iterations: int,
    tolerance: float,
    cancel: threading.Event | None = None,
) -> SearchResult:
    """Minimise the objective over plans in [0, i_max_a] with L-BFGS-B (bounds exact).

    The search stops after ``max_iterations``, once FW-RMS has improved by less than
    ``tolerance`` (relative) over the last :data:`PROGRESS_WINDOW` iterations, or at the
    next iteration after ``cancel`` is set.

    Parameters
    ----------
    objective
        The case's objective.
    plan_a
        Start plan, current per block [A] (clipped into the bounds).
    i_max_a
        Upper bound of the current [A].
    max_iterations
        Iteration budget.
    tolerance
        Relative FW-RMS progress below which the search counts as converged.
    cancel
        Set by another thread to end the search early (an interrupted command).

    Returns
    -------
    SearchResult
        The best plan visited.
    """
    x0 = np.clip(np.asarray(plan_a, dtype=np.float64), 0.0, i_max_a)
    # Scaling the objective to about 1 keeps L-BFGS-B's internal tolerances meaningful.
    scale = objective.mean_square(objective.command(x0))
    if not (math.isfinite(scale) and scale > 0.0):
        raise ValueError(f"objective of the start plan is {scale!r}")
    start_evaluations = objective.evaluations
    progress: list[float] = []

    def fun(x: NDArray[np.float64]) -> tuple[float, NDArray[np.float64]]:
        value, grad = objective.value_and_gradient(x)
        return value / scale, grad / scale

    def callback(intermediate_result: OptimizeResult) -> None:
        progress.append(float(intermediate_result.fun))
        if cancel is not None and cancel.is_set():
            raise _Converged
        if len(progress) > PROGRESS_WINDOW:
            old, new = progress[-1 - PROGRESS_WINDOW], progress[-1]
            # fun is a mean square: its relative change is twice FW-RMS's.
            if old - new <= 2.0 * tolerance * old:
                raise _Converged

    result = minimize(
        fun,
        x0,
        jac=True,
        method="L-BFGS-B",
        bounds=Bounds(0.0, i_max_a),
        callback=callback,
        options={"maxiter": max_iterations, "maxcor": 20, "ftol": 1e-15, "gtol": 1e-12},
    )
    x = np.clip(np.asarray(result.x, dtype=np.float64), 0.0, i_max_a)
    value = objective.mean_square(objective.command(x))
    return SearchResult(
        plan_a=x,
        fw_rms=math.sqrt(value),
        iterations=len(progress),
        evaluations=objective.evaluations - start_evaluations,
    )
