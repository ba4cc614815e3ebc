"""ISO 2631-1 frequency weighting Wk (vertical, seated) as second-order sections.

ISO 2631-1:1997, Annex A (the filter definition ISO 8041 also uses) writes
Wk as the product of four analog second-order sections, ω = 2πf:

- band-limiting high-pass  H_h = s² / (s² + ω1 s/Q1 + ω1²),        f1 = 0.4 Hz,
- band-limiting low-pass   H_l = ω2² / (s² + ω2 s/Q1 + ω2²),       f2 = 100 Hz,
  both Butterworth, Q1 = 1/√2;
- a-v transition           H_t = (1 + s/ω3) / (1 + s/(Q4 ω4) + s²/ω4²),
  f3 = f4 = 12.5 Hz, Q4 = 0.63;
- upward step              H_s = (s² + ω5 s/Q5 + ω5²) / (s² + ω6 s/Q6 + ω6²),
  f5 = 2.37 Hz, Q5 = 0.91, f6 = 3.35 Hz, Q6 = 0.91.

Each section is discretised on its own (a single eighth-order polynomial loses its
low-frequency poles to rounding). Two methods are used, chosen per section:

- **bilinear, pre-warped at the section's corner**. Exact at the corner; elsewhere the
  tan() frequency compression errs by about (πf/fs)²/3 in frequency, which is nothing for
  the 0.4 Hz high-pass and the 2.4-3.4 Hz step (their response is flat above a few Hz)
  and +0.7 % at 80 Hz for the 100 Hz low-pass at 1 kHz;
- **magnitude-matched**: poles by the matched z-transform (z = e^{sT}), numerator fitted
  so that |H| equals the analog magnitude exactly at DC, at the corner and at Nyquist.
  Used for the a-v transition, whose 1/f slope above 12.5 Hz the bilinear map would bend
  by -2.1 % at 80 Hz (1 kHz), and for any section whose corner is at or above fs/4, where
  pre-warping cannot be done (the corner would sit at or beyond tan()'s pole).

At fs = 1 kHz the cascade then lies within 0.25 % of ISO 2631-1 Table 3 at every tabulated
frequency (0.5-80 Hz) and within 1.3 % of the analog Wk up to 100 Hz (tests check both).
The magnitude-matched sections add phase lag at high frequency (about 10° at 80 Hz at
1 kHz, a delay below one sample), which no r.m.s. metric sees.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike, NDArray

from seatctl.metrics.sos import sosfilt

#: Butterworth quality factor of the band-limiting filters.
Q1 = 1.0 / math.sqrt(2.0)
F1_HZ, F2_HZ = 0.4, 100.0
F3_HZ, F4_HZ, Q4 = 12.5, 12.5, 0.63
F5_HZ, Q5, F6_HZ, Q6 = 2.37, 0.91, 3.35, 0.91

#: Above this fraction of the sample rate a corner is not pre-warped but matched.
_PREWARP_LIMIT = 0.25


@dataclass(frozen=True, slots=True)
class AnalogSection:
    """One analog second-order section b(s)/a(s), coefficients in descending powers of s.

    Attributes
    ----------
    name
        What the section is in ISO 2631-1 Annex A.
    b, a
        Numerator and denominator coefficients (s², s, 1); ``a[0] == 1``.
    corner_hz
        Characteristic frequency: the pre-warping or matching frequency.
    matched
        True when the section is always discretised magnitude-matched.
    """

    name: str
    b: tuple[float, float, float]
    a: tuple[float, float, float]
    corner_hz: float
    matched: bool


def _w(f_hz: float) -> float:
    return 2.0 * math.pi * f_hz


def wk_analog_sections() -> tuple[AnalogSection, ...]:
    """The four analog sections of Wk (ISO 2631-1:1997, Annex A).

    Returns
    -------
    tuple of AnalogSection
        High-pass, low-pass, a-v transition and upward step, in that order.
    """
    w1, w2, w3, w4, w5, w6 = (_w(f) for f in (F1_HZ, F2_HZ, F3_HZ, F4_HZ, F5_HZ, F6_HZ))
    return (
        AnalogSection("high-pass", (1.0, 0.0, 0.0), (1.0, w1 / Q1, w1**2), F1_HZ, False),
        AnalogSection("low-pass", (0.0, 0.0, w2**2), (1.0, w2 / Q1, w2**2), F2_HZ, False),
        # (1 + s/ω3)/(1 + s/(Q4ω4) + s²/ω4²) multiplied through by ω4².
        AnalogSection(
            "a-v transition", (0.0, w4**2 / w3, w4**2), (1.0, w4 / Q4, w4**2), F4_HZ, True
        ),
        AnalogSection(
            "upward step",
            (1.0, w5 / Q5, w5**2),
            (1.0, w6 / Q6, w6**2),
            math.sqrt(F5_HZ * F6_HZ),
            False,
        ),
    )


def _analog_response(section: AnalogSection, f_hz: NDArray[np.float64]) -> NDArray[np.complex128]:
    s = 1j * 2.0 * np.pi * f_hz
    return np.asarray(np.polyval(section.b, s) / np.polyval(section.a, s))


def wk_response(f_hz: ArrayLike) -> NDArray[np.complex128]:
    """Complex analog frequency response of Wk.

    Parameters
    ----------
    f_hz
        Frequencies in Hz.

    Returns
    -------
    numpy.ndarray
        Wk(j2πf), dimensionless, same shape as ``f_hz``.
    """
    f = np.asarray(f_hz, dtype=float)
    h = np.ones(f.shape, dtype=complex)
    for section in wk_analog_sections():
        h = h * _analog_response(section, f)
    return h


def wk_magnitude(f_hz: ArrayLike) -> NDArray[np.float64]:
    """Magnitude of the analog Wk weighting (ISO 2631-1:1997, Annex A; Table 3).

    Parameters
    ----------
    f_hz
        Frequencies in Hz.

    Returns
    -------
    numpy.ndarray
        |Wk(j2πf)|, dimensionless (Table 3 lists it ×1000).
    """
    return np.abs(wk_response(f_hz))


def _bilinear_poly(c: tuple[float, float, float], k: float) -> NDArray[np.float64]:
    # c2 s² + c1 s + c0 with s = k (1 - z⁻¹)/(1 + z⁻¹), times (1 + z⁻¹)², in powers of z⁻¹.
    c2k, c1k, c0 = c[0] * k * k, c[1] * k, c[2]
    return np.array([c2k + c1k + c0, 2.0 * (c0 - c2k), c2k - c1k + c0])


def _bilinear_prewarped(
    section: AnalogSection, fs_hz: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    # s = k (z - 1)/(z + 1) with k chosen so the corner maps onto itself; written out
    # rather than taken from scipy.signal.bilinear, whose import costs every metrics
    # command more than half a second.
    wc = _w(section.corner_hz)
    k = wc / math.tan(wc / (2.0 * fs_hz))
    az = _bilinear_poly(section.a, k)
    return _bilinear_poly(section.b, k) / az[0], az / az[0]


def _magnitude_matched(
    section: AnalogSection, fs_hz: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    t = 1.0 / fs_hz
    poles = np.roots(section.a)
    az = np.real(np.poly(np.exp(poles * t)))
    a1, a2 = float(az[1]), float(az[2])
    # For P(z) = p0 + p1 z⁻¹ + p2 z⁻², |P(e^{jω})|² = P0 φ0 + P1 φ1 + P2 φ2 with
    # φ1 = sin²(ω/2), φ0 = 1 - φ1, φ2 = 4 φ0 φ1, P0 = (p0+p1+p2)², P1 = (p0-p1+p2)²,
    # P2 = -4 p0 p2: linear in (P0, P1, P2), so three magnitude conditions fix them.
    a_sq = np.array([(1.0 + a1 + a2) ** 2, (1.0 - a1 + a2) ** 2, -4.0 * a2])

    def phis(f_hz: float) -> NDArray[np.float64]:
        p1 = math.sin(math.pi * f_hz / fs_hz) ** 2
        p0 = 1.0 - p1
        return np.array([p0, p1, 4.0 * p0 * p1])

    def analog_sq(f_hz: float) -> float:
        return float(np.abs(_analog_response(section, np.array([f_hz])))[0] ** 2)

    fm = min(section.corner_hz, 0.45 * fs_hz)
    b0_sq = analog_sq(0.0) * a_sq[0]
    b1_sq = analog_sq(fs_hz / 2.0) * a_sq[1]
    ph = phis(fm)
    b2_sq = (analog_sq(fm) * float(ph @ a_sq) - b0_sq * ph[0] - b1_sq * ph[1]) / ph[2]
    sum_w = math.sqrt(b0_sq)
    sum_v = math.sqrt(b1_sq)
    beta1 = 0.5 * (sum_w - sum_v)
    half = 0.5 * (sum_w + sum_v)
    # β0 and β2 are the roots of x² - half·x - B2/4; a negative discriminant means no real
    # numerator meets all three conditions, and the nearest (double-root) one is taken.
    root = math.sqrt(max(half * half + b2_sq, 0.0))
    beta0 = 0.5 * (half + root)
    beta2 = 0.5 * (half - root)
    return np.array([beta0, beta1, beta2]), np.asarray(az, dtype=float)


@lru_cache(maxsize=16)
def _wk_sos_cached(fs_hz: float) -> tuple[tuple[float, ...], ...]:
    rows = []
    for section in wk_analog_sections():
        if section.matched or section.corner_hz >= _PREWARP_LIMIT * fs_hz:
            bz, az = _magnitude_matched(section, fs_hz)
        else:
            bz, az = _bilinear_prewarped(section, fs_hz)
        rows.append(tuple(np.concatenate([bz / az[0], az / az[0]]).tolist()))
    return tuple(rows)


def wk_sos(fs_hz: float) -> NDArray[np.float64]:
    """Digital Wk weighting filter as second-order sections (``scipy.signal.sosfilt`` layout).

    Implements ISO 2631-1:1997, Annex A (Wk) per section; see the module docstring for
    the discretisation and its measured accuracy.

    Parameters
    ----------
    fs_hz
        Sample rate in Hz (> 0).

    Returns
    -------
    numpy.ndarray
        Shape (4, 6): rows ``[b0, b1, b2, 1, a1, a2]`` for high-pass, low-pass,
        a-v transition and upward step.
    """
    if not (math.isfinite(fs_hz) and fs_hz > 0.0):
        raise ValueError(f"sample rate must be a positive number, got {fs_hz!r}")
    return np.array(_wk_sos_cached(float(fs_hz)))


def apply_wk(acc: ArrayLike, fs_hz: float) -> NDArray[np.float64]:
    """Frequency-weight an acceleration with Wk (ISO 2631-1:1997, 6.4 and Annex A).

    The filter is causal (:func:`seatctl.metrics.sos.sosfilt` from rest), as the
    standard's weighting is: the start-up transient belongs to the first seconds, which
    the evaluation window skips.

    Parameters
    ----------
    acc
        Acceleration in m/s², sampled uniformly at ``fs_hz``.
    fs_hz
        Sample rate in Hz.

    Returns
    -------
    numpy.ndarray
        Weighted acceleration a_w in m/s², same length.
    """
    x = np.asarray(acc, dtype=float)
    return sosfilt(wk_sos(fs_hz), x)
