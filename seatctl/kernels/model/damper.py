"""MR damper: hyperbolic-tangent model and its inverse (paper eq. 5-8, 39; docs/design.md 4.3)."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from seatctl.config import DamperConfig
from seatctl.kernels.jit import kernel


class DamperParams(NamedTuple):
    """Parameters of F = (k1 I + b1) tanh(alpha3 n) + (k2 I + b2) n + f0, n = v + k x."""

    b1: float
    k1: float
    b2: float
    k2: float
    alpha3: float
    k: float
    f0: float
    guard: float


def damper_params(config: DamperConfig) -> DamperParams:
    """Kernel parameters from the config section."""
    return DamperParams(
        config.b1,
        config.k1,
        config.b2,
        config.k2,
        config.alpha3,
        config.k,
        config.f0,
        config.inverse_guard,
    )


@kernel
def damper_force(current_a: float, x_d: float, v_d: float, p: DamperParams) -> float:
    """Axial damper force for a coil current and a piston state.

    n = v_d + k x_d, m = tanh(alpha3 n), F = (k1 I + b1) m + (k2 I + b2) n + f0
    (paper eq. 5-7).

    Parameters
    ----------
    current_a
        Coil current [A].
    x_d, v_d
        Axial piston displacement [m] and velocity [m/s].
    p
        Damper parameters.

    Returns
    -------
    float
        Force [N].
    """
    n = v_d + p.k * x_d
    m = math.tanh(p.alpha3 * n)
    return (p.k1 * current_a + p.b1) * m + (p.k2 * current_a + p.b2) * n + p.f0


@kernel
def inverse_current(
    force_n: float, x_d: float, v_d: float, p: DamperParams, i_max_a: float
) -> float:
    """Current that makes the damper produce ``force_n`` (paper eq. 8 and 39).

    I = (F* - b1 m - b2 n - f0) / (k1 m + k2 n), clamped to [0, i_max_a]. Where the
    piston is nearly still the current has almost no authority (the denominator vanishes);
    asking for it there would only amplify noise, so the result is 0 A.

    Parameters
    ----------
    force_n
        Desired axial force [N].
    x_d, v_d
        Axial piston displacement [m] and velocity [m/s].
    p
        Damper parameters (``guard`` is the denominator threshold [N/A]).
    i_max_a
        Upper clamp [A].

    Returns
    -------
    float
        Current [A] in [0, i_max_a]; 0 for a non-finite request.
    """
    n = v_d + p.k * x_d
    m = math.tanh(p.alpha3 * n)
    denom = p.k1 * m + p.k2 * n
    if not abs(denom) >= p.guard:  # also catches NaN
        return 0.0
    current = (force_n - p.b1 * m - p.b2 * n - p.f0) / denom
    if not current > 0.0:  # negative or NaN
        return 0.0
    if current > i_max_a:
        return i_max_a
    return current


@kernel
def _damper_force_loop(
    current: NDArray[np.float64],
    x: NDArray[np.float64],
    v: NDArray[np.float64],
    p: DamperParams,
    out: NDArray[np.float64],
) -> None:
    for j in range(out.shape[0]):
        out[j] = damper_force(current[j], x[j], v[j], p)


def damper_force_array(
    current_a: ArrayLike, x_d: ArrayLike, v_d: ArrayLike, p: DamperParams
) -> NDArray[np.float64]:
    """:func:`damper_force` over arrays (broadcast), for fitting and plotting.

    Parameters
    ----------
    current_a, x_d, v_d
        Current [A], axial displacement [m] and velocity [m/s]; broadcast together.
    p
        Damper parameters.

    Returns
    -------
    numpy.ndarray
        Force [N] with the broadcast shape.
    """
    current, x, v = np.broadcast_arrays(
        np.asarray(current_a, dtype=np.float64),
        np.asarray(x_d, dtype=np.float64),
        np.asarray(v_d, dtype=np.float64),
    )
    out = np.empty(current.shape, dtype=np.float64)
    _damper_force_loop(
        np.ascontiguousarray(current).ravel(),
        np.ascontiguousarray(x).ravel(),
        np.ascontiguousarray(v).ravel(),
        p,
        out.reshape(-1),
    )
    return out
