"""Fit the air spring's modified Kelvin-Voigt model to force tests (paper §2.2.2, eq. 9).

F = K1 x + K2 x^2 + K3 x^3 + K4 + C_r v is linear in its five parameters, so ordinary
linear least squares finds the global optimum in one step. As for the damper, each
test's rows are weighted by 1 / (peak-to-peak force x sqrt(samples)), so the fit
minimises the sum of the tests' squared NRMSE. Predictions go through
:func:`seatctl.kernels.model.spring.spring_force` (the one implementation of the spring law) plus
the preload K4, which the dynamics leave out.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from seatctl.config import SpringConfig, build_section
from seatctl.errors import UsageError
from seatctl.identify.damper_fit import FitScores, nrmse, split_holdout
from seatctl.identify.datasets import ForceTest
from seatctl.kernels.model.spring import SpringParams, spring_force

#: Config keys of the fitted parameters, in design-matrix order.
SPRING_KEYS: tuple[str, ...] = ("k1_n_m", "k2_n_m2", "k3_n_m3", "k4_n", "c_r_ns_m")


#: Worst NRMSE above which a spring fit carries a note that the model fits poorly.
NRMSE_NOTE_ABOVE = 0.15


@dataclass(frozen=True, slots=True)
class SpringFit(FitScores):
    """Result of :func:`fit_spring`.

    Attributes
    ----------
    params
        K1 [N/m], K2 [N/m^2], K3 [N/m^3], C_r [N s/m] as the model's kernel parameters.
    k4_n
        Preload K4 [N].
    nrmse, holdout_nrmse
        Test name -> NRMSE of the fitted and of the held-out tests.
    n_samples
        Samples in the fit.
    notes
        Caveats a user should read (damper tests fitted as a spring, a poor fit).
    """

    params: SpringParams
    k4_n: float
    nrmse: Mapping[str, float]
    holdout_nrmse: Mapping[str, float]
    n_samples: int
    notes: tuple[str, ...] = ()

    def parameters(self) -> dict[str, float]:
        """The fitted parameters under their config keys."""
        return {
            "k1_n_m": self.params.k1,
            "k2_n_m2": self.params.k2,
            "k3_n_m3": self.params.k3,
            "k4_n": self.k4_n,
            "c_r_ns_m": self.params.c_r,
        }

    def to_config(self) -> SpringConfig:
        """The fit as a ``plant.spring`` config section."""
        return build_section(SpringConfig, self.parameters(), "plant.spring")

    def predict(self, test: ForceTest) -> NDArray[np.float64]:
        """The fitted model's force [N] (preload included) along a test's motion."""
        return predict_spring(self.params, self.k4_n, test.x_m, test.v_m_s)


def predict_spring(
    params: SpringParams, k4_n: float, x_m: NDArray[np.float64], v_m_s: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Spring force [N] including the preload, through the shared spring kernel."""
    out = np.empty(x_m.shape[0], dtype=np.float64)
    for j in range(out.shape[0]):
        out[j] = spring_force(float(x_m[j]), float(v_m_s[j]), params) + k4_n
    return out


def fit_spring(tests: Sequence[ForceTest], *, holdout: Sequence[str] = ()) -> SpringFit:
    """Fit K1...K4 and C_r to all the tests at once (weighted linear least squares).

    Parameters
    ----------
    tests
        Force-displacement tests (current ignored).
    holdout
        Glob patterns on file names; matching tests are only scored.

    Returns
    -------
    SpringFit

    Raises
    ------
    UsageError
        No tests, or the tests cannot determine five parameters.
    """
    if not tests:
        raise UsageError("no tests to fit")
    fit_tests, held_tests = split_holdout(tests, holdout)
    rows = []
    targets = []
    for test in fit_tests:
        x, v = test.x_m, test.v_m_s
        weight = 1.0 / (test.force_pp_n * math.sqrt(test.n_samples))
        rows.append(np.column_stack([x, x**2, x**3, np.ones_like(x), v]) * weight)
        targets.append(test.force_n * weight)
    design = np.vstack(rows)
    target = np.concatenate(targets)
    # Column scaling: x^3 is ~1e-6 of x for millimetre strokes; without it the rank
    # test below would call a well-posed problem singular.
    scale = np.max(np.abs(design), axis=0)
    scale[scale == 0.0] = 1.0
    try:
        solution, _, rank, _ = np.linalg.lstsq(design / scale, target, rcond=None)
    except np.linalg.LinAlgError as exc:
        files = ", ".join(t.path for t in fit_tests)
        raise UsageError(f"the spring fit cannot use these tests ({exc}): {files}") from exc
    if rank < design.shape[1] or not np.all(np.isfinite(solution)):
        raise UsageError(
            "the spring tests cannot determine K1..K4 and C_r (need motion over a range of "
            "displacements and velocities)"
        )
    k1, k2, k3, k4, c_r = (float(c) for c in solution / scale)
    params = SpringParams(k1, k2, k3, c_r)
    fitted = {
        t.name: nrmse(predict_spring(params, k4, t.x_m, t.v_m_s), t.force_n) for t in fit_tests
    }
    held = {
        t.name: nrmse(predict_spring(params, k4, t.x_m, t.v_m_s), t.force_n) for t in held_tests
    }
    notes: list[str] = []
    energised = [t.nominal_current_a for t in tests if t.nominal_current_a > 0.0]
    if energised:
        notes.append(
            f"{len(energised)} of {len(tests)} test(s) ran a coil current (up to "
            f"{max(energised):g} A): these look like damper tests; identify spring fits the "
            "air spring alone (use identify damper for MR-damper tests)"
        )
    worst = max(fitted.values(), default=0.0)
    if worst > NRMSE_NOTE_ABOVE:
        notes.append(
            f"worst NRMSE {100 * worst:.1f} % is above {100 * NRMSE_NOTE_ABOVE:.0f} %: the "
            "spring model does not describe these tests well; check that they are air-spring "
            "tests"
        )
    return SpringFit(
        params=params,
        k4_n=k4,
        nrmse=fitted,
        holdout_nrmse=held,
        n_samples=int(target.shape[0]),
        notes=tuple(notes),
    )
