"""The metrics set of one run: what `simulate`, `compare` and `metrics` report (DESIGN §7, §11)."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from seatctl.errors import SeatctlError
from seatctl.metrics.comfort import (
    crest_factor,
    dominant_frequency_amplitude,
    fw_rms,
    mtvv,
    peak_to_peak,
    rms,
    vdv,
)
from seatctl.metrics.keys import METRIC_KEYS as METRIC_KEYS  # re-exported: callers import it here
from seatctl.metrics.weighting import apply_wk

#: Unit of each field, for tables.
UNITS: dict[str, str] = {
    "fw_rms": "m/s^2",
    "vdv": "m/s^1.75",
    "mtvv": "m/s^2",
    "crest": "-",
    "rms_rd": "m",
    "acc_pp": "m/s^2",
    "rd_pp": "m",
    "acc_peak": "m/s^2",
    "seat": "-",
    "i_mean": "A",
    "window_start_s": "s",
    "window_end_s": "s",
    "dominant_hz": "Hz",
    "dominant_amp": "m/s^2",
}


@dataclass(frozen=True, slots=True)
class Metrics:
    """ISO 2631-1 comfort metrics and motion statistics of one record, SI units.

    A field whose input channel was not given is NaN.

    Attributes
    ----------
    fw_rms
        Frequency-weighted (Wk) r.m.s. acceleration a_w, m/s² (ISO 2631-1:1997, 6.1).
    vdv
        Vibration dose value, m/s^1.75 (6.3.2).
    mtvv
        Maximum transient vibration value, 1 s linear running r.m.s., m/s² (6.3.1).
    crest
        Crest factor max|a_w| / a_w (6.2.1).
    rms_rd
        r.m.s. of the relative displacement q about static equilibrium, m.
    acc_pp
        Peak-to-peak of the unweighted acceleration, m/s².
    rd_pp
        Peak-to-peak of q, m.
    acc_peak
        max|acc| of the unweighted acceleration, m/s².
    seat
        SEAT = a_w(seat) / a_w(base), dimensionless.
    i_mean
        Mean commanded damper current, A.
    window_start_s, window_end_s
        Evaluation window on the record's clock, s: from the first sample used to one
        sample period after the last, so that end - start is the evaluated duration.
    dominant_hz, dominant_amp
        Largest spectral peak of the unweighted acceleration (0.5-80 Hz): Hz, m/s².
    """

    fw_rms: float
    vdv: float
    mtvv: float
    crest: float
    rms_rd: float
    acc_pp: float
    rd_pp: float
    acc_peak: float
    seat: float
    i_mean: float
    window_start_s: float
    window_end_s: float
    dominant_hz: float
    dominant_amp: float

    def to_dict(self) -> dict[str, float]:
        """All fields as ``{name: value}``, the DESIGN §11 keys first."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}


class NonFiniteMetricError(SeatctlError):
    """A metric of finite samples is not a finite number: the samples are too large for it
    (their squares or fourth powers overflow).

    Parameters
    ----------
    channel
        The input channel (``acc_seat``, ``acc_base``, ``rel_disp``, ``current``).
    metric
        The metric, or the step (``Wk weighting``), that overflowed.
    """

    def __init__(self, channel: str, metric: str) -> None:
        self.channel = channel
        self.metric = metric
        super().__init__(
            f"{channel}: values too large, {metric} is not a finite number (non-finite result)"
        )


_T = TypeVar("_T", float, tuple[float, float], NDArray[np.float64])


def _checked(channel: str, metric: str, strict: bool, fn: Callable[[], _T]) -> _T:
    """``fn()``, or, when ``strict``, ``fn()`` with overflow and invalid operations raised and
    an infinite result refused: a metric that overflowed must not print as null or 0."""
    if not strict:
        return fn()
    try:
        with np.errstate(over="raise", invalid="raise"):
            value = fn()
    except FloatingPointError:
        raise NonFiniteMetricError(channel, metric) from None
    if np.any(np.isinf(value)):
        raise NonFiniteMetricError(channel, metric)
    return value


def _channel(name: str, values: ArrayLike | None, n: int, start: int) -> NDArray[np.float64] | None:
    if values is None:
        return None
    a = np.asarray(values, dtype=float)
    if a.shape != (n,):
        raise ValueError(f"{name} has shape {a.shape}, expected ({n},) like acc_seat")
    return a[start:]


