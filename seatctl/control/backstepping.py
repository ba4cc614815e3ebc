"""Adaptive backstepping control with time-delay compensation (paper 3.2; DESIGN.md 5).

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
  to [0, I_max]), so S predicts a velocity change that never comes.
- ``achievable`` (``abcc``): S integrates the vertical force the commanded current will
  really add, -r_d (F_d(I) - F_d(0)) at the state it was commanded in, so the prediction
  uses what is in the pipeline, not what was wished for.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from seatctl.control.estimator import EST_Q, EST_QD, EST_X, EST_XD, EST_Z, EST_ZD
from seatctl.control.params import (
    COMP_NONE,
    COMP_PAPER,
    REC_E1,
    REC_E2,
    REC_FORCE,
    REC_S,
    REC_THETA,
    REC_X1R,
    REC_X2R,
    RING_POS,
    RING_START,
    THETA_HAT,
    ControllerParams,
)
from seatctl.control.reference import reference_advance, reference_outputs
from seatctl.jit import kernel
from seatctl.model.damper import damper_force, inverse_current
from seatctl.model.plant import suspension_force


@kernel
def backstepping_step(p: ControllerParams, compensator: int, state: NDArray[np.float64],
                      est: NDArray[np.float64], rec: NDArray[np.float64]) -> float:
    """One tick of ABC (``COMP_NONE``) or ABC-C; returns the commanded current [A].

    Parameters
    ----------
    p
        Controller parameters (gains, bounds, the controller's model of the plant).
    compensator
        ``COMP_NONE``, ``COMP_PAPER`` or ``COMP_ACHIEVABLE``.
    state
        Controller state (reference model, theta^, force memory), updated in place.
    est
        The state estimate ``[x, xd, z, zd, q, qd, ...]``.
    rec
        What the controller wants recorded, written in place.
    """
    x, xd, z, zd, q, qd = est[EST_X], est[EST_XD], est[EST_Z], est[EST_ZD], est[EST_Q], est[EST_QD]
    m = p.model
    x1r, x2r, dx2r = reference_outputs(state, z, zd, p.ref)
    e1 = x - x1r
    x2d = x2r - p.k1 * e1
    dx2d = dx2r - p.k1 * (xd - x2r)

    n_mem = p.tau_c_ticks
    s_int = 0.0
    if compensator != COMP_NONE and n_mem > 0:
        for j in range(n_mem):
            s_int += state[RING_START + j]
        s_int *= p.period_s

    theta = state[THETA_HAT]
    e2 = xd - x2d + theta * s_int
    f_passive = -suspension_force(q, qd, 0.0, m)
    nu = (dx2d - p.k2 * e2 - e1) / theta
    u = nu + f_passive

    theta_next = theta + p.period_s * p.r * nu * e2
    if theta_next < p.theta_min:
        theta_next = p.theta_min
    elif theta_next > p.theta_max:
        theta_next = p.theta_max
    if theta_next == theta_next:  # a NaN estimate must not poison theta^ for good
        state[THETA_HAT] = theta_next

    x_d = m.r_d * q
    v_d = m.r_d * qd
    f_zero = damper_force(0.0, x_d, v_d, m.damper)
    current = inverse_current(f_zero - u / m.r_d, x_d, v_d, m.damper, p.i_max_a)

    if compensator != COMP_NONE and n_mem > 0:
        if compensator == COMP_PAPER:
            remembered = u
        else:
            remembered = -m.r_d * (damper_force(current, x_d, v_d, m.damper) - f_zero)
        pos = int(state[RING_POS])
        state[RING_START + pos] = remembered
        state[RING_POS] = (pos + 1) % n_mem

    reference_advance(state, z, zd, p.ref, p.period_s)

    rec[REC_FORCE] = u
    rec[REC_X1R] = x1r
    rec[REC_X2R] = x2r
    rec[REC_THETA] = theta
    rec[REC_E1] = e1
    rec[REC_E2] = e2
    rec[REC_S] = s_int
    return current

