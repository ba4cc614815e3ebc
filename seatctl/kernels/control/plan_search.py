"""Receding-horizon search over current plans, resumable tick by tick.

A plan is a sequence of ``blocks`` current levels, each held for ``block_ticks`` ticks,
then held at its last level for ``tail_ticks`` more. The search integrates the law's
model of the seat through each candidate from the state at which the plan starts to reach
the coil (the actuator's delay and the plan's own latency are integrated before, once,
by the caller) and scores it by the sum of squares of the Wk-weighted seat acceleration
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
"""

from __future__ import annotations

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
    tail_ticks: int,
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
    block_ticks, tail_ticks
        Length of a block and of the held tail [ticks].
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
            rollout(
                model,
                inv_mass,
                wk,
                kw,
                s,
                dst,
                current,
                zdd,
                z_at + lvl * block_ticks,
                block_ticks,
                lag_step,
                h,
            )
            used += block_ticks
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
        rollout(
            model,
            inv_mass,
            wk,
            kw,
            s,
            tail_at,
            current,
            zdd,
            z_at + n_blocks * block_ticks,
            tail_ticks,
            lag_step,
            h,
        )
        used += tail_ticks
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


def search_steps_worst(n_blocks: int, n_levels: int, block_ticks: int, tail_ticks: int) -> int:
    """Integration steps of one whole decision without any pruning (the budget's basis)."""
    blocks = sum(n_levels**j for j in range(1, n_blocks + 1)) * block_ticks
    leaves = n_levels**n_blocks * tail_ticks
    warm = n_blocks * block_ticks + tail_ticks
    return blocks + leaves + warm
