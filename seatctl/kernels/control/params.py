"""Controller parameters and the layout of controller state and record vectors."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from seatctl.config import Config
from seatctl.config.controllers import kind_of
from seatctl.kernels.control.mass_estimate import COEF_SIZE as MASS_COEF_SIZE
from seatctl.kernels.control.mass_estimate import (
    mass_estimate_coefficients,
    mass_estimate_state_size,
)
from seatctl.kernels.control.mpc import COEF_SIZE as MPC_COEF_SIZE
from seatctl.kernels.control.mpc import mpc_coefficients, mpc_state_size
from seatctl.kernels.control.passive_gate import COEF_SIZE as GATE_COEF_SIZE
from seatctl.kernels.control.passive_gate import STATE_SIZE as GATE_STATE_SIZE
from seatctl.kernels.control.passive_gate import passive_gate_coefficients
from seatctl.kernels.control.reference import STATE_SIZE as REFERENCE_STATE_SIZE
from seatctl.kernels.control.reference import ReferenceParams, reference_params
from seatctl.kernels.layout import declare_layout
from seatctl.kernels.model.plant import PlantParams, plant_params

#: The kernels' dispatch numbers, read from the controller registry (module globals, so
#: numba compiles them in as constants).
KIND_PASSIVE = kind_of("passive")
KIND_SKYHOOK = kind_of("skyhook")
KIND_ABC = kind_of("abc")
KIND_ABCC = kind_of("abcc")
KIND_ABCC_PAPER = kind_of("abcc-paper")
KIND_MPC = kind_of("mpc")

#: Compensator variants of the backstepping law.
COMP_NONE, COMP_PAPER, COMP_PREDICTIVE = 0, 1, 2

# Controller state: reference model first, then theta^, the mean squares of relative
# velocity and acceleration (back-off), the low-passed accelerations (prediction), the
# current held by the release-rate limit, then the force memory ring, then the blocks of
# the seated-mass identification and of the passive gate (their offsets are in ``coef``).
_STATE = declare_layout(
    "controller state",
    ("reference", REFERENCE_STATE_SIZE),
    ("theta_hat", 1),
    ("ms_rel_vel", 1),
    ("ms_rel_acc", 1),
    ("lp_acc_seat", 1),
    ("lp_acc_rel", 1),
    ("held_current", 1),
    ("ring_pos", 1),
)
THETA_HAT = _STATE["theta_hat"]
MS_REL_VEL = _STATE["ms_rel_vel"]
MS_REL_ACC = _STATE["ms_rel_acc"]
LP_ACC_SEAT = _STATE["lp_acc_seat"]
LP_ACC_REL = _STATE["lp_acc_rel"]
HELD_CURRENT = _STATE["held_current"]
RING_POS = _STATE["ring_pos"]
#: The force memory ring starts after the fixed part; its length depends on tau_c.
RING_START = _STATE.size

# The coefficient vector ``ControllerParams.coef``: the mass identification's block, the
# passive gate's block, abcc's use of them, where their state blocks start, and the
# predictive law's block (its state block follows the gate's).
_COEF = declare_layout(
    "controller coefficients",
    ("mass", MASS_COEF_SIZE),
    ("gate", GATE_COEF_SIZE),
    ("theta_identified", 1),
    ("backoff_mass_ref", 1),
    ("mass_at", 1),
    ("gate_at", 1),
    ("mpc_at", 1),
    ("mpc", MPC_COEF_SIZE),
)
COEF_MASS = _COEF["mass"]
COEF_GATE = _COEF["gate"]
COEF_THETA_IDENTIFIED = _COEF["theta_identified"]
COEF_BACKOFF_MASS_REF = _COEF["backoff_mass_ref"]
COEF_MASS_AT = _COEF["mass_at"]
COEF_GATE_AT = _COEF["gate_at"]
COEF_MPC_AT = _COEF["mpc_at"]
COEF_MPC = _COEF["mpc"]
COEF_SIZE = _COEF.size

#: What every controller writes to its record vector each tick.
#: ``mass_estimate`` is the law's estimate of the seated mass [kg] (0 for a law without).
RECORD = declare_layout(
    "controller record",
    ("force_desired", 1),
    ("x1r", 1),
    ("x2r", 1),
    ("theta_hat", 1),
    ("e1", 1),
    ("e2", 1),
    ("comp_s", 1),
    ("mass_estimate", 1),
)
REC_FORCE = RECORD["force_desired"]
REC_X1R = RECORD["x1r"]
REC_X2R = RECORD["x2r"]
REC_THETA = RECORD["theta_hat"]
REC_E1 = RECORD["e1"]
REC_E2 = RECORD["e2"]
REC_S = RECORD["comp_s"]
REC_MASS = RECORD["mass_estimate"]
RECORD_SIZE = RECORD.size
RECORD_NAMES = RECORD.names()


class ControllerParams(NamedTuple):
    """Everything a controller kernel needs, as one immutable value.

    ``model`` is the controller's own model of the plant (ratios, spring, damper); in the
    simulator it comes from the same config as the plant, on a rig from identification.
    ``coef`` holds the settings of the mass identification and the passive gate (layout
    ``COEF_*``) as one array, which the daemon's per-tick call passes almost for free.
    """

    kind: int
    passive_current_a: float
    i_min_a: float
    i_max_a: float
    k1: float
    k2: float
    r: float
    theta_min: float
    theta_max: float
    theta_init: float
    period_s: float
    tau_c_ticks: int
    backoff_start_rad_s: float
    backoff_end_rad_s: float
    backoff_alpha: float
    predict_alpha: float
    release_step_a: float
    release_step_backoff_a: float
    ref: ReferenceParams
    model: PlantParams
    coef: NDArray[np.float64]


def controller_params(config: Config) -> ControllerParams:
    """Kernel parameters from the resolved config (``controller.*`` and the plant model)."""
    c = config.controller
    period_s = config.runtime.period_s
    tau_c_ticks = int(math.floor(c.tau_c_s / period_s + 0.5))
    coef = np.zeros(COEF_SIZE)
    coef[COEF_MASS:COEF_GATE] = mass_estimate_coefficients(
        period_s=period_s,
        band_low_hz=c.mass_band_low_hz,
        band_high_hz=c.mass_band_high_hz,
        forget_s=c.mass_forget_s,
        min_excitation_m_s2=c.mass_min_excitation_m_s2,
        mass_min_kg=c.mass_min_kg,
        mass_max_kg=c.mass_max_kg,
        mass_init_kg=c.mass_init_kg,
        delay_s=config.plant.delay_s if c.model_delay_s < 0.0 else c.model_delay_s,
        lag_s=config.plant.current_lag_s if c.model_lag_s < 0.0 else c.model_lag_s,
    )
    coef[COEF_GATE:COEF_THETA_IDENTIFIED] = passive_gate_coefficients(
        period_s=period_s,
        enabled=c.passive_gate,
        window_s=c.passive_gate_window_s,
        decide_s=c.passive_gate_decide_s,
        ratio_start=c.passive_gate_start,
        ratio_end=c.passive_gate_end,
    )
    delay_s = config.plant.delay_s if c.model_delay_s < 0.0 else c.model_delay_s
    lag_s = config.plant.current_lag_s if c.model_lag_s < 0.0 else c.model_lag_s
    coef[COEF_MPC:] = mpc_coefficients(
        period_s=period_s,
        i_max_a=config.watchdog.i_max_a,
        block_s=c.mpc_block_s,
        blocks=c.mpc_blocks,
        levels=c.mpc_levels,
        growing_blocks=c.mpc_growing_blocks,
        horizon_s=c.mpc_horizon_s,
        tail_step_s=c.mpc_tail_step_s,
        steps_per_tick=c.mpc_steps_per_tick,
        delay_s=delay_s,
        lag_s=lag_s,
        ar_order=c.mpc_ar_order,
        ar_window_s=c.mpc_ar_window_s,
        ar_refit_s=c.mpc_ar_refit_s,
        gate_horizon_s=c.mpc_gate_horizon_s,
        gate_window_s=c.mpc_gate_window_s,
        gate_ratio=c.mpc_gate_ratio,
    )
    coef[COEF_THETA_IDENTIFIED] = 1.0 if c.abcc_theta == "identified" else 0.0
    coef[COEF_BACKOFF_MASS_REF] = c.backoff_mass_ref_kg
    mass_at = RING_START + max(tau_c_ticks, 1)
    coef[COEF_MASS_AT] = mass_at
    coef[COEF_GATE_AT] = mass_at + mass_estimate_state_size(coef, COEF_MASS)
    coef[COEF_MPC_AT] = coef[COEF_GATE_AT] + GATE_STATE_SIZE
    return ControllerParams(
        kind=kind_of(c.name),
        passive_current_a=min(c.passive_current_a, config.watchdog.i_max_a),
        i_min_a=min(c.i_min_a, config.watchdog.i_max_a),
        i_max_a=config.watchdog.i_max_a,
        k1=c.k1,
        k2=c.k2,
        r=c.r,
        theta_min=1.0 / c.mass_max_kg,
        theta_max=1.0 / c.mass_min_kg,
        theta_init=1.0 / c.mass_init_kg,
        period_s=period_s,
        tau_c_ticks=tau_c_ticks,
        backoff_start_rad_s=2.0 * math.pi * c.backoff_start_hz,
        backoff_end_rad_s=2.0 * math.pi * c.backoff_end_hz,
        backoff_alpha=min(1.0, period_s / c.backoff_window_s),
        predict_alpha=1.0 - math.exp(-2.0 * math.pi * c.predict_filter_hz * period_s),
        release_step_a=c.release_rate_a_s * period_s if c.release_rate_a_s > 0 else math.inf,
        release_step_backoff_a=c.release_rate_backoff_a_s * period_s,
        ref=reference_params(c),
        model=plant_params(config.plant, period_s),
        coef=coef,
    )


def controller_state_size(p: ControllerParams) -> int:
    """Length of the state vector for these parameters."""
    return int(p.coef[COEF_MPC_AT]) + mpc_state_size(p.coef, COEF_MPC)
