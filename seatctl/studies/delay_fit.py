"""Fit the actuator's transport delay and first-order lag from a probe record.

The seat's equation of motion (docs/design.md 4.4 with the tanh damper of 4.3) is linear in
the current the damper actually has, I_a:

    x'' = c0 + c1 q + c2 q^2 + c3 q^3 + c4 q' + c5 m          (spring and 0 A damper)
          + I_a (g1 m + g2 n),     n = r_d (q' + k q),  m = tanh(alpha3 n)

with every coefficient proportional to 1/M and the damper's force gains. I_a is the
commanded current delayed by n_d ticks and passed through a first-order lag tau:
I_a[j] = a I_a[j-1] + (1 - a) c[j - n_d], a = exp(-T / tau), which is exactly what the
simulated plant does for a whole-tick delay. For each (n_d, tau) on a grid the
coefficients are fitted by linear least squares on the measured seat acceleration, and
the pair with the smallest residual is the measured actuator: the force side of it, coil
and fluid included, because it is the seat's acceleration that is fitted. The unknown
mass and force gains are free coefficients, so only the damper's shape parameters
(alpha3, k) and the lever ratio r_d come from the config.

q' is differentiated from the measured relative displacement after a zero-phase
low-pass, so that filtering shifts no event in time (a causal filter would add its own
delay to the one being measured).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import signal

from seatctl.errors import SeatctlError

#: Crossover of the relative velocity's complementary blend [Hz]: the derivative of the
#: measured relative displacement below, the integrated relative acceleration above.
QD_CROSSOVER_HZ = 5.0

#: Default lag grid [s]: 0 to 40 ms every 2 ms, then refined to 0.25 ms at the best.
DEFAULT_LAGS_S: tuple[float, ...] = tuple(round(0.002 * i, 6) for i in range(21))


@dataclass(frozen=True, slots=True)
class DelayFit:
    """The fitted actuator.

    Attributes
    ----------
    delay_s
        Total actuator delay: transport delay + lag time constant [s]. For a first-order
        lag the time constant is its delay at low frequency, so this is the delay of the
        current's effect on the force, as the controller sees it.
    transport_delay_s
        Pure delay from the write of a command to the start of its effect [s].
    lag_s
        First-order time constant after the transport delay [s].
    r2
        Share of the acceleration's variance (after the passive terms) that the current
        term explains, in [0, 1].
    residual_rms_m_s2
        R.m.s. of the fit residual [m/s^2].
    samples
        Samples used.
    half_delays_s
        The total delay fitted on each half of the record on its own [s] (repeatability).
    """

    delay_s: float
    transport_delay_s: float
    lag_s: float
    r2: float
    residual_rms_m_s2: float
    samples: int
    half_delays_s: tuple[float, ...] = ()

    @property
    def spread_s(self) -> float:
        """Largest distance of a half-record fit from the whole-record one [s]."""
        if not self.half_delays_s:
            return math.nan
        return max(abs(d - self.delay_s) for d in self.half_delays_s)

    def to_dict(self) -> dict[str, float | int | list[float]]:
        """JSON-ready fields."""
        return {
            "delay_s": self.delay_s,
            "transport_delay_s": self.transport_delay_s,
            "lag_s": self.lag_s,
            "r2": self.r2,
            "residual_rms_m_s2": self.residual_rms_m_s2,
            "samples": self.samples,
            "half_delays_s": list(self.half_delays_s),
            "spread_s": self.spread_s,
        }


def _zero_phase_lowpass(
    x: NDArray[np.float64], corner_hz: float, period_s: float
) -> NDArray[np.float64]:
    sos = signal.butter(2, corner_hz, fs=1.0 / period_s, output="sos")
    return np.asarray(signal.sosfiltfilt(sos, x), dtype=np.float64)


def _fill_gaps(x: NDArray[np.float64]) -> NDArray[np.float64]:
    # Missing samples (stale ticks) are bridged linearly for the filters only; the rows
    # themselves are left out of the fit.
    good = np.isfinite(x)
    if good.all():
        return x
    idx = np.arange(len(x))
    return np.interp(idx, idx[good], x[good])


def _lagged(command_a: NDArray[np.float64], lag_s: float, period_s: float) -> NDArray[np.float64]:
    # Exact discretisation of tau I' = u - I for u held over each tick.
    a = math.exp(-period_s / lag_s) if lag_s > 0.0 else 0.0
    return np.asarray(signal.lfilter([1.0 - a], [1.0, -a], command_a), dtype=np.float64)


def _rfft_len(n: int) -> int:
    return 1 << (n - 1).bit_length()


class _Problem:
    """The least-squares problem with the passive terms projected out.

    Every quantity the fit needs for one lag and all shifts at once is a correlation of a
    fixed weight (a basis column times m or n, the acceleration, ...) with the delayed
    current or its square, computed by FFT: one lag costs a few transforms, whatever the
    number of shifts.
    """

    def __init__(
        self,
        acc_seat: NDArray[np.float64],
        acc_base: NDArray[np.float64],
        rel_disp: NDArray[np.float64],
        command_a: NDArray[np.float64],
        rows: NDArray[np.intp],
        period_s: float,
        max_shift: int,
        r_d: float,
        alpha3_s_m: float,
        k_1_s: float,
    ) -> None:
        q, qd = relative_motion(acc_seat, acc_base, rel_disp, period_s)
        n = r_d * (qd + k_1_s * q)
        m = np.tanh(alpha3_s_m * n)
        self.period_s = period_s
        self.command_a = command_a
        self.max_shift = max_shift
        size = len(command_a)
        self.size = size
        self.fft_len = _rfft_len(size + max_shift + 1)
        qr = q[rows]
        # n is q' and q combined: already in the span, so it is not a column of its own.
        basis = np.column_stack([np.ones_like(qr), qr, qr**2, qr**3, qd[rows], m[rows]])
        # Scale the columns: q^3 is 1e-7 of the constant.
        basis /= np.maximum(np.abs(basis).max(axis=0), 1e-300)
        qmat, _ = np.linalg.qr(basis)
        y = acc_seat[rows]
        y = y - qmat @ (qmat.T @ y)
        self.yy = float(y @ y)

        def full(values: NDArray[np.float64]) -> NDArray[np.float64]:
            out = np.zeros(size)
            out[rows] = values
            return out

        mr, nr = m[rows], n[rows]
        # Weights correlated with the delayed current s: Q_i m, Q_i n, y m, y n.
        lin = [full(qmat[:, i] * mr) for i in range(qmat.shape[1])]
        lin += [full(qmat[:, i] * nr) for i in range(qmat.shape[1])]
        lin += [full(y * mr), full(y * nr)]
        # ... and with s^2: m^2, m n, n^2.
        sq = [full(mr * mr), full(mr * nr), full(nr * nr)]
        self.n_basis = qmat.shape[1]
        self.lin_f = np.fft.rfft(np.array(lin), self.fft_len, axis=1)
        self.sq_f = np.fft.rfft(np.array(sq), self.fft_len, axis=1)

    def _corr(
        self, weights_f: NDArray[np.complex128], s: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        # c[k, n] = sum_j w_k[j] s[j - n] for n = 0..max_shift (s = 0 before the record).
        s_f = np.fft.rfft(s, self.fft_len)
        c = np.fft.irfft(weights_f * np.conj(s_f)[None, :], self.fft_len, axis=1)
        return c[:, : self.max_shift + 1]

    def rss(self, lag_s: float) -> NDArray[np.float64]:
        """Residual sum of squares for one lag, indexed by shift (ticks from write to read)."""
        s = _lagged(self.command_a, lag_s, self.period_s)
        lin = self._corr(self.lin_f, s)
        sq = self._corr(self.sq_f, s * s)
        nb = self.n_basis
        qu, qv = lin[:nb], lin[nb : 2 * nb]
        bu, bv = lin[2 * nb], lin[2 * nb + 1]
        guu = sq[0] - np.einsum("ij,ij->j", qu, qu)
        guv = sq[1] - np.einsum("ij,ij->j", qu, qv)
        gvv = sq[2] - np.einsum("ij,ij->j", qv, qv)
        # y is already orthogonal to the basis, so y'u' = y u.
        det = guu * gvv - guv**2
        with np.errstate(divide="ignore", invalid="ignore"):
            explained = (gvv * bu**2 - 2.0 * guv * bu * bv + guu * bv**2) / det
        ok = np.isfinite(explained) & (det > 1e-12 * np.maximum(guu * gvv, 1e-300))
        explained = np.where(ok, explained, 0.0)
        out = self.yy - explained
        out[0] = np.inf  # shift 0: a sample cannot show the command written after it
        return out


def relative_motion(
    acc_seat: NDArray[np.float64],
    acc_base: NDArray[np.float64],
    rel_disp: NDArray[np.float64],
    period_s: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Relative displacement and velocity, zero-phase, from the three channels.

    q' is a complementary blend: the derivative of the (low-passed) displacement below
    ``QD_CROSSOVER_HZ``, the integral of the relative acceleration above it. Both halves are
    filtered forwards and backwards, so their sum is exact at every frequency and no
    event is shifted in time. The lock of the seat at high current is a fast event, and
    the damper's force is steep in q' there: a smoothed q' would not follow it.

    Returns
    -------
    tuple of numpy.ndarray
        ``q`` [m] and ``q'`` [m/s].
    """
    q_raw = _fill_gaps(rel_disp)
    a_rel = _fill_gaps(acc_seat) - _fill_gaps(acc_base)
    v_int = np.concatenate([[0.0], np.cumsum(0.5 * (a_rel[1:] + a_rel[:-1])) * period_s])
    q_low = _zero_phase_lowpass(q_raw, QD_CROSSOVER_HZ, period_s)
    v_high = v_int - _zero_phase_lowpass(v_int, QD_CROSSOVER_HZ, period_s)
    return q_raw, np.gradient(q_low, period_s) + v_high


