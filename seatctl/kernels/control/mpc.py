"""The predictive semi-active law (``mpc``): a receding-horizon search over current plans.

Every block of ``block_ticks`` ticks (10 ms) the law decides the current of a block that
starts one block later, so that the decision can be spread over the ticks of the block
in between:

1. The block's mean base acceleration goes into an online AR model of the road
   (:mod:`seatctl.kernels.control.base_predictor`), which forecasts it over the horizon.
2. The law's model of the seat, with the identified seated mass, is integrated from the
   estimated state through what is already on its way to the coil: the commands in the
   transport delay and the block now being played. That is where the plan starts to act.
3. From there :mod:`seatctl.kernels.control.plan_search` walks the plans of ``blocks`` blocks over
   ``levels`` currents from 0 to I_max (block j lasting j + 1 blocks when they grow; tail
   held at the last block's level up to the horizon), a slice per tick, and keeps the one
   with the least Wk-weighted seat acceleration; at the next block boundary its first
   block is played.

The actuator the law assumes (transport delay in whole ticks and the coil lag) is its
own model of the pipeline, the same the mass identification uses. Its coil-current model
is driven by its own commands, so a watchdog cut has to be told (:func:`mpc_output_cut`).

A gate falls back to the best constant behaviour when the road is not predictable: the
AR model scores its own forecasts ``gate_steps`` ahead, and while the error's mean
square exceeds ``gate_off`` times the signal's the law plays a constant instead of its
plan; it returns to the plan below ``gate_on`` (a hysteresis, so that a ratio near the
threshold does not toggle the law every block). The constant is the better of the two
the search itself chooses between, the free seat (0 A) or the held one (I_max), judged
by :func:`mpc_fallback_current` on the running Wk-weighted mean squares of the law's
model of the free seat and of the base (the held seat all but follows the base). Not the
passive gate's ramp: its intermediate currents ride worse than either end, and its
thresholds are set for ``abcc``.

The kernels work on a block of the controller's state starting at ``at`` and on the
coefficients ``c[k:]`` laid out by :func:`mpc_coefficients`; they allocate nothing.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from seatctl.kernels.control.base_predictor import COEF_SIZE as AR_COEF_SIZE
from seatctl.kernels.control.base_predictor import (
    FITTED,
    base_predictor_add,
    base_predictor_coefficients,
    base_predictor_forecast,
    base_predictor_latest,
    base_predictor_ratio,
    base_predictor_state_size,
)
from seatctl.kernels.control.mass_estimate import biquad_step
from seatctl.kernels.control.passive_gate import C_HIGH_PASS, passive_gate_coefficients
from seatctl.kernels.control.plan_search import (
    LEVEL_SIZE,
    MODE_DONE,
    MODE_WARM,
    S_COST,
    S_IA,
    S_Q,
    S_QD,
    S_WK,
    T_STEPS,
    TAIL_SIZE,
    block_start,
    rollout,
    search_slice,
    search_steps_worst,
    tail_coefficients,
)
from seatctl.kernels.jit import kernel
from seatctl.kernels.layout import declare_layout
from seatctl.kernels.model.plant import PlantParams

# Layout of the law's coefficients, relative to their start; the O_* are offsets of the
# arrays in its state block, K_AR the predictor's own coefficient block.
_COEF = declare_layout(
    "mpc coefficients",
    ("block_ticks", 1),
    ("blocks", 1),
    ("levels", 1),
    ("growing", 1),
    ("tail_ticks", 1),
    ("delay_ticks", 1),
    ("lag_step", 1),
    ("period", 1),
    ("budget", 1),
    ("gate_off", 1),
    ("gate_on", 1),
    ("prefix_ticks", 1),
    ("forecast_steps", 1),
    ("i_max", 1),
    ("ring", 1),
    ("plan", 1),
    ("best", 1),
    ("digits", 1),
    ("ctl", 1),
    ("levels_at", 1),
    ("zdd", 1),
    ("forecast", 1),
    ("ar_at", 1),
    ("state_size", 1),
    ("tail", TAIL_SIZE),
    ("ar", AR_COEF_SIZE),
)
K_BLOCK_TICKS = _COEF["block_ticks"]
K_BLOCKS = _COEF["blocks"]
K_LEVELS = _COEF["levels"]
K_GROWING = _COEF["growing"]
K_TAIL_TICKS = _COEF["tail_ticks"]
K_DELAY_TICKS = _COEF["delay_ticks"]
K_LAG_STEP = _COEF["lag_step"]
K_PERIOD = _COEF["period"]
K_BUDGET = _COEF["budget"]
K_GATE_OFF = _COEF["gate_off"]
K_GATE_ON = _COEF["gate_on"]
K_PREFIX_TICKS = _COEF["prefix_ticks"]
K_FORECAST_STEPS = _COEF["forecast_steps"]
K_I_MAX = _COEF["i_max"]
O_RING = _COEF["ring"]
O_PLAN = _COEF["plan"]
O_BEST = _COEF["best"]
O_DIGITS = _COEF["digits"]
O_CTL = _COEF["ctl"]
O_LEVELS = _COEF["levels_at"]
O_ZDD = _COEF["zdd"]
O_FORECAST = _COEF["forecast"]
O_AR = _COEF["ar_at"]
K_STATE_SIZE = _COEF["state_size"]
K_TAIL = _COEF["tail"]
K_AR = _COEF["ar"]
COEF_SIZE = _COEF.size

# Scalars at the start of the state block.
_STATE = declare_layout(
    "mpc state scalars",
    ("phase", 1),
    ("i_model", 1),
    ("cmd_pos", 1),
    ("acc_sum", 1),
    ("active", 1),
    ("block_current", 1),
    ("wk_now", 6),  # three biquads, two states each
    ("started", 1),
    ("fallback_free", 1),  # 1: the fallback is the free seat (0 A), 0: the held one
)
PHASE = _STATE["phase"]
I_MODEL = _STATE["i_model"]
CMD_POS = _STATE["cmd_pos"]
ACC_SUM = _STATE["acc_sum"]
ACTIVE = _STATE["active"]
BLOCK_CURRENT = _STATE["block_current"]
WK_NOW = _STATE["wk_now"]
STARTED = _STATE["started"]
FALLBACK_FREE = _STATE["fallback_free"]
SCALARS = _STATE.size

#: Half-width of the fallback's hysteresis on the free/held r.m.s. ratio.
FALLBACK_HYSTERESIS = 0.02


def mpc_coefficients(
    *,
    period_s: float,
    i_max_a: float,
    block_s: float,
    blocks: int,
    levels: int,
    growing_blocks: bool,
    horizon_s: float,
    tail_step_s: float,
    steps_per_tick: int,
    delay_s: float,
    lag_s: float,
    ar_order: int,
    ar_window_s: float,
    ar_refit_s: float,
    gate_horizon_s: float,
    gate_window_s: float,
    gate_ratio: float,
) -> NDArray[np.float64]:
    """Discretise the law for the control period.

    Parameters
    ----------
    period_s
        Control period [s].
    i_max_a
        Highest current a plan may use [A] (the watchdog's limit).
    block_s
        Length of a plan block, the decision period and the AR sample time [s].
    blocks, levels
        Blocks per plan; currents per block, evenly spaced from 0 to ``i_max_a``.
    growing_blocks
        Block j of a plan lasts j + 1 blocks (move blocking); else each lasts one.
    horizon_s
        How far the score looks past the moment the plan reaches the coil [s].
    tail_step_s
        Integration step over the held tail of the horizon [s] (whole ticks).
    steps_per_tick
        Model steps the search may take per tick; 0: enough for the whole walk without
        pruning. Below that, a walk cut short plays the best plan found so far (the
        previous plan, shifted, is always evaluated first).
    delay_s, lag_s
        Transport delay (rounded to whole ticks) and coil time constant the law assumes [s].
    ar_order, ar_window_s, ar_refit_s
        Order of the road's AR model, its least-squares window and refit period [s].
    gate_horizon_s, gate_window_s
        How far ahead the predictor scores itself, and the averaging time of that score [s].
    gate_ratio
        Error/signal mean-square ratio above which the law falls back to a constant.

    Returns
    -------
    numpy.ndarray
        ``COEF_SIZE`` values, layout ``K_*`` / ``O_*``.
    """
    block = max(int(round(block_s / period_s)), 1)
    delay = int(round(delay_s / period_s))
    plan_ticks = block_start(blocks, block, growing_blocks)
    tail = max(int(round(horizon_s / period_s)) - plan_ticks, 1)
    stride = max(int(round(tail_step_s / period_s)), 1)
    # The Wk biquads are the passive gate's, which mpc_step is handed at run time.
    wk = passive_gate_coefficients(
        period_s=period_s, enabled=True, window_s=1.0, decide_s=0.0, ratio_start=1.0, ratio_end=0.5
    )
    lag_step = 1.0 - math.exp(-period_s / lag_s) if lag_s > 0.0 else 1.0
    tail_c = tail_coefficients(wk, C_HIGH_PASS, tail_ticks=tail, stride=stride, lag_step=lag_step)
    tail = int(tail_c[T_STEPS]) * stride  # whole coarse steps
    prefix = delay + block
    total = prefix + plan_ticks + tail
    forecast = -(-total // block) + 2
    c = np.zeros(COEF_SIZE)
    c[K_BLOCK_TICKS] = block
    c[K_BLOCKS] = blocks
    c[K_LEVELS] = levels
    c[K_GROWING] = 1.0 if growing_blocks else 0.0
    c[K_TAIL_TICKS] = tail
    c[K_DELAY_TICKS] = delay
    c[K_LAG_STEP] = lag_step
    c[K_PERIOD] = period_s
    # The whole walk without pruning fits in one block's ticks; the boundary tick also
    # forecasts and integrates the prefix.
    worst_steps = search_steps_worst(blocks, levels, block, int(tail_c[T_STEPS]), growing_blocks)
    worst = -(-worst_steps // block)
    c[K_BUDGET] = worst if steps_per_tick <= 0 else min(steps_per_tick, worst)
    c[K_GATE_OFF] = gate_ratio
    c[K_GATE_ON] = 0.9 * gate_ratio
    c[K_PREFIX_TICKS] = prefix
    c[K_FORECAST_STEPS] = forecast
    c[K_I_MAX] = i_max_a
    block_samples = block * period_s
    ar = base_predictor_coefficients(
        order=ar_order,
        window=int(round(ar_window_s / block_samples)),
        refit=int(round(ar_refit_s / block_samples)),
        min_samples=max(4 * ar_order, int(round(1.0 / block_samples))),
        ridge=1e-6,
        gate_steps=max(int(round(gate_horizon_s / block_samples)), 1),
        gate_alpha=min(1.0, block_samples / gate_window_s),
        # A quarter of the score's averaging time: enough forecasts that one lucky stretch
        # of road cannot open the gate.
        gate_min=int(round(0.25 * gate_window_s / block_samples)),
    )
    c[K_TAIL:K_AR] = tail_c
    c[K_AR:] = ar
    o = SCALARS
    c[O_RING] = o
    o += max(delay, 1)
    c[O_PLAN] = o
    o += blocks
    c[O_BEST] = o
    o += blocks
    c[O_DIGITS] = o
    o += blocks
    c[O_CTL] = o
    o += 3
    c[O_LEVELS] = o
    o += (blocks + 2) * LEVEL_SIZE  # the last one is the tail's scratch
    c[O_ZDD] = o
    o += total
    c[O_FORECAST] = o
    o += forecast + 1
    c[O_AR] = o
    o += base_predictor_state_size(ar)
    c[K_STATE_SIZE] = o
    return c


def mpc_state_size(c: NDArray[np.float64], k: int = 0) -> int:
    """Length of the law's state block for coefficients ``c[k:]``."""
    return int(c[k + K_STATE_SIZE])


@kernel
def mpc_reset(c: NDArray[np.float64], k: int, state: NDArray[np.float64], at: int) -> None:
    """Nothing known: no samples, no plan, the coil believed at 0 A, no search running."""
    for j in range(int(c[k + K_STATE_SIZE])):
        state[at + j] = 0.0
    state[at + int(c[k + O_CTL])] = MODE_DONE


@kernel
def mpc_output_cut(c: NDArray[np.float64], k: int, state: NDArray[np.float64], at: int) -> None:
    """The watchdog wrote 0 A instead of the last command: believe that instead."""
    delay = int(c[k + K_DELAY_TICKS])
    if delay > 0:
        pos = int(state[at + CMD_POS])
        last = pos - 1 if pos > 0 else delay - 1
        state[at + int(c[k + O_RING]) + last] = 0.0


@kernel
def mpc_fallback_current(
    state: NDArray[np.float64],
    at: int,
    ms_free: float,
    ms_held: float,
    is_decided: bool,
    i_max_a: float,
) -> float:
    """The constant the law falls back to [A]: 0 where the free seat rides better, else I_max.

    Parameters
    ----------
    state, at
        Controller state and the start of the law's block (the choice is kept there).
    ms_free, ms_held
        Running mean squares of the Wk-weighted acceleration of the model free seat and
        of the held seat (the base) [(m/s^2)^2].
    is_decided
        False while those means are too young to judge (the held seat is played then).
    i_max_a
        The held seat's current [A].
    """
    if not (is_decided and ms_held > 0.0 and math.isfinite(ms_free)):
        state[at + FALLBACK_FREE] = 0.0
        return i_max_a
    # Mean squares compared against the squared ratio band: no square root per tick.
    low = (1.0 - FALLBACK_HYSTERESIS) ** 2
    high = (1.0 + FALLBACK_HYSTERESIS) ** 2
    if ms_free < low * ms_held:
        state[at + FALLBACK_FREE] = 1.0
    elif ms_free > high * ms_held:
        state[at + FALLBACK_FREE] = 0.0
    return 0.0 if state[at + FALLBACK_FREE] != 0.0 else i_max_a


@kernel
def _start_decision(
    c: NDArray[np.float64],
    k: int,
    kw: int,
    model: PlantParams,
    state: NDArray[np.float64],
    at: int,
    q: float,
    qd: float,
    inv_mass: float,
) -> None:
    # Forecast the road, integrate the prefix (what is already on its way to the coil)
    # and set the walk up with the last plan shifted by one block as its first candidate.
    ctl = at + int(c[k + O_CTL])
    ar_at = at + int(c[k + O_AR])
    block = int(c[k + K_BLOCK_TICKS])
    blocks = int(c[k + K_BLOCKS])
    forecast_at = at + int(c[k + O_FORECAST])
    n_forecast = int(c[k + K_FORECAST_STEPS])
    if not base_predictor_forecast(c, k + K_AR, state, ar_at, state, forecast_at + 1, n_forecast):
        state[ctl] = MODE_DONE
        return
    state[forecast_at] = base_predictor_latest(c, k + K_AR, state, ar_at)
    # Linear interpolation between block centres: sample n (the newest) is centred
    # (block + 1) / 2 ticks before now, forecast j at j * block + (block - 1) / 2.
    zdd_at = at + int(c[k + O_ZDD])
    prefix = int(c[k + K_PREFIX_TICKS])
    growing = c[k + K_GROWING] != 0.0
    total = prefix + block_start(blocks, block, growing) + int(c[k + K_TAIL_TICKS])
    for t in range(total):
        u = (t - 0.5 * (block - 1)) / block
        j = int(math.floor(u))
        f = u - j
        a = state[forecast_at + 1 + j]
        b = state[forecast_at + 2 + j]
        state[zdd_at + t] = a + f * (b - a)
    lv = at + int(c[k + O_LEVELS])
    state[lv + S_Q] = q
    state[lv + S_QD] = qd
    state[lv + S_IA] = state[at + I_MODEL]
    for j in range(6):
        state[lv + S_WK + j] = state[at + WK_NOW + j]
    state[lv + S_COST] = 0.0
    lag_step = c[k + K_LAG_STEP]
    h = c[k + K_PERIOD]
    delay = int(c[k + K_DELAY_TICKS])
    ring = at + int(c[k + O_RING])
    pos = int(state[at + CMD_POS])
    for t in range(delay):
        slot = pos + t
        if slot >= delay:
            slot -= delay
        u = state[ring + slot]
        rollout(model, inv_mass, c, kw, state, lv, u, state, zdd_at + t, 1, lag_step, h)
    u = state[at + BLOCK_CURRENT]
    rollout(model, inv_mass, c, kw, state, lv, u, state, zdd_at + delay, block, lag_step, h)
    state[lv + S_COST] = 0.0  # the prefix scores the same for every plan
    plan = at + int(c[k + O_PLAN])
    digits = at + int(c[k + O_DIGITS])
    for i in range(blocks):
        state[digits + i] = state[plan + min(i + 1, blocks - 1)]
    state[ctl] = MODE_WARM
    state[ctl + 1] = 0.0
    state[ctl + 2] = math.inf


@kernel
def mpc_step(
    c: NDArray[np.float64],
    k: int,
    kw: int,
    model: PlantParams,
    state: NDArray[np.float64],
    at: int,
    acc_seat: float,
    acc_base: float,
    q: float,
    qd: float,
    mass_kg: float,
    fallback_a: float,
) -> float:
    """Commanded current [A] for this tick.

    Parameters
    ----------
    c, k
        Coefficient vector and the start of the law's block in it.
    kw
        Start of the three Wk biquads in ``c`` (the passive gate's).
    model
        The law's plant model (force ratios, spring, damper).
    state, at
        Controller state and the start of the law's block, updated in place.
    acc_seat, acc_base
        Measured seat and base accelerations, offsets removed [m/s^2].
    q, qd
        Estimated relative displacement [m] and velocity [m/s].
    mass_kg
        Identified seated mass [kg].
    fallback_a
        The constant behaviour to play while the road is not predictable [A].
    """
    block = int(c[k + K_BLOCK_TICKS])
    blocks = int(c[k + K_BLOCKS])
    ar_at = at + int(c[k + O_AR])
    if not math.isfinite(fallback_a):
        fallback_a = 0.0
    inv_mass = 1.0 / mass_kg if mass_kg > 0.0 and math.isfinite(mass_kg) else 0.0
    if not (math.isfinite(acc_seat) and math.isfinite(q) and math.isfinite(qd)):
        acc_seat = q = qd = 0.0
    if not math.isfinite(acc_base):
        acc_base = 0.0
    w = at + WK_NOW
    y = biquad_step(c, kw, state, w, acc_seat)
    y = biquad_step(c, kw + 5, state, w + 2, y)
    biquad_step(c, kw + 10, state, w + 4, y)
    phase = int(state[at + PHASE])
    plan = at + int(c[k + O_PLAN])
    level_step = c[k + K_I_MAX] / max(c[k + K_LEVELS] - 1.0, 1.0)
    if phase == 0:
        if state[at + STARTED] != 0.0:  # a whole block has been summed
            base_predictor_add(c, k + K_AR, state, ar_at, state[at + ACC_SUM] / block)
        state[at + STARTED] = 1.0
        state[at + ACC_SUM] = 0.0
        best = at + int(c[k + O_BEST])
        for i in range(blocks):
            state[plan + i] = state[best + i]
        ratio = base_predictor_ratio(c, k + K_AR, state, ar_at)
        fitted = state[ar_at + FITTED] != 0.0
        if not fitted or ratio > c[k + K_GATE_OFF]:
            state[at + ACTIVE] = 0.0
        elif ratio < c[k + K_GATE_ON]:
            state[at + ACTIVE] = 1.0
        if state[at + ACTIVE] != 0.0:
            state[at + BLOCK_CURRENT] = level_step * state[plan]
        else:
            state[at + BLOCK_CURRENT] = fallback_a
        _start_decision(c, k, kw, model, state, at, q, qd, inv_mass)
    state[at + ACC_SUM] += acc_base
    command = state[at + BLOCK_CURRENT] if state[at + ACTIVE] != 0.0 else fallback_a
    ctl = at + int(c[k + O_CTL])
    if state[ctl] != MODE_DONE:
        search_slice(
            model,
            inv_mass,
            c,
            kw,
            state,
            at + int(c[k + O_LEVELS]),
            at + int(c[k + O_DIGITS]),
            at + int(c[k + O_BEST]),
            ctl,
            blocks,
            int(c[k + K_LEVELS]),
            level_step,
            block,
            c[k + K_GROWING] != 0.0,
            k + K_TAIL,
            state,
            at + int(c[k + O_ZDD]) + int(c[k + K_PREFIX_TICKS]),
            c[k + K_LAG_STEP],
            c[k + K_PERIOD],
            int(c[k + K_BUDGET]),
        )
    # The coil model: this tick it is driven by the command issued a delay ago.
    delay = int(c[k + K_DELAY_TICKS])
    if delay > 0:
        ring = at + int(c[k + O_RING])
        pos = int(state[at + CMD_POS])
        driving = state[ring + pos]
        state[ring + pos] = command
        state[at + CMD_POS] = pos + 1 if pos + 1 < delay else 0
    else:
        driving = command
    state[at + I_MODEL] += c[k + K_LAG_STEP] * (driving - state[at + I_MODEL])
    state[at + PHASE] = phase + 1 if phase + 1 < block else 0
    return command
