"""Comfort and motion metrics of one acceleration record (ISO 2631-1:1997, 6.2-6.3).

The ISO metrics (:func:`fw_rms`, :func:`vdv`, :func:`mtvv`, :func:`crest_factor`) take the
*frequency-weighted* acceleration a_w, i.e. the output of
:func:`seatctl.metrics.weighting.apply_wk`; the plain statistics (:func:`rms`,
:func:`peak_to_peak`) and the spectra take whatever signal they are given.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

#: ISO 2631-1:1997 clause 1 (scope): health and comfort are assessed over 0.5-80 Hz.
ISO_BAND_HZ = (0.5, 80.0)

#: Zero-padding limit of the dominant-peak search (4 Mi points, 32 MiB of spectrum).
_MAX_FFT = 1 << 22


def _samples(x: ArrayLike) -> NDArray[np.float64]:
    a = np.asarray(x, dtype=float)
    if a.ndim != 1:
        raise ValueError(f"expected a 1-D signal, got shape {a.shape}")
    if a.size == 0:
        raise ValueError("empty signal")
    return a


def rms(x: ArrayLike) -> float:
    """Root mean square √(mean(x²)), in the unit of ``x``.

    Parameters
    ----------
    x
        Samples (for example relative displacement in m for RMS_rd).
    """
    a = _samples(x)
    return math.sqrt(float(np.mean(a * a)))


def fw_rms(acc_w: ArrayLike) -> float:
    """Frequency-weighted r.m.s. acceleration a_w (ISO 2631-1:1997, 6.1, eq. 1).

    Parameters
    ----------
    acc_w
        Frequency-weighted acceleration in m/s² over the evaluation window.

    Returns
    -------
    float
        a_w = [1/T ∫ a_w²(t) dt]^½ in m/s².
    """
    return rms(acc_w)


def vdv(acc_w: ArrayLike, fs_hz: float) -> float:
    """Fourth-power vibration dose value (ISO 2631-1:1997, 6.3.2, eq. 5).

    Parameters
    ----------
    acc_w
        Frequency-weighted acceleration in m/s² over the evaluation window.
    fs_hz
        Sample rate in Hz.

    Returns
    -------
    float
        VDV = [∫ a_w⁴(t) dt]^¼ in m/s^1.75 (rectangle-rule integral over the window).
    """
    a = _samples(acc_w)
    return float(np.sum(a**4) / fs_hz) ** 0.25


def running_rms(acc_w: ArrayLike, fs_hz: float, window_s: float = 1.0) -> NDArray[np.float64]:
    """Running r.m.s. by linear integration (ISO 2631-1:1997, 6.3.1, eq. 2).

    a_w(t0) = [1/τ ∫_{t0-τ}^{t0} a_w²(t) dt]^½, evaluated at every sample t0 whose whole
    window [t0 - τ, t0] lies inside the record (the standard's alternative, exponential
    integration, is not used).

    Parameters
    ----------
    acc_w
        Frequency-weighted acceleration in m/s².
    fs_hz
        Sample rate in Hz.
    window_s
        Integration time τ in s (the standard recommends 1 s).

    Returns
    -------
    numpy.ndarray
        One value per complete window, in m/s²; empty when the record is shorter than τ.
    """
    a = _samples(acc_w)
    n = max(1, round(window_s * fs_hz))
    if a.size < n:
        return np.empty(0)
    energy = np.concatenate([[0.0], np.cumsum(a * a)])
    window_sums = energy[n:] - energy[:-n]
    # Differences of a running sum can dip a few ulps below zero where the signal is silent.
    return np.sqrt(np.maximum(window_sums, 0.0) / n)


def mtvv(acc_w: ArrayLike, fs_hz: float, window_s: float = 1.0) -> float:
    """Maximum transient vibration value (ISO 2631-1:1997, 6.3.1, eq. 3).

    The largest value of the linear-integration running r.m.s. (:func:`running_rms`).
    When the record spans a whole number of windows MTVV ≥ a_w, since the disjoint
    windows average to a_w²; on other lengths a burst confined to the uncovered ends can
    in principle leave it slightly below.

    Parameters
    ----------
    acc_w
        Frequency-weighted acceleration in m/s² over the evaluation window.
    fs_hz
        Sample rate in Hz.
    window_s
        Integration time τ in s (1 s, as the standard recommends).

    Returns
    -------
    float
        MTVV in m/s²; NaN when the record is shorter than one window.
    """
    values = running_rms(acc_w, fs_hz, window_s)
    return float(np.max(values)) if values.size else math.nan


def crest_factor(acc_w: ArrayLike) -> float:
    """Crest factor max|a_w| / a_w (ISO 2631-1:1997, 6.2.1).

    Parameters
    ----------
    acc_w
        Frequency-weighted acceleration in m/s² over the evaluation window.

    Returns
    -------
    float
        Dimensionless; NaN for an all-zero signal, and for one whose r.m.s. overflowed
        (never the 0 that max / inf would give).
    """
    a = _samples(acc_w)
    level = rms(a)
    return float(np.max(np.abs(a))) / level if 0.0 < level < math.inf else math.nan


def peak_to_peak(x: ArrayLike) -> float:
    """Peak-to-peak value max(x) - min(x), in the unit of ``x``."""
    a = _samples(x)
    return float(np.max(a) - np.min(a))


def _amplitude_spectrum(
    x: NDArray[np.float64], fs_hz: float, n_fft: int
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    window = np.hanning(x.size)
    spec = np.fft.rfft((x - np.mean(x)) * window, n=n_fft)
    # Dividing by the window's coherent gain makes a sine of amplitude A peak at A.
    amp = 2.0 * np.abs(spec) / np.sum(window)
    amp[0] *= 0.5
    freq = np.asarray(np.fft.rfftfreq(n_fft, d=1.0 / fs_hz), dtype=np.float64)
    return freq, amp


def spectrum(acc: ArrayLike, fs_hz: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """One-sided amplitude spectrum for plotting (Hann window, mean removed).

    Scaled so that a sine of amplitude A centred on a bin reads A (coherent-gain
    correction); between bins a sine reads up to 15 % low (Hann scalloping).

    Parameters
    ----------
    acc
        Signal (for example seat acceleration in m/s²), uniformly sampled.
    fs_hz
        Sample rate in Hz.

    Returns
    -------
    freq_hz, amplitude
        Bin frequencies in Hz (resolution fs/N) and amplitudes in the unit of ``acc``.
    """
    x = _samples(acc)
    return _amplitude_spectrum(x, fs_hz, x.size)


def dominant_frequency_amplitude(
    acc: ArrayLike, fs_hz: float, band_hz: tuple[float, float] = ISO_BAND_HZ
) -> tuple[float, float]:
    """Frequency and amplitude of the largest spectral peak (paper Fig. 15e).

    Hann-windowed amplitude spectrum of the mean-removed signal, zero-padded ×4 and
    refined by a parabola through the log-amplitudes of the three bins around the peak:
    for a pure sine anywhere between bins the amplitude comes out within 0.002 % and the
    frequency within 1e-4 of an unpadded bin (measured; a test checks 0.1 %). Padding
    stops at 4 Mi points (records over about 17 min at 1 kHz get less, the
    amplitude error rising towards 0.4 % for no padding at all), to bound memory. The
    search is limited to ``band_hz`` (default the ISO 2631-1 0.5-80 Hz range), so sensor
    drift near DC does not count as the dominant frequency.

    Parameters
    ----------
    acc
        Signal (seat acceleration, m/s²), uniformly sampled.
    fs_hz
        Sample rate in Hz.
    band_hz
        (low, high) search band in Hz.

    Returns
    -------
    frequency_hz, amplitude
        Peak frequency in Hz and its amplitude in the unit of ``acc`` (a sine of
        amplitude A gives A); (NaN, NaN) when the band holds no spectral line.
    """
    x = _samples(acc)
    n_fft = max(
        1 << math.ceil(math.log2(x.size)), min(1 << math.ceil(math.log2(4 * x.size)), _MAX_FFT)
    )
    freq, amp = _amplitude_spectrum(x, fs_hz, n_fft)
    inside = np.flatnonzero((freq >= band_hz[0]) & (freq <= band_hz[1]))
    if inside.size == 0 or not np.any(amp[inside] > 0.0):
        return math.nan, math.nan
    k = int(inside[np.argmax(amp[inside])])
    if 0 < k < freq.size - 1 and np.all(amp[k - 1 : k + 2] > 0.0):
        lm, l0, lp = np.log(amp[k - 1 : k + 2])
        denom = lm - 2.0 * l0 + lp
        if denom < 0.0:
            delta = 0.5 * (lm - lp) / denom
            df = freq[1] - freq[0]
            return float(freq[k] + delta * df), float(np.exp(l0 - 0.25 * (lm - lp) * delta))
    return float(freq[k]), float(amp[k])
