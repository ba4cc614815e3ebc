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

from seatctl.metrics.dtft import dtft

#: ISO 2631-1:1997 clause 1 (scope): health and comfort are assessed over 0.5-80 Hz.
ISO_BAND_HZ = (0.5, 80.0)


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
    # a**4 goes through pow() per element (35-50 ms on a 310 s record), and np.dot hands
    # the sum to the BLAS thread pool, which on a busy machine costs more than the sum:
    # einsum squares the squares and sums them in one loop.
    squares = a * a
    return float(np.einsum("i,i->", squares, squares) / fs_hz) ** 0.25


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


def _log_parabola_vertex(
    values: NDArray[np.float64],
) -> tuple[float, float] | None:
    """Offset (in grid steps, within +-1) and log-value of the vertex of the parabola
    through the logs of three equally spaced positive values; None when they do not
    curve down around the middle one."""
    if not np.all(values > 0.0):
        return None
    lm, l0, lp = np.log(values)
    denom = lm - 2.0 * l0 + lp
    if not denom < 0.0:
        return None
    delta = min(1.0, max(-1.0, float(0.5 * (lm - lp) / denom)))
    return delta, float(l0 - 0.25 * (lm - lp) * delta)


def dominant_frequency_amplitude(
    acc: ArrayLike, fs_hz: float, band_hz: tuple[float, float] = ISO_BAND_HZ
) -> tuple[float, float]:
    """Frequency and amplitude of the largest spectral peak (paper Fig. 15e).

    The peak of the Hann-windowed amplitude spectrum of the mean-removed signal, taken as
    a continuous function of frequency: the largest bin inside ``band_hz`` (default the
    ISO 2631-1 0.5-80 Hz range, so that sensor drift near DC does not count) of an FFT
    zero-padded to the next power of two, refined by a parabola through the
    log-amplitudes of that bin and its neighbours, then twice more by the same parabola
    through three values of the windowed transform evaluated exactly
    (:func:`seatctl.metrics.dtft.dtft`) an eighth and a sixty-fourth of an unpadded bin
    fs/N apart. For a sine of 20 cycles or more anywhere between bins, the amplitude
    comes out within 1e-6 and the frequency within 1e-5 of fs/N (tests check both against the
    sine's own values and against a x64 zero-padded spectrum); other lines shift both by
    the leakage of their window sidelobes.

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
    # A power of two at least as long as the record: the grid is never coarser than
    # fs/N, which is all the search for the peak's bin needs; the exact refinement below
    # replaces the x4 padding (2^21 points at 310 s) this once used.
    n_fft = 1 << (x.size - 1).bit_length()
    window = np.hanning(x.size)
    weighted = (x - np.mean(x)) * window
    gain = float(np.sum(window))
    spec = np.fft.rfft(weighted, n=n_fft)
    step_hz = fs_hz / n_fft
    lo = max(0, math.ceil(band_hz[0] / step_hz))
    hi = min(spec.size - 1, math.floor(band_hz[1] / step_hz))
    if hi < lo:
        return math.nan, math.nan
    # Dividing by the window's coherent gain makes a sine of amplitude A peak at A.
    amp = 2.0 * np.abs(spec[max(0, lo - 1) : hi + 2]) / gain
    first = max(0, lo - 1)
    if first == 0:
        amp[0] *= 0.5
    inside = amp[lo - first : hi - first + 1]
    if not np.any(inside > 0.0):
        return math.nan, math.nan
    k = lo + int(np.argmax(inside))
    f_hz = k * step_hz
    if 0 < k < spec.size - 1:
        coarse = _log_parabola_vertex(amp[k - first - 1 : k - first + 2])
        if coarse is not None:
            f_hz += coarse[0] * step_hz
    if x.size < 3:
        return f_hz, float(amp[k - first])
    # Two rounds, an eighth and then a sixty-fourth of fs/N apart: the first corrects the
    # coarse grid's error (up to a few hundredths of a bin), the second the parabola's
    # own, which on a broadband peak is not a window's main lobe.
    for spacing in (8.0, 64.0):
        half_hz = fs_hz / x.size / spacing
        probes = f_hz + half_hz * np.array([-1.0, 0.0, 1.0])
        fine = 2.0 * np.abs(dtft(weighted, probes, fs_hz)) / gain
        vertex = _log_parabola_vertex(fine)
        if vertex is None:
            return f_hz, float(fine[1])
        f_hz, a = f_hz + vertex[0] * half_hz, math.exp(vertex[1])
    return f_hz, a
