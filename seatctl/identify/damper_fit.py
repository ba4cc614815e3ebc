"""Fit the MR damper's hyperbolic-tangent model to force tests (paper §2.2.1, eq. 5-7).

F = (k1 I + b1) tanh(alpha3 n) + (k2 I + b2) n + f0, n = v + k x, fitted to every test at
once. The model is evaluated only through :func:`seatctl.kernels.model.damper.damper_force_array`,
the one implementation of the damper law, so what is fitted is exactly what the
simulator and the controller's inverse use.

Method. Bounded nonlinear least squares (trust-region reflective) from several starts:
one start guessed from the data's scales and the rest drawn at random (log-uniform inside
the bounds, seeded), keeping the best. Each test's residual is divided by its
peak-to-peak force and by the square root of its sample count, so the objective is the
sum of the tests' squared NRMSE: a 140 N test counts as much as a 1500 N one, and a long
0.1 Hz record no more than a short 5 Hz one. The bounds are set from the data's force,
velocity and displacement scales (see :func:`parameter_bounds`), wide enough for the
paper's parameters and for a damper ten times stiffer or softer.

A richer current dependence is optional: ``current_model="saturating"`` replaces I by
the effective current I_sat tanh(I / I_sat) (the coil's field saturates, paper §2.2.1 notes
it above 1.6 A), with I_sat fitted as an eighth parameter. The plain, linear model stays
the default, because it is the one the config and the inverse model describe.
"""

from __future__ import annotations

import fnmatch
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from seatctl.config import DamperConfig, build_section
from seatctl.errors import UsageError
from seatctl.identify.datasets import FORCE_FLOOR_N, VELOCITY_FLOOR_M_S, ForceTest
from seatctl.kernels.model.damper import DamperParams, damper_force_array

#: The fitted parameters, in :class:`DamperParams` order.
PARAM_NAMES: tuple[str, ...] = ("b1", "k1", "b2", "k2", "alpha3", "k", "f0")

CURRENT_MODELS: tuple[str, ...] = ("linear", "saturating")

#: Starts whose cost is within this fraction of the best are counted as agreeing.
AGREE_RTOL = 1e-4


class FitScores:
    """Median and worst NRMSE of a fit's ``nrmse`` and ``holdout_nrmse`` (test name ->
    NRMSE), shared by the damper and the spring fit results."""

    __slots__ = ()
    nrmse: Mapping[str, float]
    holdout_nrmse: Mapping[str, float]

    @property
    def median_nrmse(self) -> float:
        """Median NRMSE of the fitted tests."""
        return median_of(self.nrmse)

    @property
    def max_nrmse(self) -> float:
        """Worst NRMSE of the fitted tests."""
        return max_of(self.nrmse)

    @property
    def holdout_median_nrmse(self) -> float:
        """Median NRMSE of the held-out tests (NaN when none were held out)."""
        return median_of(self.holdout_nrmse)

    @property
    def holdout_max_nrmse(self) -> float:
        """Worst NRMSE of the held-out tests (NaN when none were held out)."""
        return max_of(self.holdout_nrmse)


@dataclass(frozen=True, slots=True)
class DamperFit(FitScores):
    """Result of :func:`fit_damper`.

    Attributes
    ----------
    params
        Fitted damper parameters (``guard`` copied from the config it started from).
    nrmse
        Test name -> NRMSE (r.m.s. error / peak-to-peak measured force) of the fitted tests.
    holdout_nrmse
        The same for the tests kept out of the fit.
    current_model
        ``"linear"`` (the config's model) or ``"saturating"``.
    i_sat_a
        Saturation current [A] of the saturating model, else ``None``.
    cost
        Sum of the fitted tests' squared NRMSE at the optimum.
    start_costs
        Final cost from each start, in the order tried.
    n_starts_agreeing
        Starts that ended within ``AGREE_RTOL`` of the best cost (evidence of a global fit).
    n_samples
        Samples in the fit.
    wall_s
        Wall time of the optimisation [s].
    bounds
        Parameter name -> (lower, upper) bound used.
    notes
        Caveats a user should read (a parameter that could not be identified, ...).
    """

    params: DamperParams
    nrmse: Mapping[str, float]
    holdout_nrmse: Mapping[str, float]
    current_model: str
    i_sat_a: float | None
    cost: float
    start_costs: tuple[float, ...]
    n_starts_agreeing: int
    n_samples: int
    wall_s: float
    bounds: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    notes: tuple[str, ...] = ()

    def parameters(self) -> dict[str, float]:
        """The fitted parameters by name (``b1`` ... ``f0``)."""
        return {name: float(getattr(self.params, name)) for name in PARAM_NAMES}

    def to_config(self) -> DamperConfig:
        """The fit as a ``plant.damper`` config section (the linear model's keys)."""
        values = {**self.parameters(), "inverse_guard": self.params.guard}
        return build_section(DamperConfig, values, "plant.damper")

    def predict(self, test: ForceTest) -> NDArray[np.float64]:
        """The fitted model's force [N] along a test's measured motion and current."""
        return model_force(self.params, test.current_a, test.x_m, test.v_m_s, self.i_sat_a)


