"""Controller parameters and the layout of controller state and record vectors."""

from __future__ import annotations

import math
from typing import NamedTuple

from seatctl.config import Config
from seatctl.control.mass_estimate import (
    MassEstimateParams,
    mass_estimate_params,
    mass_estimate_state_size,
)
from seatctl.control.reference import STATE_SIZE as REFERENCE_STATE_SIZE
from seatctl.control.reference import ReferenceParams, reference_params
from seatctl.model.plant import PlantParams, plant_params

#: Controller kinds, by config name.
KIND_PASSIVE, KIND_SKYHOOK, KIND_ABC, KIND_ABCC, KIND_ABCC_PAPER = range(5)
KINDS: dict[str, int] = {
    "passive": KIND_PASSIVE,
    "skyhook": KIND_SKYHOOK,
    "abc": KIND_ABC,
    "abcc": KIND_ABCC,
    "abcc-paper": KIND_ABCC_PAPER,
}

#: Compensator variants of the backstepping law.
COMP_NONE, COMP_PAPER, COMP_PREDICTIVE = 0, 1, 2

# Controller state: reference model first, then theta^, the mean squares of relative
# velocity and acceleration (back-off), the low-passed accelerations (prediction), the
# current held by the release-rate limit, then the force memory ring, then the block of
# the seated-mass identification (at ``ControllerParams.mass_at``).
THETA_HAT = REFERENCE_STATE_SIZE
MS_REL_VEL = THETA_HAT + 1
MS_REL_ACC = MS_REL_VEL + 1
LP_ACC_SEAT = MS_REL_ACC + 1
LP_ACC_REL = LP_ACC_SEAT + 1
HELD_CURRENT = LP_ACC_REL + 1
RING_POS = HELD_CURRENT + 1
RING_START = RING_POS + 1

#: What every controller writes to its record vector each tick.
#: ``mass_estimate`` is the law's estimate of the seated mass [kg] (0 for a law without).
REC_FORCE, REC_X1R, REC_X2R, REC_THETA, REC_E1, REC_E2, REC_S, REC_MASS = range(8)
RECORD_SIZE = 8
RECORD_NAMES = (
    "force_desired",
    "x1r",
    "x2r",
    "theta_hat",
    "e1",
    "e2",
    "comp_s",
    "mass_estimate",
)


class ControllerParams(NamedTuple):
    """Everything a controller kernel needs, as one immutable value.

    ``model`` is the controller's own model of the plant (ratios, spring, damper); in the
    simulator it comes from the same config as the plant, on a rig from identification.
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
    theta_identified: bool
    backoff_mass_ref_kg: float
    ref: ReferenceParams
    model: PlantParams
    mass: MassEstimateParams
    mass_at: int


def controller_params(config: Config) -> ControllerParams:
    """Kernel parameters from the resolved config (``controller.*`` and the plant model)."""
    c = config.controller
    period_s = config.runtime.period_s
    tau_c_ticks = int(math.floor(c.tau_c_s / period_s + 0.5))
    return ControllerParams(
        kind=KINDS[c.name],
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
        theta_identified=c.abcc_theta == "identified",
        backoff_mass_ref_kg=c.backoff_mass_ref_kg,
        ref=reference_params(c),
        model=plant_params(config.plant, period_s),
        mass=mass_estimate_params(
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
        ),
        mass_at=RING_START + max(tau_c_ticks, 1),
    )


def controller_state_size(p: ControllerParams) -> int:
    """Length of the state vector for these parameters."""
    return p.mass_at + mass_estimate_state_size(p.mass)
