"""State estimator: seat and base motion from the rig's three channels (docs/design.md 4.6).

Controllers never see the plant's true state; they see this estimate, in the simulator
exactly as on the rig.

- Sensor offsets are averaged over the activation window (seat at rest) and removed.
- Absolute velocities come from the accelerations through G(s)·H(s) and absolute
  displacements through one more H(s), with G(s) = s(s + 2w)/(s + w)^2 and
  H(s) = G(s)/s = (s + 2w)/(s + w)^2. G blocks DC like a high-pass but its phase
  lead is cancelled to first order by the zero at 2w, so at 2 Hz with a 0.1 Hz corner
  the phase error is below 0.01 degrees and the gain error about 0.5 %, where a plain
  leaky integrator would be 3 degrees off. The velocity chain G·H = G^2/s and the
  displacement chain G^3/s^2 both have zero DC gain: a residual bias cannot make them
  drift.
- The relative velocity comes from a second-order complementary observer: the measured
  relative displacement below the crossover, the integrated acceleration difference above.
  Its transfer function from the true motion is exactly one, so it adds no phase error.
- z = x - q.

Every filter is discretised with the bilinear transform; the kernels allocate nothing.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from seatctl.config import EstimatorConfig
from seatctl.kernels.jit import kernel
from seatctl.kernels.layout import declare_layout

#: The estimate vector every controller receives.
ESTIMATE = declare_layout(
    "estimate",
    ("x", 1),
    ("xd", 1),
    ("z", 1),
    ("zd", 1),
    ("q", 1),
    ("qd", 1),
    ("acc_seat", 1),
    ("acc_base", 1),
)
EST_X = ESTIMATE["x"]
EST_XD = ESTIMATE["xd"]
EST_Z = ESTIMATE["z"]
EST_ZD = ESTIMATE["zd"]
EST_Q = ESTIMATE["q"]
EST_QD = ESTIMATE["qd"]
EST_ACC_SEAT = ESTIMATE["acc_seat"]
EST_ACC_BASE = ESTIMATE["acc_base"]
ESTIMATE_SIZE = ESTIMATE.size

# The estimator state: offsets and their at-rest sums first (kept by a reset), then the
# filters (biquads in direct form II transposed, two slots each), the observer and its
# previous input.
_STATE = declare_layout(
    "estimator state",
    ("offset_seat", 1),
    ("offset_base", 1),
    ("offset_rel_disp", 1),
    ("sum_seat", 1),
    ("sum_base", 1),
    ("sum_rel_disp", 1),
    ("count", 1),
    ("g_seat", 2),
    ("h_seat_v", 2),
    ("h_seat_x", 2),
    ("g_base", 2),
    ("h_base_v", 2),
    ("observer", 2),
    ("u_prev", 2),
)
_OFF_SEAT = _STATE["offset_seat"]
_OFF_BASE = _STATE["offset_base"]
_OFF_RD = _STATE["offset_rel_disp"]
_SUM_SEAT = _STATE["sum_seat"]
_SUM_BASE = _STATE["sum_base"]
_SUM_RD = _STATE["sum_rel_disp"]
_COUNT = _STATE["count"]
_G_SEAT = _STATE["g_seat"]
_H_SEAT_V = _STATE["h_seat_v"]
_H_SEAT_X = _STATE["h_seat_x"]
_G_BASE = _STATE["g_base"]
_H_BASE_V = _STATE["h_base_v"]
_OBS = _STATE["observer"]
_U_PREV = _STATE["u_prev"]
STATE_SIZE = _STATE.size


class EstimatorParams(NamedTuple):
    """Discrete filter coefficients (bilinear transform at the control period)."""

    g_b: NDArray[np.float64]
    g_a: NDArray[np.float64]
    h_b: NDArray[np.float64]
    h_a: NDArray[np.float64]
    obs_a: NDArray[np.float64]
    obs_b: NDArray[np.float64]


def bilinear_biquad(
    num: tuple[float, float, float], den: tuple[float, float, float], fs_hz: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Bilinear transform of (n0 s^2 + n1 s + n2) / (d0 s^2 + d1 s + d2), s = 2 fs (z-1)/(z+1).

    Written out rather than taken from scipy.signal, whose import alone costs the daemon
    about a second of start-up.

    Returns
    -------
    b, a
        Digital coefficients, normalised so that ``a[0] == 1``.
    """
    c = 2.0 * fs_hz
    c2 = c * c
    n0, n1, n2 = num
    d0, d1, d2 = den
    b = np.array([n0 * c2 + n1 * c + n2, 2.0 * (n2 - n0 * c2), n0 * c2 - n1 * c + n2])
    a = np.array([d0 * c2 + d1 * c + d2, 2.0 * (d2 - d0 * c2), d0 * c2 - d1 * c + d2])
    return b / a[0], a / a[0]


def estimator_params(config: EstimatorConfig, period_s: float) -> EstimatorParams:
    """Discretise the estimator's filters for the control period.

    Parameters
    ----------
    config
        Corner of the DC-blocking integrators and the relative-velocity crossover.
    period_s
        Control period [s].
    """
    fs = 1.0 / period_s
    w = 2.0 * math.pi * config.hp_corner_hz
    g_b, g_a = bilinear_biquad((1.0, 2.0 * w, 0.0), (1.0, 2.0 * w, w * w), fs)
    h_b, h_a = bilinear_biquad((0.0, 1.0, 2.0 * w), (1.0, 2.0 * w, w * w), fs)
    wc = 2.0 * math.pi * config.rel_crossover_hz
    # Critically damped observer: q^' = qd^ + l1 (q - q^), qd^' = a_rel + l2 (q - q^).
    l1, l2 = 2.0 * wc, wc * wc
    a = np.array([[-l1, 1.0], [-l2, 0.0]])
    b = np.array([[l1, 0.0], [l2, 1.0]])
    eye = np.eye(2)
    inv = np.linalg.inv(eye - a * period_s / 2.0)
    obs_a = inv @ (eye + a * period_s / 2.0)
    obs_b = inv @ b * (period_s / 2.0)
    return EstimatorParams(
        np.ascontiguousarray(g_b, dtype=np.float64),
        np.ascontiguousarray(g_a, dtype=np.float64),
        np.ascontiguousarray(h_b, dtype=np.float64),
        np.ascontiguousarray(h_a, dtype=np.float64),
        np.ascontiguousarray(obs_a),
        np.ascontiguousarray(obs_b),
    )


