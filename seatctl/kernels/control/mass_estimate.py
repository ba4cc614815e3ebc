"""Seated-mass identification: least squares on M x'' = F(q, q', I_a), with forgetting.

The seat's equation of motion (docs/design.md 4.4) is linear in the mass:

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

The kernels work on a block of the controller's state vector starting at ``at`` and read
their coefficients from a block of a coefficient vector starting at ``k`` (see
:func:`mass_estimate_coefficients`); they allocate nothing.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from seatctl.kernels.control.estimator import bilinear_biquad
from seatctl.kernels.jit import kernel
from seatctl.kernels.layout import declare_layout
from seatctl.kernels.model.plant import PlantParams, suspension_force

# Layout of the estimator's block of the state vector, relative to its start; the ring
# of past commands follows the fixed part (its length is ``C_RING_SIZE`` of the coefficients).
_STATE = declare_layout(
    "mass identification state",
    ("m_hat", 1),
    ("sum_aa", 1),
    ("sum_af", 1),
    ("i_model", 1),
    ("bp_force", 4),  # two biquads, two states each
    ("bp_acc", 4),
    ("cmd_pos", 1),
    ("settle", 1),
)
M_HAT = _STATE["m_hat"]
SUM_AA = _STATE["sum_aa"]
SUM_AF = _STATE["sum_af"]
I_MODEL = _STATE["i_model"]
BP_FORCE = _STATE["bp_force"]
BP_ACC = _STATE["bp_acc"]
CMD_POS = _STATE["cmd_pos"]
SETTLE = _STATE["settle"]
CMD_RING = _STATE.size

# Layout of its block of the coefficient vector. The coefficients travel as one float
# array rather than as fields of the parameter tuple: the daemon hands the parameters to
# the compiled tick from Python every tick, and each field costs time to convert there,
# an array almost none.
_COEF = declare_layout(
    "mass identification coefficients",
    ("high_pass", 5),  # biquad (b0, b1, b2, a1, a2), a0 = 1
    ("low_pass", 5),
    ("forget", 1),
    ("min_info", 1),
    ("mass_min", 1),
    ("mass_max", 1),
    ("mass_init", 1),
    ("delay_fraction", 1),
    ("lag_step", 1),
    ("settle_ticks", 1),
    ("ring_size", 1),
)
C_HIGH_PASS = _COEF["high_pass"]
C_LOW_PASS = _COEF["low_pass"]
C_FORGET = _COEF["forget"]
C_MIN_INFO = _COEF["min_info"]
C_MASS_MIN = _COEF["mass_min"]
C_MASS_MAX = _COEF["mass_max"]
C_MASS_INIT = _COEF["mass_init"]
C_DELAY_FRACTION = _COEF["delay_fraction"]
C_LAG_STEP = _COEF["lag_step"]
C_SETTLE_TICKS = _COEF["settle_ticks"]
C_RING_SIZE = _COEF["ring_size"]
COEF_SIZE = _COEF.size


def biquad(
    num: tuple[float, float, float], den: tuple[float, float, float], fs_hz: float
) -> tuple[float, float, float, float, float]:
    """Bilinear transform of an analog second-order section as (b0, b1, b2, a1, a2).

    Parameters
    ----------
    num, den
        Analog numerator and denominator, (s^2, s, 1) coefficients.
    fs_hz
        Sample rate [Hz].
    """
    b, a = bilinear_biquad(num, den, fs_hz)
    return (float(b[0]), float(b[1]), float(b[2]), float(a[1]), float(a[2]))


@kernel
def biquad_step(
    c: NDArray[np.float64], k: int, state: NDArray[np.float64], at: int, x: float
) -> float:
    """One sample through the biquad ``c[k:k + 5]`` (direct form II transposed, two states
    at ``at``)."""
    y = c[k] * x + state[at]
    state[at] = c[k + 1] * x - c[k + 3] * y + state[at + 1]
    state[at + 1] = c[k + 2] * x - c[k + 4] * y
    return y


def mass_estimate_coefficients(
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
) -> NDArray[np.float64]:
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

    Returns
    -------
    numpy.ndarray
        The coefficient block (``COEF_SIZE`` values, layout ``C_*``).
    """
    fs = 1.0 / period_s
    w_lo = 2.0 * math.pi * band_low_hz
    w_hi = 2.0 * math.pi * band_high_hz
    sq2 = math.sqrt(2.0)
    delay_ticks = delay_s / period_s
    whole = int(math.floor(delay_ticks + 1e-9))
    fraction = max(delay_ticks - whole, 0.0)
    memory_ticks = forget_s / period_s
    c = np.zeros(COEF_SIZE)
    c[C_HIGH_PASS : C_HIGH_PASS + 5] = biquad((1.0, 0.0, 0.0), (1.0, sq2 * w_lo, w_lo**2), fs)
    c[C_LOW_PASS : C_LOW_PASS + 5] = biquad((0.0, 0.0, w_hi**2), (1.0, sq2 * w_hi, w_hi**2), fs)
    c[C_FORGET] = math.exp(-1.0 / memory_ticks)
    c[C_MIN_INFO] = min_excitation_m_s2 * min_excitation_m_s2 * memory_ticks
    c[C_MASS_MIN] = mass_min_kg
    c[C_MASS_MAX] = mass_max_kg
    c[C_MASS_INIT] = mass_init_kg
    c[C_DELAY_FRACTION] = fraction if fraction >= 1e-9 else 0.0
    c[C_LAG_STEP] = 1.0 - math.exp(-period_s / lag_s) if lag_s > 0.0 else 1.0
    # After a reset the believed current is wrong until the commands issued before it
    # have left the actuator, and that error rings in the band-pass for about its
    # high-pass time constant: leave both out.
    c[C_SETTLE_TICKS] = whole + 1 + math.ceil((5.0 * lag_s + 1.0 / w_lo) / period_s)
    # The ring holds the commands of the last delay + 2 ticks (the one that drove the
    # coil over the last tick and, for a fractional delay, the one before it).
    c[C_RING_SIZE] = whole + 2
    return c


