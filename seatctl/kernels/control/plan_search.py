"""Receding-horizon search over current plans, resumable tick by tick.

A plan is a sequence of ``blocks`` current levels, each held for a block, then held at
its last level for ``tail_ticks`` more. Blocks are ``block_ticks`` long, or with
``growing`` block j lasts j + 1 of them (10, 20, 30 ms: move blocking): only the first
block is ever played before the law decides again, so the later ones need only sketch
what follows, and a plan that reaches twice as far for the same number of candidates
rides better than a uniform one (over eight seeds EM1's VDV 0.5 to 1 point lower at the
same FW-RMS, EM3's FW-RMS 0.1 % lower). The search integrates the law's model of the
seat through each candidate from the state at which the plan starts to reach the coil
(the actuator's delay and the plan's own latency are integrated before, once, by the
caller) and scores it by the sum of squares of the Wk-weighted seat acceleration
(ISO 2631-1's weighting, as the gate's), the quantity FW-RMS measures.

The candidates are walked as an odometer over the block digits, depth first: the model
state after each block is kept per level, so candidates that share their first j blocks
share that integration. The score only grows along a plan, so a partial plan already
scoring above the best complete one cannot win and its whole subtree is skipped (branch
and bound; the result is the brute-force optimum). The previous decision's plan, shifted
by one block, is evaluated first so that the bound is tight from the start.

The walk stops after a budget of integration steps and resumes on the next call from
where it stopped: the caller spreads one decision over the ticks of a block.

Each level state holds q, q', the coil current, the six Wk filter states and the score.

The held tail is most of a plan's length and of the search's work, but the seat has
settled into the held level's behaviour there, so it is integrated with a coarse step of
``stride`` ticks (:func:`rollout_tail`): the velocity linearly implicit in the damping
(at the held maximum current the damper's slope times a 10 ms step is far above the
explicit methods' stability limit, and an implicit step stays bounded and settles as the
locked seat does), the seat acceleration held over the step, and the 1 ms Wk filter
advanced and scored exactly for that held input (its state maps one to one, so the fine
blocks hand over to the tail without a transient).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from seatctl.kernels.control.mass_estimate import biquad_step
from seatctl.kernels.jit import kernel
from seatctl.kernels.layout import declare_layout
from seatctl.kernels.model.plant import PlantParams, suspension_force

#: Values per level state: q, q', coil current, Wk filter (3 biquads x 2), score.
_LEVEL = declare_layout(
    "plan search level state", ("q", 1), ("qd", 1), ("ia", 1), ("wk", 6), ("cost", 1)
)
S_Q = _LEVEL["q"]
S_QD = _LEVEL["qd"]
S_IA = _LEVEL["ia"]
S_WK = _LEVEL["wk"]
S_COST = _LEVEL["cost"]
LEVEL_SIZE = _LEVEL.size

#: Layout of the tail's coefficient block: coarse steps, ticks per step, the coil lag
#: over a step, then the Wk filter over a step (state transition, input, score form).
_TAIL = declare_layout(
    "plan search tail coefficients",
    ("steps", 1),
    ("stride", 1),
    ("lag_step", 1),
    ("phi", 36),  # 6 x 6 Wk state transition over a step
    ("gamma", 6),  # its input column
    ("score", 49),  # 7 x 7 quadratic score form
)
T_STEPS = _TAIL["steps"]
T_STRIDE = _TAIL["stride"]
T_LAG_STEP = _TAIL["lag_step"]
T_PHI = _TAIL["phi"]
T_GAMMA = _TAIL["gamma"]
T_SCORE = _TAIL["score"]
TAIL_SIZE = _TAIL.size

#: A coarse tail step's work in fine steps (two force evaluations and the 7 x 7 score).
TAIL_STEP_COST = 4

#: Search modes.
MODE_WARM, MODE_WALK, MODE_DONE = 0.0, 1.0, 2.0


@kernel
def rollout(
    model: PlantParams,
    inv_mass: float,
    wk: NDArray[np.float64],
    kw: int,
    s: NDArray[np.float64],
    at: int,
    current_a: float,
    zdd: NDArray[np.float64],
    z_at: int,
    steps: int,
    lag_step: float,
    h: float,
) -> None:
    """Integrate the model ``steps`` ticks with the coil driven at ``current_a``.

    Semi-implicit Euler at the tick, the coil's first-order lag discretised exactly for
    the held input, the damper force at the coil's mean current over the tick. At the
    maximum current the stiffest mode (about 350 1/s at 60 kg) times the 1 ms step is
    far inside the method's stability limit of 2.

    Parameters
    ----------
    model, inv_mass
        The law's plant model and 1 / its seated mass [1/kg].
    wk, kw
        Coefficients of the three Wk biquads, contiguous from ``wk[kw]``.
    s, at
        Level state (``LEVEL_SIZE`` values at ``s[at]``), advanced in place.
    current_a
        Current at the coil driver's input [A].
    zdd, z_at
        Base acceleration per tick [m/s^2], from ``zdd[z_at]``.
    steps
        Ticks to integrate.
    lag_step
        1 - exp(-h / tau_mr) (1: no lag).
    h
        Tick [s].
    """
    q = s[at + S_Q]
    qd = s[at + S_QD]
    ia = s[at + S_IA]
    cost = s[at + S_COST]
    w = at + S_WK
    for j in range(steps):
        ia_next = ia + lag_step * (current_a - ia)
        acc = suspension_force(q, qd, 0.5 * (ia + ia_next), model) * inv_mass
        ia = ia_next
        qd += h * (acc - zdd[z_at + j])
        q += h * qd
        y = biquad_step(wk, kw, s, w, acc)
        y = biquad_step(wk, kw + 5, s, w + 2, y)
        y = biquad_step(wk, kw + 10, s, w + 4, y)
        cost += y * y
    s[at + S_Q] = q
    s[at + S_QD] = qd
    s[at + S_IA] = ia
    s[at + S_COST] = cost


def tail_coefficients(
    wk: NDArray[np.float64], kw: int, *, tail_ticks: int, stride: int, lag_step: float
) -> NDArray[np.float64]:
    """The coarse tail's coefficient block for :func:`rollout_tail`.

    Parameters
    ----------
    wk, kw
        The three 1 ms Wk biquads, contiguous from ``wk[kw]`` (as for :func:`rollout`).
    tail_ticks
        Length of the tail [ticks]; rounded up to whole steps.
    stride
        Ticks per coarse step.
    lag_step
        1 - exp(-h / tau_mr) of one tick (1: no lag).

    Returns
    -------
    numpy.ndarray
        ``TAIL_SIZE`` values, layout ``T_*``.
    """
    # The cascade of the three DF2T biquads as one linear map of (6 states, input):
    # its columns are the images of the unit vectors, found by running the filter.
    step = np.zeros((7, 7))
    for col in range(7):
        x = np.zeros(6)
        u = 0.0
        if col < 6:
            x[col] = 1.0
        else:
            u = 1.0
        y = u
        for b in range(3):
            c = wk[kw + 5 * b : kw + 5 * b + 5]
            out = c[0] * y + x[2 * b]
            x[2 * b] = c[1] * y - c[3] * out + x[2 * b + 1]
            x[2 * b + 1] = c[2] * y - c[4] * out
            y = out
        step[:6, col] = x
        step[6, col] = y  # the output of the tick, before the states advance
    a, b_in = step[:6, :6], step[:6, 6]
    c_out, d_out = step[6, :6], step[6, 6]
    phi = np.eye(6)
    gamma = np.zeros(6)
    score = np.zeros((7, 7))
    for _ in range(stride):
        row = np.concatenate([c_out @ phi, [c_out @ gamma + d_out]])
        score += np.outer(row, row)
        gamma = a @ gamma + b_in
        phi = a @ phi
    t = np.zeros(TAIL_SIZE)
    t[T_STEPS] = -(-max(tail_ticks, 1) // stride)
    t[T_STRIDE] = stride
    t[T_LAG_STEP] = 1.0 - (1.0 - lag_step) ** stride
    t[T_PHI : T_PHI + 36] = phi.ravel()
    t[T_GAMMA : T_GAMMA + 6] = gamma
    t[T_SCORE : T_SCORE + 49] = score.ravel()
    return t


@kernel
def _force_slope(q: float, qd: float, current_a: float, model: PlantParams) -> float:
    # d(suspension force)/dq' [N s/m] of paper eq. 5-7 and 9: the spring's viscous term
    # and the damper's, whose tanh part is the stiff one at high current.
    d = model.damper
    m = math.tanh(d.alpha3 * (model.r_d * qd + d.k * model.r_d * q))
    damper = (d.k1 * current_a + d.b1) * d.alpha3 * (1.0 - m * m) + d.k2 * current_a + d.b2
    return -(model.r_s * model.r_s * model.spring.c_r + model.r_d * model.r_d * damper)


@kernel
def rollout_tail(
    model: PlantParams,
    inv_mass: float,
    t: NDArray[np.float64],
    kt: int,
    s: NDArray[np.float64],
    at: int,
    current_a: float,
    zdd: NDArray[np.float64],
    z_at: int,
    h: float,
) -> None:
    """Integrate the held tail in coarse steps with the coil driven at ``current_a``.

    Parameters
    ----------
    model, inv_mass
        The law's plant model and 1 / its seated mass [1/kg].
    t, kt
        The tail's coefficient block at ``t[kt]`` (:func:`tail_coefficients`).
    s, at
        Level state (``LEVEL_SIZE`` values at ``s[at]``), advanced in place.
    current_a
        Current at the coil driver's input [A].
    zdd, z_at
        Base acceleration per tick [m/s^2], from ``zdd[z_at]`` (``steps * stride`` of them).
    h
        Tick [s].
    """
    steps = int(t[kt + T_STEPS])
    stride = int(t[kt + T_STRIDE])
    lag_step = t[kt + T_LAG_STEP]
    big_h = stride * h
    q = s[at + S_Q]
    qd = s[at + S_QD]
    ia = s[at + S_IA]
    cost = s[at + S_COST]
    w = at + S_WK
    phi = kt + T_PHI
    gamma = kt + T_GAMMA
    score = kt + T_SCORE
    for j in range(steps):
        ia_next = ia + lag_step * (current_a - ia)
        i_mid = 0.5 * (ia + ia_next)
        ia = ia_next
        acc = suspension_force(q, qd, i_mid, model) * inv_mass
        slope = _force_slope(q, qd, i_mid, model) * inv_mass
        z = zdd[z_at + j * stride + stride // 2]
        qd_next = qd + big_h * (acc - z) / (1.0 - big_h * slope)
        acc = (qd_next - qd) / big_h + z  # the step's own seat acceleration
        qd = qd_next
        q += big_h * qd
        # The exact 1 ms filter over the step for the held input: score (the quadratic
        # form in the six filter states and the input), then advance the states.
        quad = t[score + 48] * acc * acc
        for r in range(6):
            row = 2.0 * t[score + 7 * r + 6] * acc
            for col in range(6):
                row += t[score + 7 * r + col] * s[w + col]
            quad += s[w + r] * row
        cost += quad
        y0 = t[gamma] * acc
        y1 = t[gamma + 1] * acc
        y2 = t[gamma + 2] * acc
        y3 = t[gamma + 3] * acc
        y4 = t[gamma + 4] * acc
        y5 = t[gamma + 5] * acc
        for col in range(6):
            xc = s[w + col]
            y0 += t[phi + col] * xc
            y1 += t[phi + 6 + col] * xc
            y2 += t[phi + 12 + col] * xc
            y3 += t[phi + 18 + col] * xc
            y4 += t[phi + 24 + col] * xc
            y5 += t[phi + 30 + col] * xc
        s[w], s[w + 1], s[w + 2] = y0, y1, y2
        s[w + 3], s[w + 4], s[w + 5] = y3, y4, y5
    s[at + S_Q] = q
    s[at + S_QD] = qd
    s[at + S_IA] = ia
    s[at + S_COST] = cost


@kernel
def block_start(j: int, block_ticks: int, growing: bool) -> int:
    """Tick at which block ``j`` of a plan starts (block ``n_blocks``: where the tail does)."""
    return block_ticks * (j * (j + 1) // 2 if growing else j)


@kernel
def _copy_level(s: NDArray[np.float64], src: int, dst: int) -> None:
    for j in range(LEVEL_SIZE):
        s[dst + j] = s[src + j]


@kernel
def _advance(digits: NDArray[np.float64], d_at: int, j: int, n_blocks: int, n_levels: int) -> int:
    # Next candidate after every plan starting with digits[:j + 1]: the first level whose
    # digit changed, or -1 when the walk is over.
    for i in range(j + 1, n_blocks):
        digits[d_at + i] = 0.0
    while j >= 0:
        digits[d_at + j] += 1.0
        if digits[d_at + j] < n_levels:
            return j
        digits[d_at + j] = 0.0
        j -= 1
    return -1


@kernel
def search_slice(
    model: PlantParams,
    inv_mass: float,
    wk: NDArray[np.float64],
    kw: int,
    s: NDArray[np.float64],
    levels_at: int,
    digits_at: int,
    best_at: int,
    ctl_at: int,
    n_blocks: int,
    n_levels: int,
    level_step_a: float,
    block_ticks: int,
    growing: bool,
    kt: int,
    zdd: NDArray[np.float64],
    z_at: int,
    lag_step: float,
    h: float,
    budget: int,
) -> int:
    """Continue the walk for about ``budget`` integration steps; returns the steps taken.

    Parameters
    ----------
    model, inv_mass, wk, kw
        As for :func:`rollout`.
    s
        State vector holding the search's blocks.
    levels_at
        ``n_blocks + 1`` level states; the first is the state where the plan starts.
    digits_at, best_at
        The candidate's and the best plan's level indices (``n_blocks`` each).
    ctl_at
        Mode, first level to integrate, best score (three values).
    n_blocks, n_levels, level_step_a
        Plan length, levels per block, and the current between levels [A].
    block_ticks, growing
        Length of a block [ticks]; whether block j lasts j + 1 of them (:func:`block_start`).
    kt
        Start of the held tail's coefficient block in ``wk`` (:func:`tail_coefficients`).
    zdd, z_at
        Predicted base acceleration per tick from where the plan starts.
    lag_step, h
        As for :func:`rollout`.
    budget
        Integration steps to spend before returning (one segment may overrun it).
    """
    used = 0
    mode = s[ctl_at]
    lvl = int(s[ctl_at + 1])
    best = s[ctl_at + 2]
    while mode != MODE_DONE and used < budget:
        if lvl < n_blocks:
            src = levels_at + lvl * LEVEL_SIZE
            dst = src + LEVEL_SIZE
            _copy_level(s, src, dst)
            current = level_step_a * s[digits_at + lvl]
            start = block_start(lvl, block_ticks, growing)
            ticks = block_start(lvl + 1, block_ticks, growing) - start
            rollout(model, inv_mass, wk, kw, s, dst, current, zdd, z_at + start, ticks, lag_step, h)
            used += ticks
            cost = s[dst + S_COST]
            if mode == MODE_WALK and not cost < best:
                lvl = _advance(s, digits_at, lvl, n_blocks, n_levels)
                if lvl < 0:
                    mode = MODE_DONE
                continue
            lvl += 1
            continue
        end = levels_at + n_blocks * LEVEL_SIZE
        tail_at = end + LEVEL_SIZE  # scratch beyond the last level
        _copy_level(s, end, tail_at)
        current = level_step_a * s[digits_at + n_blocks - 1]
        tail_start = z_at + block_start(n_blocks, block_ticks, growing)
        rollout_tail(model, inv_mass, wk, kt, s, tail_at, current, zdd, tail_start, h)
        used += int(wk[kt + T_STEPS]) * TAIL_STEP_COST
        cost = s[tail_at + S_COST]
        if cost < best:
            best = cost
            for i in range(n_blocks):
                s[best_at + i] = s[digits_at + i]
        if mode == MODE_WARM:
            for i in range(n_blocks):
                s[digits_at + i] = 0.0
            lvl = 0
            mode = MODE_WALK
        else:
            lvl = _advance(s, digits_at, n_blocks - 1, n_blocks, n_levels)
            if lvl < 0:
                mode = MODE_DONE
    s[ctl_at] = mode
    s[ctl_at + 1] = lvl
    s[ctl_at + 2] = best
    return used


def search_steps_worst(
    n_blocks: int, n_levels: int, block_ticks: int, tail_steps: int, growing: bool = False
) -> int:
    """Integration steps of one whole decision without any pruning (the budget's basis),
    a coarse tail step counted as ``TAIL_STEP_COST`` fine ones."""
    tail = tail_steps * TAIL_STEP_COST
    lengths = [
        block_start(j + 1, block_ticks, growing) - block_start(j, block_ticks, growing)
        for j in range(n_blocks)
    ]
    blocks = sum(n_levels ** (j + 1) * lengths[j] for j in range(n_blocks))
    leaves = n_levels**n_blocks * tail
    warm = sum(lengths) + tail
    return blocks + leaves + warm
