"""Sine sweep of constant displacement amplitude (docs/design.md 6; paper Fig. 11).

The chirp is **logarithmic** (exponential): the instantaneous frequency is
``f(t) = f0 * (f1 / f0) ** (t / D)``, so every octave gets the same time. Over the
paper's 0.1-5 Hz a linear sweep would spend 2 % of the record below 0.2 Hz and most of
it above the 2 Hz resonance; the logarithmic one resolves the resonance and the
isolation region alike for a transmissibility estimate.
"""

from __future__ import annotations

import math

import numpy as np

from seatctl.excitation.signal import BaseMotion, sample_times


def sweep(
    amplitude_m: float,
    start_hz: float,
    end_hz: float,
    duration_s: float,
    period_s: float,
) -> BaseMotion:
    """Logarithmic sine sweep ``z = A sin(phi(t))`` with analytic derivatives.

    ``phi(t) = 2 pi f0 D / ln(k) * (k^(t/D) - 1)``, ``k = f1 / f0``;
    ``phi' = 2 pi f(t)``, ``phi'' = phi' ln(k) / D``;
    ``zd = A phi' cos(phi)``, ``zdd = A (phi'' cos(phi) - phi'^2 sin(phi))``.
    With ``f1 == f0`` it is the harmonic at that frequency. A downward sweep
    (``f1 < f0``) uses the same formulas.

    Parameters
    ----------
    amplitude_m
        Displacement amplitude A [m] (paper: +/-8 mm).
    start_hz, end_hz
        Frequencies f0, f1 at the first and last sample [Hz] (paper: 0.1 and 5 Hz).
    duration_s
        Duration D [s] over which the sweep runs.
    period_s
        Sample period [s].

    Returns
    -------
    BaseMotion
        Named ``sweep``.
    """
    t = sample_times(duration_s, period_s)
    span = t[-1]
    ratio = end_hz / start_hz
    log_ratio = math.log(ratio)
    if abs(log_ratio) < 1e-12:
        phase = 2.0 * np.pi * start_hz * t
        dphase = np.full_like(t, 2.0 * np.pi * start_hz)
        ddphase = np.zeros_like(t)
    else:
        growth = np.exp(log_ratio * t / span)
        phase = 2.0 * np.pi * start_hz * span / log_ratio * (growth - 1.0)
        dphase = 2.0 * np.pi * start_hz * growth
        ddphase = dphase * log_ratio / span
    s, c = np.sin(phase), np.cos(phase)
    return BaseMotion(
        t=t,
        z=amplitude_m * s,
        zd=amplitude_m * dphase * c,
        zdd=amplitude_m * (ddphase * c - dphase * dphase * s),
        name="sweep",
        period_s=period_s,
    )


def instantaneous_frequency_hz(
    start_hz: float, end_hz: float, duration_s: float, t: np.ndarray
) -> np.ndarray:
    """Frequency of the sweep at times ``t`` [Hz]: ``f0 * (f1 / f0) ** (t / D)``."""
    return start_hz * (end_hz / start_hz) ** (np.asarray(t, dtype=np.float64) / duration_s)
