"""Seated-mass identification: least squares on M x'' = F(q, q', I_a), with forgetting.

The seat's equation of motion (DESIGN.md 4.4) is linear in the mass:

    M x'' = -r_s F_s(r_s q, r_s q') - r_d F_d(I_a, r_d q, r_d q')  =: F

x'' is measured (the seat accelerometer), q and q' are the state estimate, and I_a is the
current the controller believes the coil carries: its own commands played through the
actuator it assumes (a transport delay of whole and fractional ticks, then a first-order
lag, discretised exactly for a command held over each tick). The force model is the
controller's own model of the plant, so F is known up to sensor noise and model error.

Both sides go through the same band-pass (second-order Butterworth high- and low-pass):
the high-pass removes what the equation leaves out at DC (the damper's offset f0, a
residual accelerometer offset, a static preload that does not quite balance the weight),
the low-pass removes sensor noise above the seat's band. Filtering both sides with one
linear filter keeps the relation exact, so no bias comes from the filter.

The mass is the ratio of exponentially weighted sums,

    M^ = sum w a_f F_f / sum w a_f^2,     w = lambda^(age),

the recursive least-squares estimate of one parameter with forgetting factor
lambda = exp(-T / T_f). The measured acceleration is the regressor because it is the
cleaner side (0.02 m/s^2 of noise against a seat motion of order 1 m/s^2); the errors of
F (velocity noise times the damper's steep slope near a standstill) sit on the output,
where least squares does not turn them into a bias. While the weighted sum of a_f^2 is
below what ``min_excitation_m_s2`` of band-passed acceleration would give over one memory
length, the data cannot say much: M^ holds its last value (``mass_init_kg`` before any).
M^ is projected onto [mass_min_kg, mass_max_kg].

The kernels work on a block of the controller's state vector starting at ``at``; they
allocate nothing.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from seatctl.control.estimator import bilinear_biquad
from seatctl.jit import kernel
from seatctl.model.plant import PlantParams, suspension_force

# Layout of the estimator's block, relative to its start.
M_HAT = 0
SUM_AA = 1
SUM_AF = 2
I_MODEL = 3
BP_FORCE = 4  # two biquads, two states each
BP_ACC = 8
CMD_POS = 12
SETTLE = 13
CMD_RING = 14


class MassEstimateParams(NamedTuple):
    """Coefficients of the mass identification (see the module docstring)."""

    hp_b: NDArray[np.float64]
    hp_a: NDArray[np.float64]
    lp_b: NDArray[np.float64]
    lp_a: NDArray[np.float64]
    forget: float
    min_info: float
    mass_min_kg: float
    mass_max_kg: float
    mass_init_kg: float
    delay_whole_ticks: int
    delay_fraction: float
    lag_step: float
    settle_ticks: int
    ring_size: int


def mass_estimate_params(
    *,
    period_s: float,
    band_low_hz: float,
    band_high_hz: float,
    forget_s: float,
    min_excitation_m_s2: float,
    mass_min_kg: float,
    mass_max_kg: float,
    mass_init_kg: float,
    delay_s: float,
    lag_s: float,
) -> MassEstimateParams:
    """Discretise the identification for the control period.

    Parameters
    ----------
    period_s
        Control period [s].
    band_low_hz, band_high_hz
        Corners of the band-pass applied to both sides of the equation [Hz].
    forget_s
        Memory of the least squares, T_f [s] (forgetting factor exp(-period_s / T_f)).
    min_excitation_m_s2
        Band-passed seat acceleration r.m.s. [m/s^2] below which the estimate holds.
    mass_min_kg, mass_max_kg, mass_init_kg
        Bounds of the estimate and its value before the data say anything.
    delay_s, lag_s
        Transport delay and coil time constant of the actuator the controller assumes [s].
    """
    fs = 1.0 / period_s
    w_lo = 2.0 * math.pi * band_low_hz
    w_hi = 2.0 * math.pi * band_high_hz
    sq2 = math.sqrt(2.0)
    hp_b, hp_a = bilinear_biquad((1.0, 0.0, 0.0), (1.0, sq2 * w_lo, w_lo * w_lo), fs)
    lp_b, lp_a = bilinear_biquad((0.0, 0.0, w_hi * w_hi), (1.0, sq2 * w_hi, w_hi * w_hi), fs)
    delay_ticks = delay_s / period_s
    whole = int(math.floor(delay_ticks + 1e-9))
    fraction = max(delay_ticks - whole, 0.0)
    if fraction < 1e-9:
        fraction = 0.0
    memory_ticks = forget_s / period_s
    return MassEstimateParams(
        hp_b=np.ascontiguousarray(hp_b),
        hp_a=np.ascontiguousarray(hp_a),
        lp_b=np.ascontiguousarray(lp_b),
        lp_a=np.ascontiguousarray(lp_a),
        forget=math.exp(-1.0 / memory_ticks),
        min_info=min_excitation_m_s2 * min_excitation_m_s2 * memory_ticks,
        mass_min_kg=mass_min_kg,
        mass_max_kg=mass_max_kg,
        mass_init_kg=mass_init_kg,
        delay_whole_ticks=whole,
        delay_fraction=fraction,
        lag_step=1.0 - math.exp(-period_s / lag_s) if lag_s > 0.0 else 1.0,
        # After a reset the believed current is wrong until the commands issued before it
        # have left the actuator, and that error rings in the band-pass for about its
        # high-pass time constant: leave both out.
        settle_ticks=whole + 1 + int(math.ceil((5.0 * lag_s + 1.0 / w_lo) / period_s)),
        ring_size=whole + 2,
    )


def mass_estimate_state_size(p: MassEstimateParams) -> int:
    """Length of the estimator's block of the state vector."""
    return CMD_RING + p.ring_size


