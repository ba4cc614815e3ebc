"""The dominant spectral peak against closed forms (sines of known frequency and amplitude
between bins) and against a brute-force maximisation of the same windowed spectrum."""

from __future__ import annotations

import math

import numpy as np
import pytest

from seatctl.metrics.comfort import dominant_frequency_amplitude

FS = 1000.0


def _sine(amplitude: float, f_hz: float, n: int, phase: float) -> np.ndarray:
    return amplitude * np.sin(2 * np.pi * f_hz * np.arange(n) / FS + phase)


def _peak_by_search(x: np.ndarray, lo_hz: float, hi_hz: float) -> tuple[float, float]:
    """Maximum of the Hann-windowed amplitude spectrum by golden-section search on
    [lo_hz, hi_hz], each value a direct numpy sum: no FFT, no parabola."""
    w = np.hanning(x.size)
    xw = (x - np.mean(x)) * w
    m = np.arange(x.size)

    def amp(f_hz: float) -> float:
        phase = -2.0 * np.pi * np.mod(m * (f_hz / FS), 1.0)
        return float(2.0 * abs(np.sum(xw * np.exp(1j * phase))) / np.sum(w))

    ratio = (math.sqrt(5.0) - 1.0) / 2.0
    a, b = lo_hz, hi_hz
    c, d = b - ratio * (b - a), a + ratio * (b - a)
    fc, fd = amp(c), amp(d)
    for _ in range(60):
        if fc > fd:
            b, d, fd = d, c, fc
            c = b - ratio * (b - a)
            fc = amp(c)
        else:
            a, c, fc = c, d, fd
            d = a + ratio * (b - a)
            fd = amp(d)
    f_hz = 0.5 * (a + b)
    return f_hz, amp(f_hz)


CASES = [
    # (duration s, frequency Hz, amplitude, phase rad): between bins, off any power-of-two
    # grid, from near the band's low edge to its high one and from 10 s to a 310 s record,
    # 20 cycles or more (with fewer, the sine's negative-frequency image leaks into the
    # peak by more than these tolerances).
    (10.0, 2.07, 0.4, 0.3),
    (60.0, 0.537, 0.4, 0.3),
    (10.3, 7.123456, 1.7, 2.0),
    (37.7, 2.0371, 1.2, 0.4),
    (60.0, 2.4999, 0.55, 5.1),
    (60.0, 44.4441, 3.0, 1.1),
    (310.0, 1.41421, 0.8, 4.0),
    (310.0, 79.3, 0.05, 0.7),
]


@pytest.mark.parametrize(("duration_s", "f_hz", "amplitude", "phase"), CASES)
def test_sine_between_bins_reads_its_frequency_and_amplitude(
    duration_s: float, f_hz: float, amplitude: float, phase: float
) -> None:
    n = round(duration_s * FS)
    freq, amp = dominant_frequency_amplitude(_sine(amplitude, f_hz, n, phase), FS)
    bin_hz = FS / n
    assert abs(freq - f_hz) <= 1e-5 * bin_hz
    assert amp == pytest.approx(amplitude, rel=1e-6)


def test_sum_of_sines_reads_the_larger_line() -> None:
    n = 45_500
    x = _sine(1.0, 6.31, n, 0.2) + _sine(0.6, 17.77, n, 1.3) + _sine(0.3, 2.2, n, 2.9)
    freq, amp = dominant_frequency_amplitude(x, FS)
    # The other lines' Hann sidelobes, 260 bins and more away, leak below 1e-6.
    assert freq == pytest.approx(6.31, abs=1e-4 * FS / n)
    assert amp == pytest.approx(1.0, rel=1e-5)
    ref_hz, ref_amp = _peak_by_search(x, 6.31 - 2 * FS / n, 6.31 + 2 * FS / n)
    assert freq == pytest.approx(ref_hz, abs=1e-5 * FS / n)
    assert amp == pytest.approx(ref_amp, rel=1e-7)


@pytest.mark.parametrize("seed", [0, 1])
def test_noisy_sine_reads_the_maximum_of_its_own_spectrum(seed: int) -> None:
    n = 60_001
    rng = np.random.default_rng(seed)
    x = _sine(1.0, 3.3333, n, 0.5) + 0.5 * rng.standard_normal(n) + 0.2
    freq, amp = dominant_frequency_amplitude(x, FS)
    # Against the sine: the noise moves the peak by its spectral level (about 0.5 %).
    assert freq == pytest.approx(3.3333, abs=0.1 * FS / n)
    assert amp == pytest.approx(1.0, abs=0.03)
    # Against the spectrum it was given: the continuous maximum, found another way.
    ref_hz, ref_amp = _peak_by_search(x, 3.3333 - FS / n, 3.3333 + FS / n)
    assert freq == pytest.approx(ref_hz, abs=1e-4 * FS / n)
    assert amp == pytest.approx(ref_amp, rel=1e-6)


def test_band_without_a_bin_gives_nan() -> None:
    x = _sine(1.0, 5.0, 1000, 0.0)
    freq, amp = dominant_frequency_amplitude(x, FS, band_hz=(5.1, 5.2))
    assert math.isnan(freq)
    assert math.isnan(amp)
