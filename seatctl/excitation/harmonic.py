"""Harmonic base excitation z = A sin(2 pi f t) (docs/design.md 6)."""

from __future__ import annotations

import numpy as np

from seatctl.excitation.signal import BaseMotion, sample_times


def harmonic(
    amplitude_m: float, frequency_hz: float, duration_s: float, period_s: float
) -> BaseMotion:
    """Sinusoidal base displacement with its analytic velocity and acceleration.

    ``z = A sin(w t)``, ``zd = A w cos(w t)``, ``zdd = -A w^2 sin(w t)``, ``w = 2 pi f``.
    docs/design.md 6: 8 mm at 2 Hz in simulation, 10 mm on the rig test.

    Parameters
    ----------
    amplitude_m
        Displacement amplitude A [m].
    frequency_hz
        Frequency f [Hz].
    duration_s
        Duration D [s]; N = round(D / T) steps, N + 1 samples.
    period_s
        Sample (control) period T [s].

    Returns
    -------
    BaseMotion
        Named ``harmonic``.
    """
    t = sample_times(duration_s, period_s)
    w = 2.0 * np.pi * frequency_hz
    s, c = np.sin(w * t), np.cos(w * t)
    return BaseMotion(
        t=t,
        z=amplitude_m * s,
        zd=amplitude_m * w * c,
        zdd=-amplitude_m * w * w * s,
        name="harmonic",
        period_s=period_s,
    )