def effective_current(current_a: NDArray[np.float64], i_sat_a: float | None) -> NDArray[np.float64]:
    """Current seen by the linear-in-I law: I itself, or I_sat tanh(I / I_sat)."""
    if i_sat_a is None:
        return current_a
    return np.asarray(i_sat_a * np.tanh(current_a / i_sat_a))


def model_force(
    params: DamperParams,
    current_a: NDArray[np.float64],
    x_m: NDArray[np.float64],
    v_m_s: NDArray[np.float64],
    i_sat_a: float | None = None,
) -> NDArray[np.float64]:
    """Damper force [N] of the (optionally saturating) model through the shared kernel."""
    return damper_force_array(effective_current(current_a, i_sat_a), x_m, v_m_s, params)


def median_of(values: Mapping[str, float]) -> float:
    """Median of per-test figures (NaN when there are none)."""
    return float(np.median(list(values.values()))) if values else math.nan


def max_of(values: Mapping[str, float]) -> float:
    """Largest per-test figure (NaN when there are none)."""
    return float(max(values.values())) if values else math.nan


def nrmse(fitted_n: NDArray[np.float64], measured_n: NDArray[np.float64]) -> float:
    """R.m.s. error divided by the measured peak-to-peak force."""
    return float(np.sqrt(np.mean((fitted_n - measured_n) ** 2)) / np.ptp(measured_n))


def split_holdout(
    tests: Sequence[ForceTest], patterns: Sequence[str]
) -> tuple[list[ForceTest], list[ForceTest]]:
    """Split tests into (fit, held out) by glob patterns on their file names.

    Raises
    ------
    UsageError
        A pattern matches no test, or nothing is left to fit.
    """

    def matches(test: ForceTest, pattern: str) -> bool:
        return fnmatch.fnmatchcase(test.name, pattern) or fnmatch.fnmatchcase(
            test.path.rsplit("/", 1)[-1], pattern
        )

    for pattern in patterns:
        if not any(matches(t, pattern) for t in tests):
            raise UsageError(f"--hold-out '{pattern}' matches none of the {len(tests)} tests")
    held = [t for t in tests if any(matches(t, p) for p in patterns)]
    fit = [t for t in tests if t not in held]
    if not fit:
        raise UsageError("the --hold-out patterns leave no test to fit")
    return fit, held


