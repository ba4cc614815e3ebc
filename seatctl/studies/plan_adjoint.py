"""Exact gradient of a run's weighted seat acceleration with respect to its current plan.

The objective of the clairvoyant bound is the mean square of the Wk-weighted seat
acceleration over the metrics window, J = mean(a_w[k]², k >= start), for a commanded
current given per tick. Its forward pass (:func:`forward_pass`) integrates the plant
exactly as :func:`seatctl.kernels.model.plant.plant_step` does, operation for operation and with
the plant's own force (:func:`seatctl.kernels.model.plant.suspension_force`), and keeps every RK4
stage; the tests check its states bit for bit against the plant kernel. The Wk cascade is
:func:`seatctl.metrics.weighting.wk_sos` run through the metrics' own recursion
(:func:`seatctl.metrics.sos.filter_in_place`).

The reverse pass is the adjoint of exactly those discrete operations:

- the Wk filter is linear and starts from rest, so its transpose is the same filter run
  backwards in time (reverse, filter, reverse);
- the seat acceleration at the start of each tick, F(q, q', I)/M, contributes its partial
  derivatives to the state's adjoint;
- every RK4 sub-step is differentiated stage by stage, and each stage's share goes to the
  command the delay pipeline fed it (the index rule of
  :func:`seatctl.kernels.model.plant.delayed_command`); the coil lag is the third state.

Only the partial derivatives of the force are this module's own (:func:`force_partials`);
the tests check them against finite differences of the plant's force.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from seatctl.kernels.jit import kernel
from seatctl.kernels.model.plant import PlantParams, suspension_force
from seatctl.metrics.sos import filter_in_place

#: The metrics' SOS recursion, compiled with this module's kernels so they can call it.
_filter_in_place = kernel(filter_in_place)


@kernel
def sos_filter(sos: NDArray[np.float64], x: NDArray[np.float64], out: NDArray[np.float64]) -> None:
    """Filter ``x`` from rest through second-order sections (direct form II transposed).

    :func:`seatctl.metrics.sos.filter_in_place`, the recursion behind
    :func:`seatctl.metrics.weighting.apply_wk`, on a copy: a kernel so that the
    optimiser's inner loop stays compiled.

    Parameters
    ----------
    sos
        Sections, shape (n_sections, 6), ``a0 == 1``.
    x
        Input samples.
    out
        Output samples, same length as ``x`` (may be ``x`` itself).
    """
    n = x.shape[0]
    for i in range(n):
        out[i] = x[i]
    _filter_in_place(sos, out)


@kernel
def sos_filter_transposed(
    sos: NDArray[np.float64], g: NDArray[np.float64], out: NDArray[np.float64]
) -> None:
    """Apply the transpose of :func:`sos_filter` (as a matrix on the whole record) to ``g``.

    A causal LTI filter from rest is a lower-triangular Toeplitz matrix; its transpose is
    the same filter run backwards in time.

    Parameters
    ----------
    sos
        Sections as for :func:`sos_filter`.
    g
        Adjoint of the filter's output.
    out
        Adjoint of the filter's input, same length.
    """
    n = g.shape[0]
    rev = np.empty(n)
    for i in range(n):
        rev[i] = g[n - 1 - i]
    sos_filter(sos, rev, rev)
    for i in range(n):
        out[i] = rev[n - 1 - i]


@kernel
def force_partials(
    q: float, qd: float, current_a: float, p: PlantParams
) -> tuple[float, float, float]:
    """Partial derivatives of :func:`seatctl.kernels.model.plant.suspension_force`.

    Parameters
    ----------
    q, qd
        Relative displacement [m] and velocity [m/s].
    current_a
        Current in the coil [A].
    p
        Plant parameters.

    Returns
    -------
    tuple of float
        dF/dq [N/m], dF/dq' [N s/m], dF/dI [N/A].
    """
    sp = p.spring
    dp = p.damper
    x_s = p.r_s * q
    dfs_dx = sp.k1 + 2.0 * sp.k2 * x_s + 3.0 * sp.k3 * x_s * x_s
    n = p.r_d * qd + dp.k * p.r_d * q
    m = math.tanh(dp.alpha3 * n)
    dfd_dn = (dp.k1 * current_a + dp.b1) * dp.alpha3 * (1.0 - m * m) + dp.k2 * current_a + dp.b2
    dfd_di = dp.k1 * m + dp.k2 * n
    f_q = -(p.r_s * p.r_s * dfs_dx + p.r_d * p.r_d * dp.k * dfd_dn)
    f_qd = -(p.r_s * p.r_s * sp.c_r + p.r_d * p.r_d * dfd_dn)
    f_i = -p.r_d * dfd_di
    return f_q, f_qd, f_i


@kernel
def command_index(tick: int, fraction: float, p: PlantParams) -> int:
    """Index of the command the coil driver sees at ``tick + fraction``; -1 before the first.

    The index rule of :func:`seatctl.kernels.model.plant.delayed_command`.
    """
    index = int(math.floor(tick + fraction - p.delay_ticks + 1e-9))
    return index if index >= 0 else -1


@kernel
def _command(command: NDArray[np.float64], index: int) -> float:
    return command[index] if index >= 0 else 0.0


@kernel
def _derivatives(
    q: float, qd: float, ia: float, zdd: float, u: float, p: PlantParams
) -> tuple[float, float, float]:
    # The plant's state derivative (docs/design.md 4.4) with the delayed command u given.
    current = ia if p.lag_s > 0.0 else u
    qdd = suspension_force(q, qd, current, p) / p.mass_kg - zdd
    dia = (u - ia) / p.lag_s if p.lag_s > 0.0 else 0.0
    return qd, qdd, dia


@kernel
def forward_pass(
    command: NDArray[np.float64],
    zdd: NDArray[np.float64],
    p: PlantParams,
    stages: NDArray[np.float64],
    acc: NDArray[np.float64],
) -> None:
    """Run the plant from rest under a commanded current, keeping what the adjoint needs.

    The integration is :func:`seatctl.kernels.model.plant.plant_step`'s, operation for operation
    (the tests check the states bit for bit against it), with every RK4 stage kept.

    Parameters
    ----------
    command
        Commanded current per tick [A], length n.
    zdd
        Base acceleration per tick edge [m/s^2], length n + 1.
    p
        Plant parameters.
    stages
        Out: shape (n, substeps, 4, 3): ``[q, qd, i]`` at every RK4 stage, ``i`` being the
        current the damper force used there (the coil's with a lag, else the delayed
        command).
    acc
        Out: absolute seat acceleration at the start of every tick [m/s^2], length n.
    """
    ns = p.substeps
    h = p.period_s / ns
    lagged = p.lag_s > 0.0
    whole = abs(p.delay_ticks - math.floor(p.delay_ticks + 0.5)) < 1e-9
    q = 0.0
    qd = 0.0
    ia = 0.0
    for k in range(command.shape[0]):
        current = ia if lagged else _command(command, command_index(k, -1e-6, p))
        acc[k] = suspension_force(q, qd, current, p) / p.mass_kg
        z0 = zdd[k]
        z1 = zdd[k + 1]
        u_tick = _command(command, command_index(k, 0.5, p))
        for j in range(ns):
            f0 = j / ns
            fm = (j + 0.5) / ns
            f1 = (j + 1.0) / ns
            za = z0 + (z1 - z0) * f0
            zm = z0 + (z1 - z0) * fm
            zb = z0 + (z1 - z0) * f1
            if whole:
                ua = um = ub = u_tick
            else:
                ua = _command(command, command_index(k, f0, p))
                um = _command(command, command_index(k, fm, p))
                ub = _command(command, command_index(k, f1, p))
            s = stages[k, j]
            k1q, k1v, k1i = _derivatives(q, qd, ia, za, ua, p)
            q2 = q + 0.5 * h * k1q
            v2 = qd + 0.5 * h * k1v
            i2 = ia + 0.5 * h * k1i
            k2q, k2v, k2i = _derivatives(q2, v2, i2, zm, um, p)
            q3 = q + 0.5 * h * k2q
            v3 = qd + 0.5 * h * k2v
            i3 = ia + 0.5 * h * k2i
            k3q, k3v, k3i = _derivatives(q3, v3, i3, zm, um, p)
            q4 = q + h * k3q
            v4 = qd + h * k3v
            i4 = ia + h * k3i
            k4q, k4v, k4i = _derivatives(q4, v4, i4, zb, ub, p)
            s[0, 0], s[0, 1], s[0, 2] = q, qd, ia if lagged else ua
            s[1, 0], s[1, 1], s[1, 2] = q2, v2, i2 if lagged else um
            s[2, 0], s[2, 1], s[2, 2] = q3, v3, i3 if lagged else um
            s[3, 0], s[3, 1], s[3, 2] = q4, v4, i4 if lagged else ub
            q += h / 6.0 * (k1q + 2.0 * k2q + 2.0 * k3q + k4q)
            qd += h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
            ia += h / 6.0 * (k1i + 2.0 * k2i + 2.0 * k3i + k4i)
        if not lagged:
            ia = _command(command, command_index(k, 1.0 - 1e-6, p))


@kernel
def weighted_mean_square(
    acc: NDArray[np.float64], sos: NDArray[np.float64], start: int, acc_w: NDArray[np.float64]
) -> float:
    """Mean square of the Wk-weighted acceleration from sample ``start`` on.

    Parameters
    ----------
    acc
        Seat acceleration [m/s^2] from the start of the run.
    sos
        Wk sections (:func:`seatctl.metrics.weighting.wk_sos`).
    start
        First sample of the metrics window.
    acc_w
        Out: the weighted acceleration, same length as ``acc``.

    Returns
    -------
    float
        mean(a_w²) over the window [m²/s⁴]; FW-RMS is its square root.
    """
    sos_filter(sos, acc, acc_w)
    total = 0.0
    for k in range(start, acc.shape[0]):
        total += acc_w[k] * acc_w[k]
    return total / (acc.shape[0] - start)


@kernel
def _stage_adjoint(
    stage: NDArray[np.float64], lq: float, lv: float, li: float, p: PlantParams
) -> tuple[float, float, float, float]:
    # Given the adjoint (lq, lv, li) of a stage derivative f(q, q', i_a, u), the adjoint of
    # the stage state and of the delayed command u (the lag's 1/tau_mr, or the force's
    # dF/dI without a lag).
    f_q, f_qd, f_i = force_partials(stage[0], stage[1], stage[2], p)
    inv_m = 1.0 / p.mass_kg
    a_q = lv * f_q * inv_m
    a_qd = lq + lv * f_qd * inv_m
    if p.lag_s > 0.0:
        return a_q, a_qd, lv * f_i * inv_m - li / p.lag_s, li / p.lag_s
    return a_q, a_qd, 0.0, lv * f_i * inv_m


@kernel
def backward_pass(
    command: NDArray[np.float64],
    p: PlantParams,
    stages: NDArray[np.float64],
    acc_adjoint: NDArray[np.float64],
    grad: NDArray[np.float64],
) -> None:
    """Gradient of an objective with respect to the per-tick commands, given dJ/d(acc).

    Parameters
    ----------
    command
        The commanded current per tick of the forward pass [A].
    p
        Plant parameters.
    stages
        RK4 stages from :func:`forward_pass` with the same command.
    acc_adjoint
        dJ/d(acc[k]) for every tick.
    grad
        Out: dJ/d(command[k]) for every tick.
    """
    n = command.shape[0]
    ns = p.substeps
    h = p.period_s / ns
    c1 = h / 6.0
    c2 = h / 3.0
    inv_m = 1.0 / p.mass_kg
    lagged = p.lag_s > 0.0
    whole = abs(p.delay_ticks - math.floor(p.delay_ticks + 0.5)) < 1e-9
    grad[:] = 0.0
    # Adjoint of the state (q, q', i_a) at the end of the tick being reversed.
    lq = 0.0
    lv = 0.0
    li = 0.0
    for k in range(n - 1, -1, -1):
        i_tick = command_index(k, 0.5, p)
        if not lagged:
            li = 0.0  # without a lag the end-of-tick current is overwritten, not integrated
        for j in range(ns - 1, -1, -1):
            if whole:
                ia_ = ib_ = ic_ = i_tick
            else:
                ia_ = command_index(k, j / ns, p)
                ib_ = command_index(k, (j + 0.5) / ns, p)
                ic_ = command_index(k, (j + 1.0) / ns, p)
            s = stages[k, j]
            # x' = x + h/6 (k1 + 2 k2 + 2 k3 + k4), reversed stage by stage.
            xq, xv, xi = lq, lv, li
            # k4 = f(s4, ub), s4 = x + h k3
            a_q, a_v, a_i, a_u = _stage_adjoint(s[3], c1 * lq, c1 * lv, c1 * li, p)
            if ic_ >= 0:
                grad[ic_] += a_u
            xq += a_q
            xv += a_v
            xi += a_i
            gq, gv, gi = c2 * lq + h * a_q, c2 * lv + h * a_v, c2 * li + h * a_i
            # k3 = f(s3, um), s3 = x + h/2 k2
            a_q, a_v, a_i, a_u = _stage_adjoint(s[2], gq, gv, gi, p)
            if ib_ >= 0:
                grad[ib_] += a_u
            xq += a_q
            xv += a_v
            xi += a_i
            gq, gv, gi = c2 * lq + 0.5 * h * a_q, c2 * lv + 0.5 * h * a_v, c2 * li + 0.5 * h * a_i
            # k2 = f(s2, um), s2 = x + h/2 k1
            a_q, a_v, a_i, a_u = _stage_adjoint(s[1], gq, gv, gi, p)
            if ib_ >= 0:
                grad[ib_] += a_u
            xq += a_q
            xv += a_v
            xi += a_i
            gq, gv, gi = c1 * lq + 0.5 * h * a_q, c1 * lv + 0.5 * h * a_v, c1 * li + 0.5 * h * a_i
            # k1 = f(x, ua)
            a_q, a_v, a_i, a_u = _stage_adjoint(s[0], gq, gv, gi, p)
            if ia_ >= 0:
                grad[ia_] += a_u
            lq = xq + a_q
            lv = xv + a_v
            li = xi + a_i
        # The seat acceleration sampled at the start of the tick, F(q, q', I)/M. The tick's
        # first stage holds that state; without a lag the current is the command held just
        # before the tick, not the one the stage used.
        g = acc_adjoint[k]
        if g != 0.0:
            s0 = stages[k, 0, 0]
            i_now = command_index(k, -1e-6, p)
            current = s0[2] if lagged else _command(command, i_now)
            f_q, f_qd, f_i = force_partials(s0[0], s0[1], current, p)
            lq += g * f_q * inv_m
            lv += g * f_qd * inv_m
            if lagged:
                li += g * f_i * inv_m
            elif i_now >= 0:
                grad[i_now] += g * f_i * inv_m
