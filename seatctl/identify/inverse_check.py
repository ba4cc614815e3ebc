"""Round trip of a damper model through its inverse (paper eq. 8 and 39; docs/design.md 4.3).

Drive the forward model with a known current profile along a harmonic piston motion,
ask the inverse model for the current that produces each force, and feed that current
through the forward model again. The current error shows where the inverse cannot see
the current (its guard band around n = 0, where the force hardly depends on current);
the force error shows what that costs the controller, which only cares about force.

Both directions use the one implementation in :mod:`seatctl.kernels.model.damper`. Whether a
sample is in the guard band is decided from the forward model alone: the force is linear
in current, so dF/dI = F(1 A) - F(0 A) exactly, and the inverse gives up where
|dF/dI| is below the guard.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from seatctl.errors import UsageError
from seatctl.kernels.model.damper import DamperParams, damper_force_array, inverse_current


@dataclass(frozen=True, slots=True)
class InverseCheck:
    """Result of :func:`check_inverse` (currents in A, forces in N).

    Attributes
    ----------
    current_rms_error_a, current_max_error_a
        R.m.s. and largest |recovered - driven| current over every sample.
    current_rms_error_outside_guard_a, current_max_error_outside_guard_a
        The same over the samples outside the guard band (where recovery is possible).
    force_rms_error_n, force_max_error_n
        R.m.s. and largest |re-computed - driven| force.
    force_pp_n
        Peak-to-peak driven force, to read the force errors against.
    guard_fraction
        Fraction of the time the inverse is in its guard band (|dF/dI| < guard: 0 A out).
    n_samples
        Samples in the check.
    amplitude_m, frequency_hz, i_max_a, current_period_s, duration_s, velocity_noise_m_s
        The test conditions.
    """

    current_rms_error_a: float
    current_max_error_a: float
    current_rms_error_outside_guard_a: float
    current_max_error_outside_guard_a: float
    force_rms_error_n: float
    force_max_error_n: float
    force_pp_n: float
    guard_fraction: float
    n_samples: int
    amplitude_m: float
    frequency_hz: float
    i_max_a: float
    current_period_s: float
    duration_s: float
    velocity_noise_m_s: float


def current_profile(
    t_s: NDArray[np.float64], i_max_a: float, period_s: float
) -> NDArray[np.float64]:
    """Triangle wave from 0 to ``i_max_a`` and back, one cycle per ``period_s``."""
    phase = np.mod(t_s / period_s, 1.0)
    return np.asarray(i_max_a * (1.0 - np.abs(2.0 * phase - 1.0)))


def check_inverse(
    params: DamperParams,
    *,
    i_max_a: float = 2.0,
    amplitude_m: float = 0.008,
    frequency_hz: float = 2.0,
    duration_s: float = 10.0,
    sample_rate_hz: float = 1000.0,
    current_period_s: float = 3.7,
    velocity_noise_m_s: float = 0.0,
    seed: int = 0,
) -> InverseCheck:
    """Forward -> inverse -> forward round trip of a damper model.

    Parameters
    ----------
    params
        Damper parameters (``guard`` is the inverse's denominator threshold [N/A]).
    i_max_a
        Top of the current profile and the inverse's clamp [A].
    amplitude_m, frequency_hz
        Harmonic axial piston motion x = A sin(2 pi f t) (default 8 mm, 2 Hz: the
        paper's characterisation test, §2.2.1).
    duration_s, sample_rate_hz
        Length and rate of the check (default 10 s at the control rate, 1 kHz).
    current_period_s
        Period of the triangle current profile; 3.7 s is not a multiple of the motion's
        period, so every current meets every phase of the stroke.
    velocity_noise_m_s
        Standard deviation of white noise on the velocity the inverse is given (the
        controller sees an estimate, docs/design.md 4.6); the damper itself moves with the
        true velocity. 0 (default) checks the algebra alone.
    seed
        Seed of that noise.

    Returns
    -------
    InverseCheck
    """
    if not (
        velocity_noise_m_s >= 0.0
        and i_max_a > 0.0
        and amplitude_m > 0.0
        and frequency_hz > 0.0
        and duration_s > 0.0
        and sample_rate_hz > 0.0
        and current_period_s > 0.0
    ):
        raise UsageError(
            "inverse check: current, amplitude, frequency, duration, rate and "
            "current period must all be positive"
        )
    n = math.floor(duration_s * sample_rate_hz) + 1
    t = np.arange(n) / sample_rate_hz
    omega = 2.0 * math.pi * frequency_hz
    x = amplitude_m * np.sin(omega * t)
    v = amplitude_m * omega * np.cos(omega * t)
    current = current_profile(t, i_max_a, current_period_s)
    force = damper_force_array(current, x, v, params)
    v_seen = (
        v + np.random.default_rng(seed).normal(0.0, velocity_noise_m_s, n)
        if (velocity_noise_m_s > 0.0)
        else v
    )
    recovered = np.array(
        [
            inverse_current(float(force[j]), float(x[j]), float(v_seen[j]), params, i_max_a)
            for j in range(n)
        ]
    )
    force_again = damper_force_array(recovered, x, v, params)
    # The guard acts on the state the inverse is given.
    authority = damper_force_array(1.0, x, v_seen, params) - damper_force_array(
        0.0, x, v_seen, params
    )
    in_guard = ~(np.abs(authority) >= params.guard)
    current_error = np.abs(recovered - current)
    force_error = np.abs(force_again - force)
    outside = current_error[~in_guard]
    return InverseCheck(
        current_rms_error_a=float(np.sqrt(np.mean(current_error**2))),
        current_max_error_a=float(np.max(current_error)),
        current_rms_error_outside_guard_a=(
            float(np.sqrt(np.mean(outside**2))) if outside.size else math.nan
        ),
        current_max_error_outside_guard_a=float(np.max(outside)) if outside.size else math.nan,
        force_rms_error_n=float(np.sqrt(np.mean(force_error**2))),
        force_max_error_n=float(np.max(force_error)),
        force_pp_n=float(np.ptp(force)),
        guard_fraction=float(np.mean(in_guard)),
        n_samples=n,
        amplitude_m=amplitude_m,
        frequency_hz=frequency_hz,
        i_max_a=i_max_a,
        current_period_s=current_period_s,
        duration_s=duration_s,
        velocity_noise_m_s=velocity_noise_m_s,
    )
