"""Reference model: the seat trajectory ABC tracks (paper 3.1, eq. 17-21; docs/design.md 5).

States ``[x1r, y1, y2, J2]``; inputs base displacement z and velocity z'.
q_r = x1r - z; y1 is a high-pass of x1r (cut-off eps1, rising with |q_r| so the seat
follows the base more as the stroke is used), y2 a low-pass of q_r (cut-off eps2,
falling with |q_r|). The internal dynamics J1' = -d1 J1 + J2, J2' = -d2 J2 - J1 with
J1 = y1 + y2 drive HP(x1r) + LP(q_r) to zero, which with constant cut-offs gives
X1r/Z = eps2 (s + eps1) / (s^2 + 2 eps2 s + eps1 eps2).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from seatctl.config import ControllerConfig
from seatctl.kernels.jit import kernel
from seatctl.kernels.layout import declare_layout

_STATE = declare_layout("reference model state", ("x1r", 1), ("y1", 1), ("y2", 1), ("j2", 1))
X1R = _STATE["x1r"]
Y1 = _STATE["y1"]
Y2 = _STATE["y2"]
J2 = _STATE["j2"]
STATE_SIZE = _STATE.size


class ReferenceParams(NamedTuple):
    """Reference-model parameters (lengths [m], rates [1/s], cut-offs [rad/s])."""

    l1: float
    l2: float
    n1: float
    n2: float
    d1: float
    d2: float
    c1: float
    c2: float
    eps10: float
    eps20: float


def reference_params(config: ControllerConfig) -> ReferenceParams:
    """Kernel parameters from the controller config (cut-offs given in Hz there)."""
    return ReferenceParams(
        config.l1,
        config.l2,
        config.n1,
        config.n2,
        config.d1,
        config.d2,
        config.c1,
        config.c2,
        2.0 * math.pi * config.eps10_hz,
        2.0 * math.pi * config.eps20_hz,
    )


@kernel
def _shape(q: float, dead: float, scale: float) -> tuple[float, float]:
    # f(q) = ((|q| - dead)/scale)^3 beyond the dead band, and its derivative df/dq.
    excess = abs(q) - dead
    if excess <= 0.0:
        return 0.0, 0.0
    u = excess / scale
    sign = 1.0 if q >= 0.0 else -1.0
    return u * u * u, 3.0 * u * u * sign / scale


@kernel
def _cutoffs(q_r: float, p: ReferenceParams) -> tuple[float, float, float, float]:
    f1, df1 = _shape(q_r, p.l1, p.l2)
    f2, df2 = _shape(q_r, p.n1, p.n2)
    eps1 = p.eps10 + p.c1 * f1
    deps1 = p.c1 * df1
    eps2 = p.eps20 - p.c2 * f2
    deps2 = -p.c2 * df2
    floor = 0.1 * p.eps20
    if eps2 < floor:
        eps2 = floor
        deps2 = 0.0
    return eps1, deps1, eps2, deps2


@kernel
def _rates(
    x1r: float, y1: float, y2: float, j2: float, z: float, zd: float, p: ReferenceParams
) -> tuple[float, float, float, float, float, float]:
    """State derivatives, plus x2r and x2r' (the reference velocity and acceleration)."""
    q_r = x1r - z
    eps1, deps1, eps2, deps2 = _cutoffs(q_r, p)
    j1 = y1 + y2
    x2rd = -p.d1 * j1 + eps1 * y1 - eps2 * (q_r - y2)
    x2r = j2 + x2rd
    dy1 = x2r - eps1 * y1
    dy2 = eps2 * (q_r - y2)
    dj2 = -p.d2 * j2 - j1
    # Chain rule for x2rd' with the cut-offs' own rates (docs/design.md 5).
    dq_r = x2r - zd
    dj1 = j2 - p.d1 * j1
    deps1_dt = deps1 * dq_r
    deps2_dt = deps2 * dq_r
    dx2rd = -p.d1 * dj1 + deps1_dt * y1 + eps1 * dy1 - deps2_dt * (q_r - y2) - eps2 * (dq_r - dy2)
    dx2r = dj2 + dx2rd
    return x2r, dy1, dy2, dj2, x2r, dx2r


@kernel
def reference_outputs(
    state: NDArray[np.float64], z: float, zd: float, p: ReferenceParams
) -> tuple[float, float, float]:
    """Reference displacement x1r [m], velocity x2r [m/s] and acceleration x2r' [m/s^2]."""
    x2r, _, _, _, _, dx2r = _rates(state[X1R], state[Y1], state[Y2], state[J2], z, zd, p)
    return state[X1R], x2r, dx2r


@kernel
def reference_advance(
    state: NDArray[np.float64], z: float, zd: float, p: ReferenceParams, dt: float
) -> None:
    """Advance the reference model one control period with RK4, inputs held."""
    s0, s1, s2, s3 = state[X1R], state[Y1], state[Y2], state[J2]
    a0, a1, a2, a3, _, _ = _rates(s0, s1, s2, s3, z, zd, p)
    b0, b1, b2, b3, _, _ = _rates(
        s0 + 0.5 * dt * a0, s1 + 0.5 * dt * a1, s2 + 0.5 * dt * a2, s3 + 0.5 * dt * a3, z, zd, p
    )
    c0, c1, c2, c3, _, _ = _rates(
        s0 + 0.5 * dt * b0, s1 + 0.5 * dt * b1, s2 + 0.5 * dt * b2, s3 + 0.5 * dt * b3, z, zd, p
    )
    e0, e1, e2, e3, _, _ = _rates(s0 + dt * c0, s1 + dt * c1, s2 + dt * c2, s3 + dt * c3, z, zd, p)
    state[X1R] = s0 + dt / 6.0 * (a0 + 2.0 * b0 + 2.0 * c0 + e0)
    state[Y1] = s1 + dt / 6.0 * (a1 + 2.0 * b1 + 2.0 * c1 + e1)
    state[Y2] = s2 + dt / 6.0 * (a2 + 2.0 * b2 + 2.0 * c2 + e2)
    state[J2] = s3 + dt / 6.0 * (a3 + 2.0 * b3 + 2.0 * c3 + e3)