@kernel
def mass_estimate_reset(p: MassEstimateParams, state: NDArray[np.float64], at: int) -> None:
    """Forget every observation: M^ back to ``mass_init_kg``, filters and memory at rest."""
    for j in range(CMD_RING + p.ring_size):
        state[at + j] = 0.0
    state[at + M_HAT] = p.mass_init_kg


@kernel
def _section(
    x: float, b: NDArray[np.float64], a: NDArray[np.float64], state: NDArray[np.float64], at: int
) -> float:
    # Direct form II transposed; a[0] is 1 after the bilinear transform.
    y = b[0] * x + state[at]
    state[at] = b[1] * x - a[1] * y + state[at + 1]
    state[at + 1] = b[2] * x - a[2] * y
    return y


@kernel
def _band_pass(x: float, p: MassEstimateParams, state: NDArray[np.float64], at: int) -> float:
    return _section(_section(x, p.hp_b, p.hp_a, state, at), p.lp_b, p.lp_a, state, at + 2)


@kernel
def mass_estimate_step(
    p: MassEstimateParams,
    model: PlantParams,
    state: NDArray[np.float64],
    at: int,
    acc_seat: float,
    q: float,
    qd: float,
) -> float:
    """Take this tick's sample into the estimate; returns M^ [kg].

    Call once per tick before the controller decides this tick's command, then
    :func:`mass_estimate_command` with that command.

    Parameters
    ----------
    p
        Identification parameters.
    model
        The controller's model of the plant (force ratios, spring, damper).
    state
        Controller state holding the estimator's block at ``at``, updated in place.
    acc_seat
        Measured seat acceleration, offset removed [m/s^2].
    q, qd
        Estimated relative displacement [m] and velocity [m/s].
    """
    ring = at + CMD_RING
    pos = int(state[at + CMD_POS])
    n = p.ring_size
    # The command that drove the coil over the last tick: issued delay ticks before it
    # (its fractional part mixes in the command one tick older).
    recent = state[ring + (pos + n - 1 - p.delay_whole_ticks) % n]
    older = state[ring + pos]  # (pos - 2 - delay_whole_ticks) mod n, not yet overwritten
    if p.lag_step < 1.0:
        driving = (1.0 - p.delay_fraction) * recent + p.delay_fraction * older
        i_model = state[at + I_MODEL] + p.lag_step * (driving - state[at + I_MODEL])
    else:
        i_model = recent  # no lag: the coil carries the delayed command as it is now
    state[at + I_MODEL] = i_model

    force = suspension_force(q, qd, i_model, model)
    force_f = _band_pass(force, p, state, at + BP_FORCE)
    acc_f = _band_pass(acc_seat, p, state, at + BP_ACC)
    if state[at + SETTLE] < p.settle_ticks:
        state[at + SETTLE] += 1.0
        return state[at + M_HAT]
    sum_aa = p.forget * state[at + SUM_AA] + acc_f * acc_f
    sum_af = p.forget * state[at + SUM_AF] + acc_f * force_f
    if not (math.isfinite(sum_aa) and math.isfinite(sum_af)):
        return state[at + M_HAT]  # one bad sample must not poison the memory for good
    state[at + SUM_AA] = sum_aa
    state[at + SUM_AF] = sum_af
    if sum_aa >= p.min_info:
        m_hat = sum_af / sum_aa
        if m_hat < p.mass_min_kg:
            m_hat = p.mass_min_kg
        elif m_hat > p.mass_max_kg:
            m_hat = p.mass_max_kg
        state[at + M_HAT] = m_hat
    return state[at + M_HAT]


@kernel
def mass_estimate_command(
    p: MassEstimateParams, state: NDArray[np.float64], at: int, current_a: float
) -> None:
    """Remember the current commanded this tick (the believed current's input).

    A non-finite command is remembered as 0 A: the watchdog writes 0 A for it.
    """
    pos = int(state[at + CMD_POS])
    state[at + CMD_RING + pos] = current_a if math.isfinite(current_a) else 0.0
    state[at + CMD_POS] = (pos + 1) % p.ring_size


@kernel
def mass_estimate_output_cut(p: MassEstimateParams, state: NDArray[np.float64], at: int) -> None:
    """The watchdog wrote 0 A instead of the last command: believe that instead."""
    pos = int(state[at + CMD_POS])
    state[at + CMD_RING + (pos + p.ring_size - 1) % p.ring_size] = 0.0


@kernel
def mass_estimate_value(state: NDArray[np.float64], at: int) -> float:
    """The present estimate M^ [kg]."""
    return state[at + M_HAT]
