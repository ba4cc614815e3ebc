"""Scissor-seat kinematics: vertical-equivalent force ratios (paper eq. 2-3, Table 1)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from seatctl.config import GeometryConfig


@dataclass(frozen=True, slots=True)
class ForceRatios:
    """Ratios between axial element forces and the vertical force on the seat.

    ``r_s`` maps the air spring's axial force to vertical force (and vertical relative
    motion to axial spring motion); ``r_d`` does the same for the damper.
    """

    r_s: float
    r_d: float


def force_ratios(geometry: GeometryConfig) -> ForceRatios:
    """Vertical-equivalent ratios of the spring and the damper.

    r_s = l_BF (mu sin a + cos a) sin(a + b + theta_g) / (l_BC cos^2 a),
    r_d = l_BE (mu sin a + cos a) sin(a + g + phi) / (l_BC cos^2 a)
    (paper eq. 2-3 with sin b cos(a+t) + cos b sin(a+t) = sin(a+b+t); docs/design.md 4.1).

    Parameters
    ----------
    geometry
        Lever lengths [m], angles [deg] and roller friction coefficient.

    Returns
    -------
    ForceRatios
        Dimensionless r_s and r_d.
    """
    a = math.radians(geometry.alpha_deg)
    b = math.radians(geometry.beta_deg)
    g = math.radians(geometry.gamma_deg)
    tg = math.radians(geometry.theta_g_deg)
    ph = math.radians(geometry.phi_deg)
    lever = (geometry.mu * math.sin(a) + math.cos(a)) / (geometry.l_bc_m * math.cos(a) ** 2)
    r_s = geometry.l_bf_m * lever * math.sin(a + b + tg)
    r_d = geometry.l_be_m * lever * math.sin(a + g + ph)
    return ForceRatios(r_s=r_s, r_d=r_d)
