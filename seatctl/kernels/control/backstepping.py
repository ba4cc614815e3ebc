"""Adaptive backstepping control with time-delay compensation (paper 3.2; docs/design.md 5).

With e1 = x - x1r and the virtual control x2d = x2r - k1 e1, the second error is
e2 = x' - x2d + theta^ S, where S is the integral of the controller's own force over
the last tau_c: force that has been commanded but has not reached the seat yet, because
the actuator is that much late. theta^ S is then the velocity that force will still add,
so e2 is the error of the velocity the seat is about to have (a predictor), and the law

    nu = (x2d' - k2 e2 - e1) / theta^,     u = nu + F_p

(F_p: spring and 0 A damper forces) cancels the passive forces and makes that predicted
error decay. theta^ = 1/M^ adapts with theta^' = r nu e2, projected onto
[1/M_max, 1/M_min] (paper eq. 30-32). The damper then has to add the axial force
-u / r_d on top of its 0 A force; the inverse model turns that into a current.

Two compensators:

- ``paper`` (``abcc-paper``): S integrates the requested force u, as the paper writes it.
  A semi-active damper can only deliver part of u (it dissipates; the current is clamped
  to [0, I_max]), so S predicts a velocity change that never comes, and the law still
  acts on the present state although its current lands tau later.
- ``predictive`` (``abcc``): the same idea, predicting where the seat will be when the
  current lands, but from what the sensors measure rather than from what was wished
  for: every state the law uses (seat, base, relative motion, reference) is carried
  tau_c ahead with the measured accelerations (low-passed at ``predict_filter_hz``, so
  that sensor noise carried tau ahead does not make the command chatter) held over the
  window
  (x(t + tau) = x + tau x' + tau^2/2 x'', x'(t + tau) = x' + tau x''), and the force, the
  passive-force cancellation and the inverse model are all evaluated on that predicted
  state. S is then zero: the prediction already contains the force in the pipeline,
  because it is in the measured acceleration.

  A prediction over tau is only as good as the motion is slow against it: its error
  grows as (w tau)^3. ``abcc`` therefore tracks the frequency of the relative motion,
  w = sqrt(<q''^2> / <q'^2>) (running mean squares), and backs the current off linearly
  to 0 A between ``backoff_start_hz`` and ``backoff_end_hz``: on high-frequency inputs a
  late damper force does more harm than none (the 0 A seat isolates them best).

  A release decided on a prediction cannot be taken back for tau: the current asked for
  again lands that much later. ``abcc`` therefore lets its current fall at most
  ``release_rate_a_s`` (12 A/s: from 2 A to the 0.2 A bias in 0.15 s), so that a release
  the prediction regrets within the actuator's 40 ms + 10 ms has gone down by 0.6 A at
  most, while the current still rises at once. The limit applies before the back-off
  gain, and opens up (``release_rate_backoff_a_s``) as the back-off sets in, so a backed-off
  command can fall faster. On EM3 this keeps the seat held through the short releases
  that only cost relative displacement and high-frequency jerk (README, "Controllers").
  While the watchdog holds 0 A the limit forgets what it held (``controller_output_cut``):
  after a re-arm the law starts from 0 A, not from a current held before the fault. With
  tau_c = 0 there is no delay to compensate and ``abcc`` is exactly ABC.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from seatctl.kernels.control.estimator import (
    EST_ACC_BASE,
    EST_ACC_SEAT,
    EST_Q,
    EST_QD,
    EST_X,
    EST_XD,
    EST_Z,
    EST_ZD,
)
from seatctl.kernels.control.params import (
    COEF_BACKOFF_MASS_REF,
    COEF_GATE,
    COEF_GATE_AT,
    COEF_THETA_IDENTIFIED,
    COMP_PAPER,
    COMP_PREDICTIVE,
    HELD_CURRENT,
    LP_ACC_REL,
    LP_ACC_SEAT,
    MS_REL_ACC,
    MS_REL_VEL,
    REC_E1,
    REC_E2,
    REC_FORCE,
    REC_MASS,
    REC_S,
    REC_THETA,
    REC_X1R,
    REC_X2R,
    RING_POS,
    RING_START,
    THETA_HAT,
    ControllerParams,
)
from seatctl.kernels.control.passive_gate import passive_gate_step
from seatctl.kernels.control.reference import reference_advance, reference_outputs
from seatctl.kernels.jit import kernel
from seatctl.kernels.model.damper import damper_force, inverse_current
from seatctl.kernels.model.plant import suspension_force


@kernel
def _backoff_gain(
    p: ControllerParams,
    state: NDArray[np.float64],
    rel_vel: float,
    rel_acc: float,
    mass_kg: float,
) -> float:
    # Frequency of the relative motion from running mean squares (0 before any motion).
    a = p.backoff_alpha
    state[MS_REL_VEL] += a * (rel_vel * rel_vel - state[MS_REL_VEL])
    state[MS_REL_ACC] += a * (rel_acc * rel_acc - state[MS_REL_ACC])
    if not state[MS_REL_VEL] > 0.0:
        return 1.0
    w = math.sqrt(state[MS_REL_ACC] / state[MS_REL_VEL])
    start, end = p.backoff_start_rad_s, p.backoff_end_rad_s
    mass_ref_kg = p.coef[COEF_BACKOFF_MASS_REF]
    if mass_ref_kg > 0.0 and mass_kg > 0.0:
        # A heavier seat resonates lower, and isolates (0 A is best) from lower up.
        scale = math.sqrt(mass_ref_kg / mass_kg)
        start *= scale
        end *= scale
    if w <= start:
        return 1.0
    if w >= end:
        return 0.0
    return (end - w) / (end - start)


@kernel
def _release_limit(
    p: ControllerParams, state: NDArray[np.float64], current: float, backoff_gain: float
) -> float:
    # The current rises at once but falls at most release_step_a per tick, faster as the
    # back-off sets in (high-frequency motion is best met at 0 A, and soon).
    floor = state[HELD_CURRENT] - p.release_step_a - p.release_step_backoff_a * (1.0 - backoff_gain)
    held = floor if current < floor else current  # a NaN current passes, for the watchdog
    state[HELD_CURRENT] = held
    return held


@kernel
def backstepping_step(
    p: ControllerParams,
    compensator: int,
    state: NDArray[np.float64],
    est: NDArray[np.float64],
    mass_kg: float,
    rec: NDArray[np.float64],
) -> float:
    """One tick of ABC (``COMP_NONE``) or ABC-C; returns the commanded current [A].

    Parameters
    ----------
    p
        Controller parameters (gains, bounds, the controller's model of the plant).
    compensator
        ``COMP_NONE``, ``COMP_PAPER`` or ``COMP_PREDICTIVE``.
    state
        Controller state (reference model, theta^, back-off and prediction filters, the
        held current, force memory), updated in place.
    est
        The state estimate ``[x, xd, z, zd, q, qd, ...]``.
    mass_kg
        The identified seated mass M^ [kg], or 0 for a law without the identification.
        With ``controller.abcc_theta = identified`` theta^ = 1/M^; otherwise theta^
        adapts with the paper's law (eq. 30-32). The back-off frequencies scale with it.
    rec
        What the controller wants recorded, written in place.
    """
    x, xd, z, zd, q, qd = est[EST_X], est[EST_XD], est[EST_Z], est[EST_ZD], est[EST_Q], est[EST_QD]
    m = p.model
    x1r, x2r, dx2r = reference_outputs(state, z, zd, p.ref)
    if compensator == COMP_PREDICTIVE:
        tau = p.tau_c_ticks * p.period_s
        # Sensor noise on the accelerations, carried tau ahead, flips the predicted
        # velocity's sign near reversals and makes the command chatter: low-pass them.
        a = p.predict_alpha
        state[LP_ACC_SEAT] += a * (est[EST_ACC_SEAT] - state[LP_ACC_SEAT])
        state[LP_ACC_REL] += a * (est[EST_ACC_SEAT] - est[EST_ACC_BASE] - state[LP_ACC_REL])
        acc_seat = state[LP_ACC_SEAT]
        acc_rel = state[LP_ACC_REL]
        half_tau2 = 0.5 * tau * tau
        x = x + tau * xd + half_tau2 * acc_seat
        xd = xd + tau * acc_seat
        q = q + tau * qd + half_tau2 * acc_rel
        qd = qd + tau * acc_rel
        x1r = x1r + tau * x2r + half_tau2 * dx2r
        x2r = x2r + tau * dx2r
    e1 = x - x1r
    x2d = x2r - p.k1 * e1
    dx2d = dx2r - p.k1 * (xd - x2r)

    n_mem = p.tau_c_ticks
    s_int = 0.0
    if compensator == COMP_PAPER and n_mem > 0:
        for j in range(n_mem):
            s_int += state[RING_START + j]
        s_int *= p.period_s

    identified = p.coef[COEF_THETA_IDENTIFIED] != 0.0 and mass_kg > 0.0
    theta = 1.0 / mass_kg if identified else state[THETA_HAT]
    mass_used = mass_kg if identified else 1.0 / theta
    e2 = xd - x2d + theta * s_int
    f_passive = -suspension_force(q, qd, 0.0, m)
    demand = dx2d - p.k2 * e2 - e1  # the acceleration the law wants; nu = M^ times it
    nu = demand * mass_kg if identified else demand / theta
    u = nu + f_passive

    if identified:
        state[THETA_HAT] = theta
    else:
        theta_next = theta + p.period_s * p.r * nu * e2
        if theta_next < p.theta_min:
            theta_next = p.theta_min
        elif theta_next > p.theta_max:
            theta_next = p.theta_max
        if theta_next == theta_next:  # a NaN estimate must not poison theta^ for good
            state[THETA_HAT] = theta_next

    if not math.isfinite(u):
        # The inverse model would quietly turn this into 0 A (and the bias into 0.2 A);
        # the watchdog must see it, trip and reset the controller and the estimator.
        return math.nan
    x_d = m.r_d * q
    v_d = m.r_d * qd
    f_zero = damper_force(0.0, x_d, v_d, m.damper)
    current = inverse_current(f_zero - u / m.r_d, x_d, v_d, m.damper, p.i_max_a)
    if current < p.i_min_a:
        current = p.i_min_a
    if compensator == COMP_PREDICTIVE and p.tau_c_ticks > 0:
        gain = _backoff_gain(p, state, est[EST_QD], est[EST_ACC_SEAT] - est[EST_ACC_BASE], mass_kg)
        if mass_kg > 0.0:
            gate = passive_gate_step(
                p.coef,
                COEF_GATE,
                m,
                state,
                int(p.coef[COEF_GATE_AT]),
                est[EST_ACC_BASE],
                mass_kg,
            )
            if gate < gain:
                gain = gate
        current = _release_limit(p, state, current, gain) * gain

    if compensator == COMP_PAPER and n_mem > 0:
        pos = int(state[RING_POS])
        state[RING_START + pos] = u
        state[RING_POS] = (pos + 1) % n_mem

    # The reference model lives in the present: it is driven by the measured base motion.
    reference_advance(state, z, zd, p.ref, p.period_s)

    rec[REC_FORCE] = u
    rec[REC_X1R] = x1r
    rec[REC_X2R] = x2r
    rec[REC_THETA] = theta
    rec[REC_E1] = e1
    rec[REC_E2] = e2
    rec[REC_S] = s_int
    rec[REC_MASS] = mass_used
    return current
