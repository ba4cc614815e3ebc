"""Transmissibility seat/base from a sweep or a random run, and its resonance.

The H1 estimate H = G_bs / G_bb (cross-spectral density of base and seat over the base
auto-spectral density) is unbiased by noise on the seat channel, which is where the
rig's measurement noise and the damper's nonlinearity show up; the coherence says how
much of the seat motion the base explains at each frequency.

Segmenting depends on the drive. A sweep visits each frequency once, so cutting it into
Welch segments leaves each segment with the system's lagging response to frequencies the
previous segment drove (measured on a 2 Hz, ζ = 0.1 oscillator swept 0.1-5 Hz in 120 s:
10 s segments put the peak 0.05 Hz low, one segment over the whole record 0.001 Hz).
The default is therefore one segment; random drives want averaging (``segment_s``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray


@dataclass(frozen=True, slots=True, eq=False)
class Transmissibility:
    """Acceleration transmissibility seat/base on a frequency grid.

    Attributes
    ----------
    freq_hz
        Frequencies in Hz (resolution 1 / segment length).
    h
        Complex H1 estimate, dimensionless.
    coherence
        Magnitude-squared coherence of base and seat, 0..1.
    """

    freq_hz: NDArray[np.float64]
    h: NDArray[np.complex128]
    coherence: NDArray[np.float64]

    @property
    def gain(self) -> NDArray[np.float64]:
        """|H|, dimensionless."""
        return np.abs(self.h)

    @property
    def phase_deg(self) -> NDArray[np.float64]:
        """Phase of seat relative to base in degrees."""
        return np.degrees(np.angle(self.h))


def transmissibility(
    acc_base: ArrayLike,
    acc_seat: ArrayLike,
    fs_hz: float,
    *,
    segment_s: float | None = None,
    overlap: float = 0.5,
) -> Transmissibility:
    """H1 transmissibility of seat over base acceleration (Hann window, mean removed).

    Parameters
    ----------
    acc_base, acc_seat
        Base (input) and seat (output) acceleration in m/s², same length and rate.
    fs_hz
        Sample rate in Hz.
    segment_s
        Welch segment length in s, resolution 1/segment_s (capped at the record). None,
        the default, uses the whole record as one segment: right for a sweep; for random
        excitation pass about 10 s to average (a single segment's coherence is 1).
    overlap
        Fraction of a segment shared with the next, 0 <= overlap < 1.

    Returns
    -------
    Transmissibility
        H1 = G_bs / G_bb and the coherence; bins where the base carries no power are NaN.
    """
    base = np.asarray(acc_base, dtype=float)
    seat = np.asarray(acc_seat, dtype=float)
    if base.shape != seat.shape or base.ndim != 1:
        raise ValueError(
            f"base and seat must be 1-D of equal length, got {base.shape}, {seat.shape}"
        )
    if not 0.0 <= overlap < 1.0:
        raise ValueError(f"overlap must be in [0, 1), got {overlap}")
    nperseg = base.size if segment_s is None else min(base.size, max(8, round(segment_s * fs_hz)))
    noverlap = int(overlap * nperseg)
    opts = {"fs": fs_hz, "window": "hann", "nperseg": nperseg, "noverlap": noverlap}
    # Imported here: scipy.signal costs 0.6-0.7 s at import, which every command that
    # imports seatctl.metrics but never asks for a transmissibility would pay.
    from scipy import signal

    freq, g_bb = signal.welch(base, **opts)
    _, g_ss = signal.welch(seat, **opts)
    # scipy's csd(x, y) averages conj(X)·Y: the base-to-seat cross-spectrum H1 needs.
    _, g_bs = signal.csd(base, seat, **opts)
    with np.errstate(divide="ignore", invalid="ignore"):
        has_power = g_bb > 0.0
        h = np.where(has_power, g_bs / np.where(has_power, g_bb, 1.0), np.nan + 0j)
        coherence = np.where(has_power & (g_ss > 0.0), np.abs(g_bs) ** 2 / (g_bb * g_ss), np.nan)
    return Transmissibility(
        np.asarray(freq), np.asarray(h, dtype=complex), np.asarray(coherence, dtype=float)
    )


def resonance_hz(tr: Transmissibility, band_hz: tuple[float, float] = (0.5, 10.0)) -> float:
    """Frequency of the transmissibility peak inside a band.

    The largest |H| bin in ``band_hz``, refined by a parabola through it and its two
    neighbours (a fraction of a bin; Welch bins are coarse next to a seat's resonance).

    Parameters
    ----------
    tr
        Transmissibility estimate.
    band_hz
        (low, high) search band in Hz.

    Returns
    -------
    float
        Resonance frequency in Hz; NaN when the band holds no finite estimate.
    """
    gain = tr.gain
    inside = np.flatnonzero(
        (tr.freq_hz >= band_hz[0]) & (tr.freq_hz <= band_hz[1]) & np.isfinite(gain)
    )
    if inside.size == 0:
        return math.nan
    k = int(inside[np.nanargmax(gain[inside])])
    if 0 < k < gain.size - 1 and np.all(np.isfinite(gain[k - 1 : k + 2])):
        gm, g0, gp = gain[k - 1 : k + 2]
        denom = gm - 2.0 * g0 + gp
        if denom < 0.0:
            delta = 0.5 * (gm - gp) / denom
            return float(tr.freq_hz[k] + delta * (tr.freq_hz[1] - tr.freq_hz[0]))
    return float(tr.freq_hz[k])