def parameter_bounds(
    tests: Sequence[ForceTest], current_model: str = "linear"
) -> dict[str, tuple[float, float]]:
    """Bounds of every fitted parameter, from the data's scales.

    With F, V, X, I the largest |force|, |velocity|, |displacement| and current in the
    tests: b1 in [0, 2F]; k1 in [0, 4F/I]; b2 in [0, 20F/V]; k2 in [0, 40F/(V I)];
    alpha3 in [0.1/V, 1000/V] (the tanh from nearly linear to a sharp step over the
    tested velocities); k in [0, 100 V/X] (k x from negligible to dominating v);
    f0 in [-F/2, F/2]; the saturating model's I_sat in [I/20, 100 I].
    """
    force = max(float(np.max(np.abs(t.force_n))) for t in tests)
    vel = max(float(np.max(np.abs(t.v_m_s))) for t in tests)
    disp = max(float(np.max(np.abs(t.x_m))) for t in tests)
    cur = max(float(np.max(np.abs(t.current_a))) for t in tests)
    if not vel > VELOCITY_FLOOR_M_S or not force > FORCE_FLOOR_N:
        raise UsageError("the tests have no motion or no force; nothing to fit")
    # Floors keep the bounds finite: below a milliampere the current is noise (and a
    # division by 1e-300 A would overflow), below a micrometre the stroke is.
    cur = cur if cur > 1e-3 else 1.0
    disp = disp if disp > 1e-6 else vel
    bounds = {
        "b1": (0.0, 2.0 * force),
        "k1": (0.0, 4.0 * force / cur),
        "b2": (0.0, 20.0 * force / vel),
        "k2": (0.0, 40.0 * force / (vel * cur)),
        "alpha3": (0.1 / vel, 1000.0 / vel),
        "k": (0.0, 100.0 * vel / disp),
        "f0": (-0.5 * force, 0.5 * force),
    }
    if current_model == "saturating":
        bounds["i_sat"] = (cur / 20.0, 100.0 * cur)
    return bounds


def _guess(
    tests: Sequence[ForceTest], bounds: Mapping[str, tuple[float, float]]
) -> dict[str, float]:
    # A start from the data: tanh saturating at a tenth of the peak velocity, half the
    # force carried by the tanh and half by the viscous term, split evenly over current.
    force = max(float(np.max(np.abs(t.force_n))) for t in tests)
    vel = max(float(np.max(np.abs(t.v_m_s))) for t in tests)
    cur = max(float(np.max(np.abs(t.current_a))) for t in tests) or 1.0
    guess = {
        "b1": 0.25 * force,
        "k1": 0.25 * force / cur,
        "b2": 0.25 * force / vel,
        "k2": 0.25 * force / (vel * cur),
        "alpha3": 10.0 / vel,
        "k": 0.0,
        "f0": 0.0,
    }
    if "i_sat" in bounds:
        guess["i_sat"] = 2.0 * cur
    return guess


def _random_start(
    rng: np.random.Generator, bounds: Mapping[str, tuple[float, float]]
) -> dict[str, float]:
    start: dict[str, float] = {}
    for name, (lo, hi) in bounds.items():
        if name == "f0":
            start[name] = float(rng.uniform(0.1 * lo, 0.1 * hi))
        else:
            # Log-uniform: the scales are unknown to within decades.
            low = lo if lo > 0.0 else hi * 1e-3
            start[name] = float(math.exp(rng.uniform(math.log(low), math.log(hi))))
    return start


