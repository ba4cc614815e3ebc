"""The one entry point every caller uses to run a controller, one tick at a time.

``controller_step`` dispatches on the controller kind to the law's kernel; the daemon
calls it through :class:`Controller` once per tick, the simulator's whole-run kernel
calls it directly. Same compiled code, same numbers.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from seatctl.config import Config
from seatctl.config.controllers import REGISTRY
from seatctl.kernels.control.backstepping import backstepping_step
from seatctl.kernels.control.estimator import EST_ACC_BASE, EST_ACC_SEAT, EST_Q, EST_QD
from seatctl.kernels.control.mass_estimate import (
    mass_estimate_command,
    mass_estimate_output_cut,
    mass_estimate_reset,
    mass_estimate_step,
    mass_estimate_value,
)
from seatctl.kernels.control.mpc import (
    mpc_fallback_current,
    mpc_output_cut,
    mpc_reset,
    mpc_step,
)
from seatctl.kernels.control.params import (
    COEF_GATE,
    COEF_GATE_AT,
    COEF_MASS,
    COEF_MASS_AT,
    COEF_MPC,
    COEF_MPC_AT,
    COMP_NONE,
    COMP_PAPER,
    COMP_PREDICTIVE,
    HELD_CURRENT,
    KIND_ABC,
    KIND_ABCC,
    KIND_ABCC_PAPER,
    KIND_MPC,
    KIND_SKYHOOK,
    REC_MASS,
    RECORD_SIZE,
    THETA_HAT,
    ControllerParams,
    controller_params,
    controller_state_size,
)
from seatctl.kernels.control.passive_gate import C_DECIDE_TICKS as GATE_DECIDE_TICKS
from seatctl.kernels.control.passive_gate import C_ENABLED as GATE_ENABLED
from seatctl.kernels.control.passive_gate import C_HIGH_PASS as GATE_WK
from seatctl.kernels.control.passive_gate import COUNT as GATE_COUNT
from seatctl.kernels.control.passive_gate import MS_BASE as GATE_MS_BASE
from seatctl.kernels.control.passive_gate import MS_FREE as GATE_MS_FREE
from seatctl.kernels.control.passive_gate import passive_gate_reset, passive_gate_step
from seatctl.kernels.control.skyhook import skyhook_step
from seatctl.kernels.jit import kernel

#: Kinds whose law carries a seated-mass estimate (the registry's ``estimates_mass``).
_MASS_ESTIMATING_KINDS = frozenset(c.kind for c in REGISTRY if c.estimates_mass)


@kernel
def controller_reset(p: ControllerParams, state: NDArray[np.float64]) -> None:
    """Back to the initial state: reference at rest, theta^ = 1/M_init, empty memory,
    the mass identification at M_init with nothing observed."""
    state[:] = 0.0
    state[THETA_HAT] = p.theta_init
    mass_estimate_reset(p.coef, COEF_MASS, state, int(p.coef[COEF_MASS_AT]))
    passive_gate_reset(state, int(p.coef[COEF_GATE_AT]))
    mpc_reset(p.coef, COEF_MPC, state, int(p.coef[COEF_MPC_AT]))


@kernel
def controller_output_cut(p: ControllerParams, state: NDArray[np.float64]) -> None:
    """The watchdog is holding 0 A: a law that limits its fall from the current it last
    commanded (abcc) must not resume from a current the amplifier no longer carries."""
    if p.kind == KIND_ABCC:
        state[HELD_CURRENT] = 0.0
    if p.kind == KIND_ABCC or p.kind == KIND_MPC:
        mass_estimate_output_cut(p.coef, COEF_MASS, state, int(p.coef[COEF_MASS_AT]))
    if p.kind == KIND_MPC:
        mpc_output_cut(p.coef, COEF_MPC, state, int(p.coef[COEF_MPC_AT]))


@kernel
def controller_step(
    p: ControllerParams,
    state: NDArray[np.float64],
    est: NDArray[np.float64],
    rec: NDArray[np.float64],
) -> float:
    """Commanded current [A] for this tick, before the watchdog.

    Parameters
    ----------
    p
        Controller parameters; ``p.kind`` selects the law.
    state
        The controller's state, updated in place.
    est
        State estimate (see :mod:`seatctl.kernels.control.estimator`).
    rec
        Record vector (desired force, reference states, theta^, ...), written in place.
    """
    if p.kind == KIND_ABC:
        return backstepping_step(p, COMP_NONE, state, est, 0.0, rec)
    if p.kind == KIND_ABCC:
        at = int(p.coef[COEF_MASS_AT])
        mass_kg = mass_estimate_step(
            p.coef, COEF_MASS, p.model, state, at, est[EST_ACC_SEAT], est[EST_Q], est[EST_QD]
        )
        current = backstepping_step(p, COMP_PREDICTIVE, state, est, mass_kg, rec)
        mass_estimate_command(p.coef, COEF_MASS, state, at, current)
        rec[REC_MASS] = mass_kg
        return current
    if p.kind == KIND_ABCC_PAPER:
        return backstepping_step(p, COMP_PAPER, state, est, 0.0, rec)
    rec[:] = 0.0
    if p.kind == KIND_MPC:
        return _mpc_tick(p, state, est, rec)
    if p.kind == KIND_SKYHOOK:
        return skyhook_step(p, est)
    return p.passive_current_a


@kernel
def _mpc_tick(
    p: ControllerParams,
    state: NDArray[np.float64],
    est: NDArray[np.float64],
    rec: NDArray[np.float64],
) -> float:
    # The predictive law with the seated mass identified and, as its fallback, the free
    # or the held seat, whichever the passive gate's model of the free seat finds better
    # (its mean squares, not its ramp: see mpc_fallback_current).
    at = int(p.coef[COEF_MASS_AT])
    mass_kg = mass_estimate_step(
        p.coef, COEF_MASS, p.model, state, at, est[EST_ACC_SEAT], est[EST_Q], est[EST_QD]
    )
    gate_at = int(p.coef[COEF_GATE_AT])
    passive_gate_step(p.coef, COEF_GATE, p.model, state, gate_at, est[EST_ACC_BASE], mass_kg)
    mpc_at = int(p.coef[COEF_MPC_AT])
    fallback_a = mpc_fallback_current(
        state,
        mpc_at,
        state[gate_at + GATE_MS_FREE],
        state[gate_at + GATE_MS_BASE],
        p.coef[COEF_GATE + GATE_ENABLED] != 0.0
        and state[gate_at + GATE_COUNT] >= p.coef[COEF_GATE + GATE_DECIDE_TICKS],
        p.i_max_a,
    )
    current = mpc_step(
        p.coef,
        COEF_MPC,
        COEF_GATE + GATE_WK,
        p.model,
        state,
        mpc_at,
        est[EST_ACC_SEAT],
        est[EST_ACC_BASE],
        est[EST_Q],
        est[EST_QD],
        mass_kg,
        fallback_a,
    )
    mass_estimate_command(p.coef, COEF_MASS, state, at, current)
    rec[REC_MASS] = mass_kg
    return current


class Controller:
    """A controller as the daemon holds it: parameters, state and record vectors, which
    :func:`seatctl.kernels.tick.control_tick` steps once per tick.

    Parameters
    ----------
    config
        Resolved configuration (``controller.name`` selects the law).
    """

    def __init__(self, config: Config) -> None:
        self.name = config.controller.name
        self.params = controller_params(config)
        self.state = np.zeros(controller_state_size(self.params))
        self.record = np.zeros(RECORD_SIZE)
        self.reset()

    def reset(self) -> None:
        """Forget everything learnt (after a watchdog trip or before a new run)."""
        controller_reset(self.params, self.state)
        self.record[:] = 0.0

    def mass_estimate_kg(self) -> float | None:
        """The law's present estimate of the seated mass [kg]; None for a law without one.

        ``abcc`` and ``mpc`` identify the mass (:mod:`seatctl.kernels.control.mass_estimate`);
        for ``abc`` and ``abcc-paper`` it is 1/theta^ of the paper's adaptation law, which on this
        plant runs to its bound instead of identifying the mass.
        """
        return law_mass_estimate_kg(self.params, self.state)


def law_mass_estimate_kg(p: ControllerParams, state: NDArray[np.float64]) -> float | None:
    """A law's estimate of the seated mass [kg] from its state; None for a law without one.

    Parameters
    ----------
    p
        Controller parameters (``p.kind`` selects the law).
    state
        The law's state vector.
    """
    if p.kind not in _MASS_ESTIMATING_KINDS:
        return None
    if p.kind == KIND_ABCC or p.kind == KIND_MPC:
        return float(mass_estimate_value(state, int(p.coef[COEF_MASS_AT])))
    # The backstepping laws without identification: 1/theta^ of the adaptation law.
    return float(1.0 / state[THETA_HAT])
