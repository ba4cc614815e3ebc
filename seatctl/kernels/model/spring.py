"""Air spring: modified Kelvin-Voigt model, axial (paper eq. 9; docs/design.md 4.2)."""

from __future__ import annotations

from typing import NamedTuple

from seatctl.config import SpringConfig
from seatctl.kernels.jit import kernel


class SpringParams(NamedTuple):
    """Axial stiffness terms [N/m, N/m^2, N/m^3] and damping [N s/m]."""

    k1: float
    k2: float
    k3: float
    c_r: float


def spring_params(config: SpringConfig) -> SpringParams:
    """Kernel parameters from the config section."""
    return SpringParams(config.k1_n_m, config.k2_n_m2, config.k3_n_m3, config.c_r_ns_m)


@kernel
def spring_force(x_s: float, v_s: float, p: SpringParams) -> float:
    """Axial air-spring force about static equilibrium.

    F_s = K1 x_s + K2 x_s^2 + K3 x_s^3 + C_r v_s (paper eq. 9). The preload K4 balances
    the static weight and is left out of the dynamics.

    Parameters
    ----------
    x_s
        Axial deflection [m].
    v_s
        Axial velocity [m/s].
    p
        Spring parameters.

    Returns
    -------
    float
        Force [N], positive resisting compression-positive motion.
    """
    return p.k1 * x_s + p.k2 * x_s * x_s + p.k3 * x_s * x_s * x_s + p.c_r * v_s