def mass_estimate_state_size(coef: NDArray[np.float64], k: int = 0) -> int:
    """Length of the estimator's block of the state vector for coefficients ``coef[k:]``."""
    return CMD_RING + int(coef[k + C_RING_SIZE])


@kernel
def mass_estimate_reset(
    c: NDArray[np.float64], k: int, state: NDArray[np.float64], at: int
) -> None:
    """Forget every observation: M^ back to ``mass_init_kg``, filters and memory at rest."""
    for j in range(CMD_RING + int(c[k + C_RING_SIZE])):
        state[at + j] = 0.0
    state[at + M_HAT] = c[k + C_MASS_INIT]


@kernel
def mass_estimate_step(
    c: NDArray[np.float64],
    k: int,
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
    c, k
        Coefficient vector and the start of the identification's block in it.
    model
        The controller's model of the plant (force ratios, spring, damper).
    state, at
        Controller state and the start of the estimator's block, updated in place.
    acc_seat
        Measured seat acceleration, offset removed [m/s^2].
    q, qd
        Estimated relative displacement [m] and velocity [m/s].
    """
    ring = at + CMD_RING
    pos = int(state[at + CMD_POS])
    # The command that drove the coil over the last tick was issued 1 + whole delay ticks
    # ago: in the ring (whole delay + 2 long), the slot after the one written next. A
    # fractional delay mixes in the command before it, in the slot written next.
    nxt = pos + 1
    recent = state[ring + (nxt if nxt < int(c[k + C_RING_SIZE]) else 0)]
    lag_step = c[k + C_LAG_STEP]
    if lag_step < 1.0:
        fraction = c[k + C_DELAY_FRACTION]
        driving = (1.0 - fraction) * recent + fraction * state[ring + pos]
        i_model = state[at + I_MODEL] + lag_step * (driving - state[at + I_MODEL])
    else:
        i_model = recent  # no lag: the coil carries the delayed command as it is now
    state[at + I_MODEL] = i_model

    force = suspension_force(q, qd, i_model, model)
    force_hp = biquad_step(c, k + C_HIGH_PASS, state, at + BP_FORCE, force)
    force_f = biquad_step(c, k + C_LOW_PASS, state, at + BP_FORCE + 2, force_hp)
    acc_hp = biquad_step(c, k + C_HIGH_PASS, state, at + BP_ACC, acc_seat)
    acc_f = biquad_step(c, k + C_LOW_PASS, state, at + BP_ACC + 2, acc_hp)
    if state[at + SETTLE] < c[k + C_SETTLE_TICKS]:
        state[at + SETTLE] += 1.0
        return state[at + M_HAT]
    forget = c[k + C_FORGET]
    sum_aa = forget * state[at + SUM_AA] + acc_f * acc_f
    sum_af = forget * state[at + SUM_AF] + acc_f * force_f
    if not (math.isfinite(sum_aa) and math.isfinite(sum_af)):
        return state[at + M_HAT]  # one bad sample must not poison the memory for good
    state[at + SUM_AA] = sum_aa
    state[at + SUM_AF] = sum_af
    if sum_aa >= c[k + C_MIN_INFO]:
        m_hat = sum_af / sum_aa
        if m_hat < c[k + C_MASS_MIN]:
            m_hat = c[k + C_MASS_MIN]
        elif m_hat > c[k + C_MASS_MAX]:
            m_hat = c[k + C_MASS_MAX]
        state[at + M_HAT] = m_hat
    return state[at + M_HAT]


@kernel
def mass_estimate_command(
    c: NDArray[np.float64], k: int, state: NDArray[np.float64], at: int, current_a: float
) -> None:
    """Remember the current commanded this tick (the believed current's input).

    A non-finite command is remembered as 0 A: the watchdog writes 0 A for it.
    """
    pos = int(state[at + CMD_POS])
    state[at + CMD_RING + pos] = current_a if math.isfinite(current_a) else 0.0
    nxt = pos + 1
    state[at + CMD_POS] = nxt if nxt < int(c[k + C_RING_SIZE]) else 0


@kernel
def mass_estimate_output_cut(
    c: NDArray[np.float64], k: int, state: NDArray[np.float64], at: int
) -> None:
    """The watchdog wrote 0 A instead of the last command: believe that instead."""
    pos = int(state[at + CMD_POS])
    last = pos - 1 if pos > 0 else int(c[k + C_RING_SIZE]) - 1
    state[at + CMD_RING + last] = 0.0


@kernel
def mass_estimate_value(state: NDArray[np.float64], at: int) -> float:
    """The present estimate M^ [kg]."""
    return state[at + M_HAT]