def compute_metrics(
    acc_seat: ArrayLike,
    fs_hz: float,
    *,
    acc_base: ArrayLike | None = None,
    rel_disp: ArrayLike | None = None,
    current: ArrayLike | None = None,
    skip_s: float = 2.0,
    mtvv_window_s: float = 1.0,
    t0_s: float = 0.0,
    refuse_overflow: bool = False,
    dominant: bool = True,
) -> Metrics:
    """Compute the metrics set of one record (DESIGN §7; ISO 2631-1:1997, 6).

    Wk is applied to the whole record, causally from rest, and only then is the start-up
    transient (of the plant and of the filter) cut: every metric is evaluated over the
    samples from ``skip_s`` on, and that window is reported.

    Parameters
    ----------
    acc_seat
        Seat (upper plate) acceleration in m/s², uniformly sampled at ``fs_hz``.
    fs_hz
        Sample rate in Hz.
    acc_base
        Base (lower plate) acceleration in m/s²; gives ``seat``.
    rel_disp
        Relative displacement q in m; gives ``rms_rd`` and ``rd_pp``.
    current
        Commanded damper current in A; gives ``i_mean``.
    skip_s
        Start-up time left out of every metric, s.
    mtvv_window_s
        Running r.m.s. integration time for MTVV, s.
    t0_s
        Time of the first sample, s; the window is reported on this clock.
    refuse_overflow
        Raise :class:`NonFiniteMetricError` when a metric overflows (samples so large that
        their squares or fourth powers are not finite), instead of returning inf, NaN or
        a crest factor of 0. For a recording a user gives; a run's own summary keeps
        whatever it can compute.
    dominant
        Find the dominant frequency and its amplitude (an FFT of the whole window and its
        refinement, the costliest metric); NaN when False.

    Returns
    -------
    Metrics
        NaN for the fields of channels not given (and ``mtvv`` when the window is
        shorter than ``mtvv_window_s``).

    Raises
    ------
    ValueError
        When the evaluation window is empty or a channel's length differs.
    NonFiniteMetricError
        With ``refuse_overflow``, naming the channel and the metric that overflowed.
    """
    if not (math.isfinite(fs_hz) and fs_hz > 0.0):
        raise ValueError(f"sample rate must be a positive number, got {fs_hz!r}")
    seat = np.asarray(acc_seat, dtype=float)
    if seat.ndim != 1:
        raise ValueError(f"acc_seat must be 1-D, got shape {seat.shape}")
    n = seat.size
    start = max(0, math.ceil(skip_s * fs_hz - 1e-9))
    if start >= n:
        raise ValueError(
            f"record of {n / fs_hz:g} s leaves nothing after skipping the first {skip_s:g} s"
        )
    base = _channel("acc_base", acc_base, n, 0)
    rd = _channel("rel_disp", rel_disp, n, start)
    cur = _channel("current", current, n, start)
    strict = refuse_overflow

    def check(channel: str, metric: str, fn: Callable[[], _T]) -> _T:
        return _checked(channel, metric, strict, fn)

    seat_w = check("acc_seat", "the Wk weighting", lambda: apply_wk(seat, fs_hz))[start:]
    seat_win = seat[start:]
    seat_fw = check("acc_seat", "fw_rms", lambda: fw_rms(seat_w))
    if base is None:
        seat_ratio = math.nan
    else:
        base_w = check("acc_base", "the Wk weighting", lambda: apply_wk(base, fs_hz))
        base_fw = check("acc_base", "fw_rms", lambda: fw_rms(base_w[start:]))
        seat_ratio = seat_fw / base_fw if base_fw > 0.0 else math.nan
    dom_hz, dom_amp = (
        check(
            "acc_seat",
            "the dominant frequency",
            lambda: dominant_frequency_amplitude(seat_win, fs_hz),
        )
        if dominant
        else (math.nan, math.nan)
    )
    seat_vdv = check("acc_seat", "vdv", lambda: vdv(seat_w, fs_hz))
    seat_mtvv = check("acc_seat", "mtvv", lambda: mtvv(seat_w, fs_hz, mtvv_window_s))
    seat_crest = check("acc_seat", "crest", lambda: crest_factor(seat_w))
    seat_pp = check("acc_seat", "acc_pp", lambda: peak_to_peak(seat_win))
    rms_rd = check("rel_disp", "rms_rd", lambda: rms(rd)) if rd is not None else math.nan
    rd_pp = check("rel_disp", "rd_pp", lambda: peak_to_peak(rd)) if rd is not None else math.nan
    i_mean = (
        check("current", "i_mean", lambda: float(np.mean(cur))) if cur is not None else math.nan
    )
    return Metrics(
        fw_rms=seat_fw,
        vdv=seat_vdv,
        mtvv=seat_mtvv,
        crest=seat_crest,
        rms_rd=rms_rd,
        acc_pp=seat_pp,
        rd_pp=rd_pp,
        acc_peak=float(np.max(np.abs(seat_win))),
        seat=seat_ratio,
        i_mean=i_mean,
        window_start_s=t0_s + start / fs_hz,
        window_end_s=t0_s + n / fs_hz,
        dominant_hz=dom_hz,
        dominant_amp=dom_amp,
    )


def base_metrics(
    acc_base: ArrayLike,
    fs_hz: float,
    *,
    skip_s: float = 2.0,
    mtvv_window_s: float = 1.0,
    t0_s: float = 0.0,
) -> Metrics:
    """The same metrics set for the base (excitation) acceleration on its own.

    ``fw_rms``, ``vdv``, ``mtvv``, ``crest``, ``acc_pp`` and ``acc_peak`` describe the
    base signal; ``seat``, ``rms_rd``, ``rd_pp``, ``i_mean`` and the dominant frequency
    (which no command reports for the base, and which costs as much as the rest together)
    are NaN. Parameters as in :func:`compute_metrics`.
    """
    return compute_metrics(
        acc_base, fs_hz, skip_s=skip_s, mtvv_window_s=mtvv_window_s, t0_s=t0_s, dominant=False
    )