def fit_damper(
    tests: Sequence[ForceTest],
    *,
    holdout: Sequence[str] = (),
    n_starts: int = 6,
    seed: int = 0,
    current_model: str = "linear",
    base: DamperConfig | None = None,
    include_guess: bool = True,
    on_start_done: Callable[[], None] | None = None,
) -> DamperFit:
    """Fit the hyperbolic-tangent damper model to all the tests at once.

    Parameters
    ----------
    tests
        Force tests with current, displacement, velocity and force.
    holdout
        Glob patterns on file names; matching tests are not fitted, only scored.
    n_starts
        Number of least-squares starts: the data-scaled guess, then random ones.
    seed
        Seed of the random starts.
    current_model
        ``"linear"`` (paper eq. 6-7, default) or ``"saturating"``.
    base
        Config whose ``inverse_guard`` the result carries (default: the defaults).
    include_guess
        Make the first start the data-scaled guess (False: every start is random, to
        show that the result does not depend on where the search begins).
    on_start_done
        Called after each start (a progress bar's ``update``).

    Returns
    -------
    DamperFit

    Raises
    ------
    UsageError
        No tests, a bad option, a hold-out pattern matching nothing.
    """
    if not tests:
        raise UsageError("no tests to fit")
    if current_model not in CURRENT_MODELS:
        raise UsageError(
            f"unknown current model '{current_model}' (allowed: {', '.join(CURRENT_MODELS)})"
        )
    if n_starts < 1:
        raise UsageError("n_starts must be at least 1")
    base = base or DamperConfig()
    fit_tests, held_tests = split_holdout(tests, holdout)
    bounds = parameter_bounds(fit_tests, current_model)
    notes: list[str] = []
    names = list(bounds)
    current = np.concatenate([t.current_a for t in fit_tests])
    spread_a = float(np.ptp(current))
    if spread_a < max(1e-3, 0.05 * float(np.max(np.abs(current)))):
        # One current level cannot separate k1 I from b1 (nor k2 I from b2): hold the
        # per-ampere terms at zero so b1, b2 carry the whole force at that current.
        names = [n for n in names if n not in ("k1", "k2", "i_sat")]
        notes.append(
            f"all fitted tests are at {float(np.median(current)):g} A: k1 and k2 cannot be "
            "identified and are 0; b1 and b2 describe the damper at that current only"
        )
    x = np.concatenate([t.x_m for t in fit_tests])
    v = np.concatenate([t.v_m_s for t in fit_tests])
    force = np.concatenate([t.force_n for t in fit_tests])
    weight = np.concatenate(
        [np.full(t.n_samples, 1.0 / (t.force_pp_n * math.sqrt(t.n_samples))) for t in fit_tests]
    )
    lo = np.array([bounds[n][0] for n in names])
    hi = np.array([bounds[n][1] for n in names])

    def unpack(theta: NDArray[np.float64]) -> tuple[DamperParams, float | None]:
        values = dict.fromkeys(PARAM_NAMES, 0.0)
        values.update(zip(names, (float(t) for t in theta), strict=True))
        params = DamperParams(**{n: values[n] for n in PARAM_NAMES}, guard=base.inverse_guard)
        i_sat = values.get("i_sat") if current_model == "saturating" else None
        return params, (i_sat if i_sat else None)

    def residual(theta: NDArray[np.float64]) -> NDArray[np.float64]:
        params, i_sat = unpack(theta)
        return (model_force(params, current, x, v, i_sat) - force) * weight

    rng = np.random.default_rng(seed)
    starts = [_random_start(rng, bounds) for _ in range(n_starts)]
    if include_guess:
        starts[0] = _guess(fit_tests, bounds)
    t0 = time.perf_counter()
    best = None
    costs: list[float] = []
    for start in starts:
        theta0 = np.clip([start[n] for n in names], lo, hi)
        try:
            result = least_squares(residual, theta0, bounds=(lo, hi), method="trf", x_scale="jac")
        except ValueError as exc:
            # scipy refuses non-finite residuals; the loaders' limits should make that
            # impossible, so this names the data rather than showing scipy's traceback.
            files = ", ".join(t.path for t in fit_tests)
            raise UsageError(f"the damper fit cannot use these tests ({exc}): {files}") from exc
        cost = 2.0 * float(result.cost)  # scipy's cost is half the sum of squares
        costs.append(cost)
        if best is None or cost < 2.0 * float(best.cost):
            best = result
        if on_start_done is not None:
            on_start_done()
    wall_s = time.perf_counter() - t0
    assert best is not None  # n_starts >= 1
    params, i_sat = unpack(best.x)
    best_cost = 2.0 * float(best.cost)
    agreeing = sum(c <= best_cost * (1.0 + AGREE_RTOL) + 1e-15 for c in costs)

    for name, value in zip(names, best.x, strict=True):
        low, high = bounds[name]
        tol = 1e-6 * (high - low)
        # A zero lower bound is physics (no negative friction or viscosity); any other
        # bound reached means the data wanted more room than the bounds gave.
        if high - value < tol or (low != 0.0 and value - low < tol):
            notes.append(f"{name} = {value:.6g} sits on its bound [{low:.6g}, {high:.6g}]")
    fitted = {
        t.name: nrmse(model_force(params, t.current_a, t.x_m, t.v_m_s, i_sat), t.force_n)
        for t in fit_tests
    }
    held = {
        t.name: nrmse(model_force(params, t.current_a, t.x_m, t.v_m_s, i_sat), t.force_n)
        for t in held_tests
    }
    return DamperFit(
        params=params,
        nrmse=fitted,
        holdout_nrmse=held,
        current_model=current_model,
        i_sat_a=i_sat,
        cost=best_cost,
        start_costs=tuple(costs),
        n_starts_agreeing=int(agreeing),
        n_samples=int(force.shape[0]),
        wall_s=wall_s,
        bounds=bounds,
        notes=tuple(notes),
    )
