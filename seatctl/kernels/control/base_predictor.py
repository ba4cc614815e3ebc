"""Online AR model of the base acceleration: the predictive law's forecast of the road.

The base acceleration is averaged over blocks of ``decim`` ticks (the law's decision
period) into samples y_n, and modelled as an autoregression of order p,

    y_n = a_1 y_(n-1) + ... + a_p y_(n-p) + e_n,

fitted by least squares on the last ``window`` samples. The normal equations
R a = r (R = sum phi phi^T, r = sum phi y over the window, phi the p past samples) are
kept up to date sample by sample, adding the newest pair and taking out the one that left
the window, so a refit every ``refit`` samples is one p x p Cholesky solve, not a pass
over the window. A small ridge (``ridge`` times the mean diagonal) keeps the solve
well-posed on a quiet base.

A narrow-band road (EM3: 1.5 to 3 Hz) carries its oscillation forward for hundreds of
milliseconds in such a model; a broadband one (EM5) does not, and a law that acts on a
poor forecast does harm. The predictor therefore scores itself: each forecast's value
``gate_steps`` samples ahead is kept and compared with the sample when it arrives, and
the running mean square of that error over the running mean square of the signal is the
predictability ratio the law gates on (0: perfect, 1: no better than predicting zero).
Both means run over the forecast samples only, and the ratio reads 1 until ``gate_min``
of them are in. Counting the samples before the first fit as errors as large as the
signal had held the gate shut long after the forecasts were good: on EM1 and EM3 at
60 kg (seeds 2-5) the law first left its fallback 4.5 to 10 s into a run, now 2 to 6 s.

The kernels work on a block of the controller's state starting at ``at`` and on
coefficients ``c[k:]`` laid out by :func:`base_predictor_coefficients`; they allocate
nothing.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from seatctl.kernels.jit import kernel
from seatctl.kernels.layout import declare_layout

# Layout of the predictor's coefficients, relative to their start.
_COEF = declare_layout(
    "base predictor coefficients",
    ("order", 1),
    ("window", 1),
    ("refit", 1),
    ("min_samples", 1),
    ("ridge", 1),
    ("gate_steps", 1),
    ("gate_alpha", 1),
    ("gate_min", 1),
    ("ring_size", 1),
)
C_ORDER = _COEF["order"]
C_WINDOW = _COEF["window"]
C_REFIT = _COEF["refit"]
C_MIN_SAMPLES = _COEF["min_samples"]
C_RIDGE = _COEF["ridge"]
C_GATE_STEPS = _COEF["gate_steps"]
C_GATE_ALPHA = _COEF["gate_alpha"]
C_GATE_MIN = _COEF["gate_min"]
C_RING_SIZE = _COEF["ring_size"]
COEF_SIZE = _COEF.size

# Layout of its state block: scalars first, then the arrays (offsets from the order).
_STATE = declare_layout(
    "base predictor state scalars",
    ("n_samples", 1),
    ("since_fit", 1),
    ("fitted", 1),
    ("ms_err", 1),
    ("ms_sig", 1),
    ("gate_count", 1),
)
N_SAMPLES = _STATE["n_samples"]
SINCE_FIT = _STATE["since_fit"]
FITTED = _STATE["fitted"]
MS_ERR = _STATE["ms_err"]
MS_SIG = _STATE["ms_sig"]
GATE_COUNT = _STATE["gate_count"]
#: The arrays start after the scalars; their lengths depend on the AR order.
AR_COEF = _STATE.size


def base_predictor_coefficients(
    *,
    order: int,
    window: int,
    refit: int,
    min_samples: int,
    ridge: float,
    gate_steps: int,
    gate_alpha: float,
    gate_min: int,
) -> NDArray[np.float64]:
    """The predictor's coefficient block.

    Parameters
    ----------
    order
        AR order p.
    window
        Least-squares window [samples].
    refit
        Samples between refits.
    min_samples
        Samples before the first fit (at least ``order + 1``).
    ridge
        Ridge added to the normal equations, relative to their mean diagonal.
    gate_steps
        Horizon of the self-score [samples ahead].
    gate_alpha
        Weight of the newest sample in the self-score's running mean squares.
    gate_min
        Scored forecasts before the self-score counts (the ratio reads 1 until then).

    Returns
    -------
    numpy.ndarray
        ``COEF_SIZE`` values, layout ``C_*``.
    """
    c = np.zeros(COEF_SIZE)
    c[C_ORDER] = order
    c[C_WINDOW] = window
    c[C_REFIT] = max(refit, 1)
    c[C_MIN_SAMPLES] = max(min_samples, order + 1)
    c[C_RIDGE] = ridge
    c[C_GATE_STEPS] = max(gate_steps, 1)
    c[C_GATE_ALPHA] = gate_alpha
    c[C_GATE_MIN] = max(gate_min, 1)
    # The sample leaving the window needs its own p regressors still in the ring.
    c[C_RING_SIZE] = window + order + 1
    return c


def _offsets(p: int, gate: int) -> tuple[int, int, int, int, int, int]:
    r_at = AR_COEF + p
    rv_at = r_at + p * p
    chol_at = rv_at + p
    gate_at = chol_at + p * p
    pos_at = gate_at + gate
    ring_at = pos_at + 1
    return r_at, rv_at, chol_at, gate_at, pos_at, ring_at


def base_predictor_state_size(c: NDArray[np.float64], k: int = 0) -> int:
    """Length of the predictor's state block for coefficients ``c[k:]``."""
    p = int(c[k + C_ORDER])
    ring_at = _offsets(p, int(c[k + C_GATE_STEPS]))[5]
    return ring_at + int(c[k + C_RING_SIZE])


