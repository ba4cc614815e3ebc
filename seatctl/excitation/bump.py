"""Isolated 1 - cos bump (docs/design.md 6; paper Fig. 13)."""

from __future__ import annotations

import numpy as np

from seatctl.excitation.signal import BaseMotion, sample_times


def bump(
    height_m: float,
    start_s: float,
    width_s: float,
    duration_s: float,
    period_s: float,
) -> BaseMotion:
    """One bump ``z = (h/2)(1 - cos(2 pi (t - t0) / T))`` on ``[t0, t0 + T]``, zero elsewhere.

    Velocity and acceleration are the analytic derivatives inside the bump and zero
    outside. Displacement and velocity are continuous; acceleration steps to
    ``(h/2)(2 pi / T)^2`` at both edges, as the closed form implies.

    Parameters
    ----------
    height_m
        Peak height h [m] (default 10 mm).
    start_s
        Start t0 [s] (paper: 1.38 s).
    width_s
        Length T [s] (paper: 0.40 s).
    duration_s
        Record length [s]; a bump running past it is cut off.
    period_s
        Sample period [s].

    Returns
    -------
    BaseMotion
        Named ``bump``.
    """
    t = sample_times(duration_s, period_s)
    inside = (t >= start_s) & (t <= start_s + width_s)
    w = 2.0 * np.pi / width_s
    arg = w * (t - start_s)
    half = 0.5 * height_m
    return BaseMotion(
        t=t,
        z=np.where(inside, half * (1.0 - np.cos(arg)), 0.0),
        zd=np.where(inside, half * w * np.sin(arg), 0.0),
        zdd=np.where(inside, half * w * w * np.cos(arg), 0.0),
        name="bump",
        period_s=period_s,
    )