def _search(problem: _Problem, lags_s: Sequence[float]) -> tuple[int, float, float]:
    best = (math.inf, 1, 0.0)
    for lag in lags_s:
        rss = problem.rss(lag)
        i = int(np.argmin(rss))
        if rss[i] < best[0]:
            best = (float(rss[i]), i, float(lag))
    # Refine the lag around the best (the shift stays free: a longer lag trades against
    # a shorter transport delay).
    lag = best[2]
    step = (lags_s[1] - lags_s[0]) if len(lags_s) > 1 else 0.002
    for fine in np.arange(max(0.0, lag - step), lag + step + 1e-12, step / 8.0):
        rss = problem.rss(float(fine))
        i = int(np.argmin(rss))
        if rss[i] < best[0]:
            best = (float(rss[i]), i, float(fine))
    return best[1], best[2], best[0]


def fit_actuator_delay(
    acc_seat: NDArray[np.float64],
    acc_base: NDArray[np.float64],
    rel_disp: NDArray[np.float64],
    command_a: NDArray[np.float64],
    period_s: float,
    *,
    r_d: float,
    alpha3_s_m: float,
    k_1_s: float,
    skip_s: float = 0.0,
    max_delay_s: float = 0.25,
    lags_s: Sequence[float] = DEFAULT_LAGS_S,
    halves: bool = True,
) -> DelayFit:
    """Fit transport delay and lag of the current's effect on the seat's acceleration.

    Parameters
    ----------
    acc_seat, acc_base, rel_disp
        Measured seat and base accelerations [m/s^2] and relative displacement [m] per
        loop tick (NaN where no sample arrived).
    command_a
        Current written in the same tick, after the sample was read [A].
    period_s
        Control period [s].
    r_d, alpha3_s_m, k_1_s
        Damper lever ratio, tanh slope [s/m] and displacement weight [1/s] of the
        damper model (docs/design.md 4.3); the force gains and the mass are fitted.
    skip_s
        Leading part of the record left out (settling, 0 A) [s]; its commands still
        feed the delay line.
    max_delay_s
        Longest transport delay searched [s].
    lags_s
        Coarse grid of lag time constants [s], evenly spaced from 0.
    halves
        Also fit each half of the record on its own (repeatability).

    Returns
    -------
    DelayFit
        The delay, its split and the fit quality.

    Raises
    ------
    SeatctlError
        When the record is too short or the current explains nothing of the motion
        (the excitation is off, or the seat does not move).
    """
    acc_seat = np.asarray(acc_seat, dtype=np.float64)
    acc_base = np.asarray(acc_base, dtype=np.float64)
    rel_disp = np.asarray(rel_disp, dtype=np.float64)
    command_a = np.nan_to_num(np.asarray(command_a, dtype=np.float64), nan=0.0)
    skip = max(0, round(skip_s / period_s))
    max_shift = max(2, round(max_delay_s / period_s) + 1)
    valid = np.isfinite(acc_seat) & np.isfinite(acc_base) & np.isfinite(rel_disp)
    valid[:skip] = False
    rows = np.flatnonzero(valid).astype(np.intp)
    if len(rows) < max(500, 4 * max_shift) or int(np.isfinite(rel_disp).sum()) < 100:
        raise SeatctlError(
            f"delay fit: only {len(rows)} usable samples after the first {skip_s:g} s; "
            "the identification trial is too short or lost its sensor data"
        )
    if float(np.ptp(command_a[skip:])) <= 0.0:
        raise SeatctlError("delay fit: the current never changed during the record")

    def solve(use: NDArray[np.intp]) -> tuple[int, float, float, _Problem]:
        problem = _Problem(
            acc_seat,
            acc_base,
            rel_disp,
            command_a,
            use,
            period_s,
            max_shift,
            r_d,
            alpha3_s_m,
            k_1_s,
        )
        shift, lag, rss = _search(problem, lags_s)
        return shift, lag, rss, problem

    shift, lag, rss, problem = solve(rows)
    r2 = 1.0 - rss / problem.yy if problem.yy > 0.0 else 0.0
    if not r2 > 0.05:
        raise SeatctlError(
            f"delay fit: the current explains {100 * max(r2, 0.0):.1f} % of the seat's "
            "acceleration; is the excitation running and the amplifier connected?"
        )
    half: list[float] = []
    if halves:
        mid = len(rows) // 2
        for part in (rows[:mid], rows[mid:]):
            s2, l2, _, _ = solve(part)
            half.append(_total(s2, l2, period_s))
    return DelayFit(
        delay_s=_total(shift, lag, period_s),
        transport_delay_s=round((shift - 1) * period_s, 9),
        lag_s=lag,
        r2=float(r2),
        residual_rms_m_s2=math.sqrt(max(rss, 0.0) / len(rows)),
        samples=len(rows),
        half_delays_s=tuple(half),
    )


def _total(shift: int, lag_s: float, period_s: float) -> float:
    # A command written in tick j is first applied over tick j + 1 of the plant's own
    # clock, read back in the sample of tick j + 1: one tick of the shift is the loop's
    # read-then-write order, not a delay of the actuator.
    return round((shift - 1) * period_s + lag_s, 9)