@kernel
def _layout(c: NDArray[np.float64], k: int) -> tuple[int, int, int, int, int, int, int]:
    p = int(c[k + C_ORDER])
    r_at = AR_COEF + p
    rv_at = r_at + p * p
    chol_at = rv_at + p
    gate_at = chol_at + p * p
    pos_at = gate_at + int(c[k + C_GATE_STEPS])
    ring_at = pos_at + 1
    return p, r_at, rv_at, chol_at, gate_at, pos_at, ring_at


@kernel
def base_predictor_reset(
    c: NDArray[np.float64], k: int, state: NDArray[np.float64], at: int
) -> None:
    """Forget every sample and the fit."""
    _, _, _, _, gate_at, _, ring_at = _layout(c, k)
    for j in range(ring_at + int(c[k + C_RING_SIZE])):
        state[at + j] = 0.0
    for j in range(int(c[k + C_GATE_STEPS])):  # no forecast is waiting to be scored
        state[at + gate_at + j] = math.nan


@kernel
def _sample(c: NDArray[np.float64], k: int, state: NDArray[np.float64], at: int, age: int) -> float:
    """The sample ``age`` samples before the newest (0: the newest)."""
    _, _, _, _, _, pos_at, ring_at = _layout(c, k)
    size = int(c[k + C_RING_SIZE])
    j = int(state[at + pos_at]) - age
    while j < 0:
        j += size
    return state[at + ring_at + j]


@kernel
def base_predictor_latest(
    c: NDArray[np.float64], k: int, state: NDArray[np.float64], at: int
) -> float:
    """The newest sample taken in [m/s^2] (0 before any)."""
    return _sample(c, k, state, at, 0)


@kernel
def _accumulate(
    c: NDArray[np.float64], k: int, state: NDArray[np.float64], at: int, age: int, sign: float
) -> None:
    # Adds (sign = 1) or removes (-1) the pair of the sample ``age`` before the newest.
    p, r_at, rv_at, _, _, _, _ = _layout(c, k)
    y = _sample(c, k, state, at, age)
    for i in range(p):
        phi_i = sign * _sample(c, k, state, at, age + 1 + i)
        state[at + rv_at + i] += phi_i * y
        for j in range(p):
            state[at + r_at + i * p + j] += phi_i * _sample(c, k, state, at, age + 1 + j)


@kernel
def _refit(c: NDArray[np.float64], k: int, state: NDArray[np.float64], at: int) -> None:
    # Cholesky of R + ridge I in the scratch block, then two triangular solves into a.
    # A matrix that is not positive definite (numerical trouble) keeps the old fit.
    p, r_at, rv_at, chol_at, _, _, _ = _layout(c, k)
    trace = 0.0
    for i in range(p):
        trace += state[at + r_at + i * p + i]
    if not (trace > 0.0 and math.isfinite(trace)):
        return
    ridge = c[k + C_RIDGE] * trace / p
    for i in range(p):
        for j in range(i + 1):
            s = state[at + r_at + i * p + j] + (ridge if i == j else 0.0)
            for m in range(j):
                s -= state[at + chol_at + i * p + m] * state[at + chol_at + j * p + m]
            if i == j:
                if not s > 0.0:
                    return
                state[at + chol_at + i * p + i] = math.sqrt(s)
            else:
                state[at + chol_at + i * p + j] = s / state[at + chol_at + j * p + j]
    # L y = r, then L^T a = y (y kept in a).
    a_at = at + AR_COEF
    for i in range(p):
        s = state[at + rv_at + i]
        for m in range(i):
            s -= state[at + chol_at + i * p + m] * state[a_at + m]
        state[a_at + i] = s / state[at + chol_at + i * p + i]
    for i in range(p - 1, -1, -1):
        s = state[a_at + i]
        for m in range(i + 1, p):
            s -= state[at + chol_at + m * p + i] * state[a_at + m]
        state[a_at + i] = s / state[at + chol_at + i * p + i]
    state[at + FITTED] = 1.0


