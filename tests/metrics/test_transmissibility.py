"""Transmissibility of a known linear base-excited oscillator against its analytic peak."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from seatctl.metrics.transmissibility import resonance_hz, transmissibility

FS = 1000.0


def _oscillator(fn_hz: float, zeta: float) -> signal.lti:
    # Seat acceleration over base acceleration of a mass on a spring and a viscous damper.
    wn = 2 * math.pi * fn_hz
    return signal.lti([2 * zeta * wn, wn**2], [1.0, 2 * zeta * wn, wn**2])


def _analytic_peak_hz(fn_hz: float, zeta: float) -> float:
    # d|H|/dω = 0 for H = (1 + 2jζr)/(1 - r² + 2jζr): r² = (√(1 + 8ζ²) - 1) / (4ζ²).
    return fn_hz * math.sqrt(math.sqrt(1 + 8 * zeta**2) - 1) / (2 * zeta)


def _analytic_gain(fn_hz: float, zeta: float, f_hz: float) -> float:
    r = f_hz / fn_hz
    return abs((1 + 2j * zeta * r) / (1 - r * r + 2j * zeta * r))


@pytest.mark.parametrize(("fn_hz", "zeta"), [(2.0, 0.1), (2.3, 0.25)])
def test_noise_driven_oscillator_peaks_at_analytic_resonance(fn_hz: float, zeta: float) -> None:
    n = int(200 * FS)
    t = np.arange(n) / FS
    base = np.random.default_rng(7).standard_normal(n)
    _, seat, _ = signal.lsim(_oscillator(fn_hz, zeta), base, t)
    tr = transmissibility(base, seat, FS, segment_s=10.0)
    peak = _analytic_peak_hz(fn_hz, zeta)
    assert resonance_hz(tr, (0.5, 5.0)) == pytest.approx(peak, abs=0.02)
    band = (tr.freq_hz > 0.5) & (tr.freq_hz < 5.0)
    expected = np.array([_analytic_gain(fn_hz, zeta, f) for f in tr.freq_hz[band]])
    # Hann leakage smears a ζ = 0.1 peak (half-power width 0.4 Hz) over 0.1 Hz bins.
    assert np.max(np.abs(tr.gain[band] / expected - 1)) < 0.1
    assert np.min(tr.coherence[band]) > 0.9


def test_sweep_driven_oscillator_peaks_at_analytic_resonance() -> None:
    fn_hz, zeta = 2.0, 0.1
    t = np.arange(int(120 * FS)) / FS
    base = signal.chirp(t, 0.1, t[-1], 5.0)
    _, seat, _ = signal.lsim(_oscillator(fn_hz, zeta), base, t)
    tr = transmissibility(base, seat, FS)
    assert resonance_hz(tr, (0.5, 5.0)) == pytest.approx(_analytic_peak_hz(fn_hz, zeta), abs=0.01)


def test_resonance_outside_band_is_nan() -> None:
    base = np.random.default_rng(0).standard_normal(4000)
    tr = transmissibility(base, base, FS, segment_s=1.0)
    assert math.isnan(resonance_hz(tr, (600.0, 700.0)))


def test_mismatched_lengths_are_refused() -> None:
    with pytest.raises(ValueError, match="equal length"):
        transmissibility(np.zeros(10), np.zeros(11), FS)
