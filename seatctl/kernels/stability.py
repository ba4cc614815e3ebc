"""Refuse a configuration whose explicit integrators would diverge at its own time step.

Each key has its own range (:mod:`seatctl.config`), but what makes an explicit
integrator blow up is a rate times a step: the reference model (RK4 over one control
period) with its rates d1, d2 and cut-offs eps1, eps2, and the simulated plant (RK4 over
``period_s / substeps``) with its damper, spring and coil lag. A rate too fast for the
step gives NaN within a few ticks, and the watchdog then trips ``nonfinite`` for ever.

Both systems are linearised where they are fastest (the reference model at the corners
of its cut-offs' ranges, eps1 up to :data:`REFERENCE_Q_STROKES` strokes; the plant with
the damper's tanh at its steepest and the top current, the spring at that many strokes),
and every eigenvalue lambda of the linearisation must give RK4 an amplification
|R(lambda h)| <= 1, R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24: the exact linear stability
condition of the integrator the code runs.

Frequencies a discrete filter or detector must resolve are held below the Nyquist
frequency of the control tick.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from seatctl.errors import ConfigError

if TYPE_CHECKING:
    from seatctl.config import Config

#: The reference model's cut-off eps1 grows with the cube of |q_r| beyond l1; it is
#: checked up to this many seat strokes (``watchdog.rel_disp_limit_m``).
REFERENCE_Q_STROKES = 2.0

#: Largest RK4 amplification accepted (1: a mode may not grow).
MAX_AMPLIFICATION = 1.0


def rk4_amplification(z: complex) -> float:
    """|R(z)| of the classical RK4 step for dy/dt = lambda y, z = lambda h."""
    if not abs(z) <= 10.0:
        return math.inf  # far outside the region (|R| > 100); z**4 could overflow
    return abs(1.0 + z + z * z / 2.0 + z**3 / 6.0 + z**4 / 24.0)


def _worst(eigenvalues: NDArray[np.complex128], step_s: float) -> tuple[float, float]:
    """(largest RK4 amplification, largest |lambda|) over ``eigenvalues``."""
    amp = max(rk4_amplification(complex(lam) * step_s) for lam in eigenvalues)
    return amp, float(np.max(np.abs(eigenvalues)))


def _shape(q: float, dead: float, scale: float) -> float:
    excess = abs(q) - dead
    u = excess / scale
    return u * u * u if excess > 0.0 else 0.0  # products overflow to inf, ** would raise


def reference_eigenvalues(config: Config) -> NDArray[np.complex128]:
    """Eigenvalues [1/s] of the reference model (``seatctl.kernels.control.reference``) at the
    corners of its cut-offs' ranges, states (x1r, y1, y2, J2)."""
    c = config.controller
    q = REFERENCE_Q_STROKES * config.watchdog.rel_disp_limit_m
    eps10 = 2.0 * math.pi * c.eps10_hz
    eps20 = 2.0 * math.pi * c.eps20_hz
    out: list[NDArray[np.complex128]] = []
    for eps1 in (eps10, eps10 + c.c1 * _shape(q, c.l1, c.l2)):
        for eps2 in (0.1 * eps20, eps20):
            x2r = [-eps2, eps1 - c.d1, eps2 - c.d1, 1.0]
            a = np.array(
                [
                    x2r,
                    [x2r[0], x2r[1] - eps1, x2r[2], x2r[3]],
                    [eps2, 0.0, -eps2, 0.0],
                    [0.0, -1.0, -1.0, -c.d2],
                ]
            )
            if not np.all(np.isfinite(a)):
                return np.array([complex(math.inf)])
            out.append(np.linalg.eigvals(a).astype(np.complex128))
    return np.concatenate(out)


def plant_eigenvalues(config: Config) -> NDArray[np.complex128]:
    """Eigenvalues [1/s] of the simulated plant linearised where it is fastest.

    M q'' + c q' + k q = 0 with the vertical damping c and stiffness k of the damper at
    its steepest (tanh at n = 0, the top current) and of the spring at
    :data:`REFERENCE_Q_STROKES` strokes, plus the coil lag's -1/tau_mr.
    """
    from seatctl.kernels.model.geometry import force_ratios

    plant = config.plant
    d, s = plant.damper, plant.spring
    ratios = force_ratios(plant.geometry)
    i_top = config.watchdog.i_max_a
    slope = d.alpha3 * abs(d.k1 * i_top + d.b1) + abs(d.k2 * i_top + d.b2)  # dF/dn at n = 0
    x_s = ratios.r_s * REFERENCE_Q_STROKES * config.watchdog.rel_disp_limit_m
    spring_k = abs(s.k1_n_m) + 2.0 * abs(s.k2_n_m2) * x_s + 3.0 * abs(s.k3_n_m3) * x_s * x_s
    damping = ratios.r_d**2 * slope + ratios.r_s**2 * s.c_r_ns_m
    stiffness = ratios.r_d**2 * slope * d.k + ratios.r_s**2 * spring_k
    a = np.array([[0.0, 1.0], [-stiffness / plant.mass_kg, -damping / plant.mass_kg]])
    if not np.all(np.isfinite(a)):
        return np.array([complex(math.inf)])
    lam = np.linalg.eigvals(a).astype(np.complex128)
    if plant.current_lag_s > 0.0:
        lam = np.append(lam, -1.0 / plant.current_lag_s)
    return lam