@kernel
def base_predictor_add(
    c: NDArray[np.float64], k: int, state: NDArray[np.float64], at: int, y: float
) -> None:
    """Take one new sample ``y`` into the window, score the old forecast of it, and
    refit when due.

    Parameters
    ----------
    c, k
        Coefficient vector and the start of the predictor's block in it.
    state, at
        Controller state and the start of the predictor's block, updated in place.
    y
        The new sample (block mean of the base acceleration) [m/s^2].
    """
    if not math.isfinite(y):
        y = 0.0  # a bad sample must not poison the normal equations for good
    p, _, _, _, gate_at, pos_at, ring_at = _layout(c, k)
    size = int(c[k + C_RING_SIZE])
    pos = int(state[at + pos_at]) + 1
    if pos >= size:
        pos = 0
    state[at + pos_at] = pos
    state[at + ring_at + pos] = y
    n = state[at + N_SAMPLES] + 1.0
    state[at + N_SAMPLES] = n
    window = c[k + C_WINDOW]
    if n > p:
        _accumulate(c, k, state, at, 0, 1.0)
    if n > window + p:
        _accumulate(c, k, state, at, int(window), -1.0)
    # Self-score: the forecast of this sample made gate_steps samples ago.
    gate = int(c[k + C_GATE_STEPS])
    slot = at + gate_at + int(n) % gate
    predicted = state[slot]
    state[slot] = math.nan
    if math.isfinite(predicted):
        alpha = c[k + C_GATE_ALPHA]
        count = state[at + GATE_COUNT] + 1.0
        state[at + GATE_COUNT] = count
        if count * alpha < 1.0:
            alpha = 1.0 / count
        err = y - predicted
        state[at + MS_SIG] += alpha * (y * y - state[at + MS_SIG])
        state[at + MS_ERR] += alpha * (err * err - state[at + MS_ERR])
    since = state[at + SINCE_FIT] + 1.0
    if n >= c[k + C_MIN_SAMPLES] and (since >= c[k + C_REFIT] or state[at + FITTED] == 0.0):
        _refit(c, k, state, at)
        since = 0.0
    state[at + SINCE_FIT] = since


@kernel
def base_predictor_forecast(
    c: NDArray[np.float64],
    k: int,
    state: NDArray[np.float64],
    at: int,
    out: NDArray[np.float64],
    out_at: int,
    steps: int,
) -> bool:
    """Write the forecasts of the next ``steps`` samples to ``out[out_at:]``; False (and
    zeros) before the first fit.

    Also keeps the forecast ``gate_steps`` ahead for the self-score (``steps`` must reach
    that far for it to count).
    """
    if state[at + FITTED] == 0.0:
        for j in range(steps):
            out[out_at + j] = 0.0
        return False
    p, _, _, _, gate_at, _, _ = _layout(c, k)
    a_at = at + AR_COEF
    gate = int(c[k + C_GATE_STEPS])
    n = int(state[at + N_SAMPLES])
    for j in range(steps):
        # Regressor i of forecast j: forecast j-1-i while that is ahead, else a sample.
        s = 0.0
        for i in range(p):
            back = j - 1 - i
            v = out[out_at + back] if back >= 0 else _sample(c, k, state, at, -back - 1)
            s += state[a_at + i] * v
        if not math.isfinite(s):
            s = 0.0
        out[out_at + j] = s
        if j == gate - 1:
            state[at + gate_at + (n + gate) % gate] = s
    return True


@kernel
def base_predictor_ratio(
    c: NDArray[np.float64], k: int, state: NDArray[np.float64], at: int
) -> float:
    """Mean square of the ``gate_steps``-ahead forecast error over that of the signal
    (1 before ``gate_min`` forecasts have been scored)."""
    ms_sig = state[at + MS_SIG]
    if state[at + GATE_COUNT] < c[k + C_GATE_MIN] or not ms_sig > 0.0:
        return 1.0
    return state[at + MS_ERR] / ms_sig
