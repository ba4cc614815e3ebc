"""The seat plant: equation of motion, actuator delay and lag, RK4 per tick (docs/design.md 4.4).

State ``[q, qd, i_a]``: relative displacement [m], relative velocity [m/s] and the current
the damper actually has [A]. The commanded current is held for a whole tick, reaches the
coil after the transport delay tau_p, then follows a first-order lag tau_mr. The base
motion is given per tick and interpolated linearly inside a tick.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from seatctl.config import PlantConfig
from seatctl.kernels.jit import kernel
from seatctl.kernels.layout import declare_layout
from seatctl.kernels.model.damper import DamperParams, damper_force, damper_params
from seatctl.kernels.model.geometry import force_ratios
from seatctl.kernels.model.spring import SpringParams, spring_force, spring_params

#: The plant state vector: relative displacement and velocity, the damper's actual current.
STATE = declare_layout("plant state", ("q", 1), ("qd", 1), ("i_actual", 1))
Q = STATE["q"]
QD = STATE["qd"]
IA = STATE["i_actual"]
STATE_SIZE = STATE.size


class PlantParams(NamedTuple):
    """Everything the plant kernels need, as one immutable value."""

    mass_kg: float
    r_s: float
    r_d: float
    spring: SpringParams
    damper: DamperParams
    lag_s: float
    delay_ticks: float
    period_s: float
    substeps: int


def plant_params(config: PlantConfig, period_s: float) -> PlantParams:
    """Kernel parameters from the plant config and the control period."""
    ratios = force_ratios(config.geometry)
    return PlantParams(
        mass_kg=config.mass_kg,
        r_s=ratios.r_s,
        r_d=ratios.r_d,
        spring=spring_params(config.spring),
        damper=damper_params(config.damper),
        lag_s=config.current_lag_s,
        delay_ticks=config.delay_s / period_s,
        period_s=period_s,
        substeps=config.substeps,
    )


def command_history_size(p: PlantParams) -> int:
    """Length of the ring buffer that holds enough past commands for the delay."""
    return int(math.floor(p.delay_ticks + 1e-9)) + 3


@kernel
def suspension_force(q: float, qd: float, current_a: float, p: PlantParams) -> float:
    """Vertical force of spring and damper on the seat [N] (positive pushes the seat up).

    M x'' = -r_s F_s(r_s q, r_s q') - r_d F_d(I, r_d q, r_d q') (docs/design.md 4.4).
    """
    f_s = spring_force(p.r_s * q, p.r_s * qd, p.spring)
    f_d = damper_force(current_a, p.r_d * q, p.r_d * qd, p.damper)
    return -(p.r_s * f_s + p.r_d * f_d)


@kernel
def delayed_command(
    history: NDArray[np.float64], tick: int, fraction: float, p: PlantParams
) -> float:
    """The commanded current as the coil driver sees it at ``tick + fraction``.

    Commands are zero-order held per tick, so the delayed signal is the command issued
    at ``floor(tick + fraction - delay_ticks)``; before the first command it is 0 A.
    """
    index = int(math.floor(tick + fraction - p.delay_ticks + 1e-9))
    if index < 0:
        return 0.0
    return history[index % history.shape[0]]


@kernel
def _derivatives(
    q: float, qd: float, ia: float, zdd: float, i_delayed: float, p: PlantParams
) -> tuple[float, float, float]:
    current = ia if p.lag_s > 0.0 else i_delayed
    qdd = suspension_force(q, qd, current, p) / p.mass_kg - zdd
    dia = (i_delayed - ia) / p.lag_s if p.lag_s > 0.0 else 0.0
    return qd, qdd, dia


@kernel
def plant_step(
    state: NDArray[np.float64],
    history: NDArray[np.float64],
    tick: int,
    command_a: float,
    zdd_start: float,
    zdd_end: float,
    p: PlantParams,
) -> None:
    """Advance the plant from tick ``tick`` to ``tick + 1`` with fixed-step RK4.

    Parameters
    ----------
    state
        ``[q, qd, i_a]``, updated in place.
    history
        Ring buffer of commanded currents; ``command_a`` is stored at ``tick``.
    tick
        Index of the tick being integrated.
    command_a
        Current commanded for this tick [A] (after the watchdog).
    zdd_start, zdd_end
        Base acceleration [m/s^2] at the start and end of the tick.
    p
        Plant parameters.
    """
    history[tick % history.shape[0]] = command_a
    n = p.substeps
    h = p.period_s / n
    q, qd, ia = state[Q], state[QD], state[IA]
    # A delay of whole ticks (the usual case) switches the command only at tick edges.
    whole = abs(p.delay_ticks - math.floor(p.delay_ticks + 0.5)) < 1e-9
    u_tick = delayed_command(history, tick, 0.5, p)
    for j in range(n):
        f0 = j / n
        fm = (j + 0.5) / n
        f1 = (j + 1.0) / n
        za = zdd_start + (zdd_end - zdd_start) * f0
        zm = zdd_start + (zdd_end - zdd_start) * fm
        zb = zdd_start + (zdd_end - zdd_start) * f1
        if whole:
            ua = um = ub = u_tick
        else:
            ua = delayed_command(history, tick, f0, p)
            um = delayed_command(history, tick, fm, p)
            ub = delayed_command(history, tick, f1, p)
        k1q, k1v, k1i = _derivatives(q, qd, ia, za, ua, p)
        k2q, k2v, k2i = _derivatives(
            q + 0.5 * h * k1q, qd + 0.5 * h * k1v, ia + 0.5 * h * k1i, zm, um, p
        )
        k3q, k3v, k3i = _derivatives(
            q + 0.5 * h * k2q, qd + 0.5 * h * k2v, ia + 0.5 * h * k2i, zm, um, p
        )
        k4q, k4v, k4i = _derivatives(q + h * k3q, qd + h * k3v, ia + h * k3i, zb, ub, p)
        q += h / 6.0 * (k1q + 2.0 * k2q + 2.0 * k3q + k4q)
        qd += h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
        ia += h / 6.0 * (k1i + 2.0 * k2i + 2.0 * k3i + k4i)
    if not p.lag_s > 0.0:
        # Without a lag the actual current is the delayed command itself, as held over the
        # tick just integrated (the left limit at its end).
        ia = delayed_command(history, tick, 1.0 - 1e-6, p)
    state[Q], state[QD], state[IA] = q, qd, ia


@kernel
def actual_current(
    state: NDArray[np.float64], history: NDArray[np.float64], tick: int, p: PlantParams
) -> float:
    """Current in the coil at the start of ``tick`` [A] (just before its command lands)."""
    if p.lag_s > 0.0:
        return state[IA]
    return delayed_command(history, tick, -1e-6, p)


@kernel
def seat_acceleration(
    state: NDArray[np.float64], history: NDArray[np.float64], tick: int, p: PlantParams
) -> float:
    """Absolute seat acceleration x'' = q'' + z'' = F / M at the start of ``tick`` [m/s^2]."""
    current = actual_current(state, history, tick, p)
    return suspension_force(state[Q], state[QD], current, p) / p.mass_kg