def spring_min_stiffness_n_m(config: Config) -> tuple[float, float]:
    """Smallest axial stiffness dF/dx = K1 + 2 K2 x + 3 K3 x^2 of the air spring [N/m]
    over :data:`REFERENCE_Q_STROKES` strokes each way, and the axial x [m] where it is."""
    from seatctl.kernels.model.geometry import force_ratios

    s = config.plant.spring
    x_max = force_ratios(config.plant.geometry).r_s * (
        REFERENCE_Q_STROKES * config.watchdog.rel_disp_limit_m
    )
    candidates = [-x_max, x_max]
    if s.k3_n_m3 != 0.0 and abs(s.k2_n_m2 / (3.0 * s.k3_n_m3)) <= x_max:
        candidates.append(-s.k2_n_m2 / (3.0 * s.k3_n_m3))  # the parabola's vertex
    stiffness = [(s.k1_n_m + 2.0 * s.k2_n_m2 * x + 3.0 * s.k3_n_m3 * x * x, x) for x in candidates]
    return min(stiffness)


def check_step_stability(config: Config) -> None:
    """Refuse rates too fast for their integration steps, and frequencies above Nyquist.

    Raises
    ------
    ConfigError
        Naming the key to change, the figure and what is allowed.
    """
    period_s = config.runtime.period_s
    nyquist_hz = 0.5 / period_s
    c, e = config.controller, config.estimator
    for key, value in (
        ("controller.backoff_start_hz", c.backoff_start_hz),
        ("controller.backoff_end_hz", c.backoff_end_hz),
        ("estimator.rel_crossover_hz", e.rel_crossover_hz),
        ("estimator.hp_corner_hz", e.hp_corner_hz),
    ):
        if value > nyquist_hz:
            raise ConfigError(
                key,
                f"{value:g} Hz is above the Nyquist frequency of runtime.period_s = {period_s:g} s",
                f"<= {nyquist_hz:g}",
            )
    for key, gain in (("controller.k1", c.k1), ("controller.k2", c.k2)):
        # The backstepping errors decay at k1 and k2 [1/s]; a sampled loop cannot realise
        # a time constant shorter than its tick, and abcc-paper's force memory turns
        # e2 into e2 + k2 dt (sum of the last tau_c of e2), whose roots leave the unit
        # circle once k2 dt exceeds 1 (Enestrom-Kakeya).
        if gain * period_s > 1.0:
            raise ConfigError(
                key,
                f"{gain:g} 1/s is faster than the loop can realise at runtime.period_s = "
                f"{period_s:g} s (gain x period must be at most 1)",
                f"<= {1.0 / period_s:g}",
            )
    amp, fastest = _worst(reference_eigenvalues(config), period_s)
    if not amp <= MAX_AMPLIFICATION:
        raise ConfigError(
            "controller",
            f"the reference model's fastest rate is {fastest:.4g} 1/s (d1, d2, eps1 up to "
            f"{REFERENCE_Q_STROKES:g} strokes, eps2), too fast for its RK4 step "
            f"runtime.period_s = {period_s:g} s (it would diverge); lower d1, d2, c1, "
            "eps10_hz or eps20_hz, raise l2, or shorten the period",
            f"RK4 amplification <= {MAX_AMPLIFICATION:g}, got {amp:.3g}",
        )
    stiffness, where_m = spring_min_stiffness_n_m(config)
    if stiffness < 0.0:
        # A spring that pushes away from equilibrium throws the seat to its end stop and
        # the simulated plant on to infinity, whatever the step.
        raise ConfigError(
            "plant.spring",
            f"the air spring's stiffness k1_n_m + 2 k2_n_m2 x + 3 k3_n_m3 x^2 is "
            f"{stiffness:.4g} N/m at x = {where_m * 1e3:.3g} mm (axial), inside "
            f"{REFERENCE_Q_STROKES:g} strokes; an air spring is stiff everywhere",
            ">= 0 over the stroke",
        )
    step_s = period_s / config.plant.substeps
    amp, fastest = _worst(plant_eigenvalues(config), step_s)
    if not amp <= MAX_AMPLIFICATION:
        needed = next(
            (
                n
                for n in range(config.plant.substeps, 4097)
                if _worst(plant_eigenvalues(config), period_s / n)[0] <= MAX_AMPLIFICATION
            ),
            None,
        )
        hint = f"raise plant.substeps to {needed}" if needed is not None else "lower them"
        raise ConfigError(
            "plant.substeps",
            f"the simulated plant's fastest rate is about {fastest:.4g} 1/s (damper, spring "
            f"and coil lag at {config.plant.mass_kg:g} kg), too fast for RK4 steps of "
            f"{step_s:.3g} s (it would diverge); {hint}, or check the plant.damper, "
            "plant.spring and plant.current_lag_s values",
            f"RK4 amplification <= {MAX_AMPLIFICATION:g}, got {amp:.3g}",
        )
