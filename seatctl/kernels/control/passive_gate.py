"""Would the free seat ride better? A model of the 0 A seat beside the real one.

A semi-active law can at best choose, moment by moment, between a free seat (0 A) and
one held stiff (the maximum current, which on this damper all but locks the seat to the
base). Which of the two rides better depends on where the base motion sits against the
seat's resonance, and the resonance on the seated mass: the same road that a 60 kg seat
meets best held is met best free by a 110 kg one (EM7, EM8, EM9 in the README's tables).

The gate runs the controller's model of the seat at 0 A with the identified mass,
driven by the measured base acceleration (semi-implicit Euler, one step per tick: the
0 A seat's fastest mode, c/M, is below 60 1/s at 50 kg, far inside the step's stability),
weights its acceleration and the measured base acceleration alike with an approximation
of ISO 2631-1's Wk (the high-pass, the a-v transition and the upward step; the 100 Hz
band limit changes nothing below the seat's band), and keeps running mean squares of
both over ``window_s``. Their r.m.s. ratio rho estimates the free seat's FW-RMS against
the held seat's (the base itself, for a seat locked to it). The gate's gain is 1 while
rho is at or above ``ratio_start`` and falls linearly to 0 at ``ratio_end``: where the
free seat is clearly better, the law backs off to it.

The model needs the mass: without the identification it would resonate at the wrong
frequency. The kernels work on a block of the controller's state starting at ``at`` and
on coefficients ``c[k:]`` laid out by :func:`passive_gate_coefficients`.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from seatctl.kernels.control.mass_estimate import biquad, biquad_step
from seatctl.kernels.jit import kernel
from seatctl.kernels.layout import declare_layout
from seatctl.kernels.model.plant import PlantParams, suspension_force

# Layout of the gate's block of the state vector, relative to its start.
_STATE = declare_layout(
    "passive gate state",
    ("q_free", 1),
    ("qd_free", 1),
    ("w_free", 6),  # three biquads, two states each
    ("w_base", 6),
    ("ms_free", 1),
    ("ms_base", 1),
    ("count", 1),
)
Q_FREE = _STATE["q_free"]
QD_FREE = _STATE["qd_free"]
W_FREE = _STATE["w_free"]
W_BASE = _STATE["w_base"]
MS_FREE = _STATE["ms_free"]
MS_BASE = _STATE["ms_base"]
COUNT = _STATE["count"]
STATE_SIZE = _STATE.size

# Layout of its coefficients (one float vector, as for the mass identification).
_COEF = declare_layout(
    "passive gate coefficients",
    ("enabled", 1),
    ("high_pass", 5),  # biquads (b0, b1, b2, a1, a2)
    ("transition", 5),
    ("step", 5),
    ("alpha", 1),
    ("decide_ticks", 1),
    ("ratio_start", 1),
    ("ratio_end", 1),
    ("period", 1),
)
C_ENABLED = _COEF["enabled"]
C_HIGH_PASS = _COEF["high_pass"]
C_TRANSITION = _COEF["transition"]
C_STEP = _COEF["step"]
C_ALPHA = _COEF["alpha"]
C_DECIDE_TICKS = _COEF["decide_ticks"]
C_RATIO_START = _COEF["ratio_start"]
C_RATIO_END = _COEF["ratio_end"]
C_PERIOD = _COEF["period"]
COEF_SIZE = _COEF.size


def passive_gate_coefficients(
    *,
    period_s: float,
    enabled: bool,
    window_s: float,
    decide_s: float,
    ratio_start: float,
    ratio_end: float,
) -> NDArray[np.float64]:
    """Discretise the gate for the control period.

    Parameters
    ----------
    period_s
        Control period [s].
    enabled
        False makes :func:`passive_gate_step` return 1 without computing anything.
    window_s
        Averaging time of the running mean squares [s].
    decide_s
        Time after a reset before the gate may close [s]: the model seat starts at rest
        and its resonance takes a while to build up, so early ratios read low.
    ratio_start, ratio_end
        Free-seat/base r.m.s. ratios where the gain starts to fall and where it is 0.

    Returns
    -------
    numpy.ndarray
        The coefficient block (``COEF_SIZE`` values, layout ``C_*``).
    """
    fs = 1.0 / period_s
    tau = 2.0 * math.pi
    w1, w3, w4, w5, w6 = (tau * f for f in (0.4, 12.5, 12.5, 2.37, 3.35))
    q1, q4, q5, q6 = 1.0 / math.sqrt(2.0), 0.63, 0.91, 0.91
    c = np.zeros(COEF_SIZE)
    c[C_ENABLED] = 1.0 if enabled else 0.0
    c[C_HIGH_PASS : C_HIGH_PASS + 5] = biquad((1.0, 0.0, 0.0), (1.0, w1 / q1, w1 * w1), fs)
    c[C_TRANSITION : C_TRANSITION + 5] = biquad(
        (0.0, w4 * w4 / w3, w4 * w4), (1.0, w4 / q4, w4 * w4), fs
    )
    c[C_STEP : C_STEP + 5] = biquad((1.0, w5 / q5, w5 * w5), (1.0, w6 / q6, w6 * w6), fs)
    c[C_ALPHA] = min(1.0, period_s / window_s)
    c[C_DECIDE_TICKS] = math.ceil(decide_s / period_s)
    c[C_RATIO_START] = ratio_start
    c[C_RATIO_END] = ratio_end
    c[C_PERIOD] = period_s
    return c


@kernel
def passive_gate_reset(state: NDArray[np.float64], at: int) -> None:
    """The model seat at rest, nothing weighed yet."""
    for j in range(STATE_SIZE):
        state[at + j] = 0.0


@kernel
def _weighted(
    c: NDArray[np.float64], k: int, state: NDArray[np.float64], at: int, x: float
) -> float:
    x = biquad_step(c, k + C_HIGH_PASS, state, at, x)
    x = biquad_step(c, k + C_TRANSITION, state, at + 2, x)
    return biquad_step(c, k + C_STEP, state, at + 4, x)


@kernel
def passive_gate_step(
    c: NDArray[np.float64],
    k: int,
    model: PlantParams,
    state: NDArray[np.float64],
    at: int,
    acc_base: float,
    mass_kg: float,
) -> float:
    """Advance the model 0 A seat by one tick; returns the gate's gain in [0, 1].

    Parameters
    ----------
    c, k
        Coefficient vector and the start of the gate's block in it.
    model
        The controller's model of the plant (force ratios, spring, damper).
    state, at
        Controller state and the start of the gate's block, updated in place.
    acc_base
        Measured base acceleration, offset removed [m/s^2].
    mass_kg
        Identified seated mass [kg].
    """
    if c[k + C_ENABLED] == 0.0:
        return 1.0
    period_s = c[k + C_PERIOD]
    q = state[at + Q_FREE]
    qd = state[at + QD_FREE]
    acc_free = suspension_force(q, qd, 0.0, model) / mass_kg
    qd += period_s * (acc_free - acc_base)
    q += period_s * qd
    if not (math.isfinite(q) and math.isfinite(qd)):
        passive_gate_reset(state, at)
        return 1.0
    state[at + Q_FREE] = q
    state[at + QD_FREE] = qd
    w_free = _weighted(c, k, state, at + W_FREE, acc_free)
    w_base = _weighted(c, k, state, at + W_BASE, acc_base)
    count = state[at + COUNT] + 1.0
    state[at + COUNT] = count
    # The plain mean until a window has passed, then a running one (both unbiased).
    alpha = c[k + C_ALPHA]
    if count * alpha < 1.0:
        alpha = 1.0 / count
    state[at + MS_FREE] += alpha * (w_free * w_free - state[at + MS_FREE])
    state[at + MS_BASE] += alpha * (w_base * w_base - state[at + MS_BASE])
    if count < c[k + C_DECIDE_TICKS] or not state[at + MS_BASE] > 0.0:
        return 1.0
    ms_free = state[at + MS_FREE]
    ms_base = state[at + MS_BASE]
    start = c[k + C_RATIO_START]
    end = c[k + C_RATIO_END]
    # Compared as mean squares: the square root and the division only in the ramp.
    if ms_free >= start * start * ms_base:
        return 1.0
    if ms_free <= end * end * ms_base:
        return 0.0
    return (math.sqrt(ms_free / ms_base) - end) / (start - end)