def new_estimator_state() -> NDArray[np.float64]:
    """An estimator with no offsets measured and every filter at rest."""
    return np.zeros(STATE_SIZE)


@kernel
def _biquad(
    b: NDArray[np.float64], a: NDArray[np.float64], state: NDArray[np.float64], at: int, x: float
) -> float:
    # Direct form II transposed; a[0] is 1 after the bilinear transform.
    y = b[0] * x + state[at]
    state[at] = b[1] * x - a[1] * y + state[at + 1]
    state[at + 1] = b[2] * x - a[2] * y
    return y


def offset_window_ticks(config: EstimatorConfig, period_s: float) -> int:
    """Ticks of the at-rest activation window in which sensor offsets are measured."""
    return int(round(config.offset_window_s / period_s))


@kernel
def estimator_reset(state: NDArray[np.float64]) -> None:
    """Every filter back to rest; the offsets measured at activation are kept."""
    state[_G_SEAT:] = 0.0


@kernel
def estimator_calibrate(
    state: NDArray[np.float64], acc_seat: float, acc_base: float, rel_disp: float
) -> None:
    """Accumulate one at-rest sample towards the sensor offsets (activation).

    A non-finite sample is left out: one bad value must not become a permanent offset.
    """
    if not (math.isfinite(acc_seat) and math.isfinite(acc_base) and math.isfinite(rel_disp)):
        return
    state[_SUM_SEAT] += acc_seat
    state[_SUM_BASE] += acc_base
    state[_SUM_RD] += rel_disp
    state[_COUNT] += 1.0


@kernel
def estimator_finish_calibration(state: NDArray[np.float64]) -> None:
    """Turn the accumulated at-rest samples into offsets; no samples -> zero offsets."""
    n = state[_COUNT]
    if n > 0.0:
        state[_OFF_SEAT] = state[_SUM_SEAT] / n
        state[_OFF_BASE] = state[_SUM_BASE] / n
        state[_OFF_RD] = state[_SUM_RD] / n


@kernel
def estimator_step(
    p: EstimatorParams,
    state: NDArray[np.float64],
    acc_seat: float,
    acc_base: float,
    rel_disp: float,
    est: NDArray[np.float64],
) -> None:
    """Update the estimate with one sample.

    Parameters
    ----------
    p
        Filter coefficients.
    state
        Estimator state, updated in place.
    acc_seat, acc_base, rel_disp
        Measured channels [m/s^2, m/s^2, m].
    est
        Output ``[x, xd, z, zd, q, qd, acc_seat, acc_base]`` (offsets removed).
    """
    a_seat = acc_seat - state[_OFF_SEAT]
    a_base = acc_base - state[_OFF_BASE]
    q_meas = rel_disp - state[_OFF_RD]

    g_seat = _biquad(p.g_b, p.g_a, state, _G_SEAT, a_seat)
    v_seat = _biquad(p.h_b, p.h_a, state, _H_SEAT_V, g_seat)
    x_seat = _biquad(p.h_b, p.h_a, state, _H_SEAT_X, v_seat)
    g_base = _biquad(p.g_b, p.g_a, state, _G_BASE, a_base)
    v_base = _biquad(p.h_b, p.h_a, state, _H_BASE_V, g_base)

    # Bilinear observer update uses the mean of the previous and the current input.
    u0 = q_meas + state[_U_PREV]
    u1 = (a_seat - a_base) + state[_U_PREV + 1]
    s0, s1 = state[_OBS], state[_OBS + 1]
    state[_OBS] = p.obs_a[0, 0] * s0 + p.obs_a[0, 1] * s1 + p.obs_b[0, 0] * u0 + p.obs_b[0, 1] * u1
    state[_OBS + 1] = (
        p.obs_a[1, 0] * s0 + p.obs_a[1, 1] * s1 + p.obs_b[1, 0] * u0 + p.obs_b[1, 1] * u1
    )
    state[_U_PREV] = q_meas
    state[_U_PREV + 1] = a_seat - a_base

    q_hat = state[_OBS]
    est[EST_X] = x_seat
    est[EST_XD] = v_seat
    est[EST_Q] = q_hat
    est[EST_QD] = state[_OBS + 1]
    est[EST_Z] = x_seat - q_hat
    est[EST_ZD] = v_base
    est[EST_ACC_SEAT] = a_seat
    est[EST_ACC_BASE] = a_base


@kernel
def ideal_estimate(
    q: float,
    qd: float,
    z: float,
    zd: float,
    acc_seat: float,
    acc_base: float,
    est: NDArray[np.float64],
) -> None:
    """The true state in estimate form (``--ideal-sensors`` analysis only)."""
    est[EST_X] = q + z
    est[EST_XD] = qd + zd
    est[EST_Z] = z
    est[EST_ZD] = zd
    est[EST_Q] = q
    est[EST_QD] = qd
    est[EST_ACC_SEAT] = acc_seat
    est[EST_ACC_BASE] = acc_base
