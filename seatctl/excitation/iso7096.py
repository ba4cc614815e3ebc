"""ISO 7096 input spectral classes EM1-EM9: seeded Gaussian random base motion (docs/design.md 6).

Each class defines the base-acceleration PSD ``c * |H_hp(f) H_lp(f)|^2`` from Butterworth
magnitude responses and an unweighted r.m.s. target measured over 0.89 Hz to the class's
upper band edge. The synthesis:

1. complex Gaussian coefficients (Rayleigh amplitude, uniform phase) shaped by
   ``sqrt(PSD)`` on the FFT grid of a periodic record at least as long as the signal,
   seeded by ``numpy.random.default_rng`` — the samples are a stationary Gaussian
   process with that PSD. The record's length is the next fast FFT length
   (:func:`fast_fft_len`) and the signal its first N + 1 samples: any window of a
   stationary process has the same statistics, and an FFT on a length with a large
   prime factor (310 s at 1 kHz is 41 x 7561 samples) is 20 times slower;
2. displacement and velocity by frequency-domain integration, bins below 0.5 Hz removed
   so the displacement does not drift (:func:`kinematics_from_spectrum`);
3. a cosine taper of ``taper_s`` at each end, applied to the displacement with exact
   product-rule derivatives, so the base starts and ends at rest
   (:func:`apply_end_taper`);
4. one scale factor on all three so the final acceleration's r.m.s. over the class band
   equals the target exactly.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np
from numpy.typing import ArrayLike

from seatctl.errors import ConfigError
from seatctl.excitation.signal import (
    DRIFT_CUTOFF_HZ,
    BaseMotion,
    FloatArray,
    apply_end_taper,
    fast_fft_len,
    kinematics_from_spectrum,
    sample_count,
)

#: Lower edge of every class's r.m.s. band [Hz].
BAND_LOW_HZ = 0.89


@dataclass(frozen=True, slots=True)
class SpectralClass:
    """One ISO 7096 input spectral class (docs/design.md 6 table, HVLab definitions).

    Attributes
    ----------
    name
        ``EM1`` .. ``EM9``.
    hp_order, hp_hz
        Butterworth high-pass order and corner [Hz].
    lp_order, lp_hz
        Butterworth low-pass order and corner [Hz].
    c
        PSD level [(m/s^2)^2/Hz].
    rms_m_s2
        Unweighted acceleration r.m.s. target over the band [m/s^2].
    band_high_hz
        Upper edge of the r.m.s. band [Hz]; the lower edge is 0.89 Hz.
    """

    name: str
    hp_order: int
    hp_hz: float
    lp_order: int
    lp_hz: float
    c: float
    rms_m_s2: float
    band_high_hz: float

    @property
    def band_hz(self) -> tuple[float, float]:
        """The r.m.s. band (0.89 Hz, upper edge) [Hz]."""
        return (BAND_LOW_HZ, self.band_high_hz)


def _cls(
    name: str, hp: tuple[int, float], lp: tuple[int, float], c: float, rms: float, top: float
) -> SpectralClass:
    return SpectralClass(name, hp[0], hp[1], lp[0], lp[1], c, rms, top)


#: The table of docs/design.md 6, keyed by lower-case name.
SPECTRAL_CLASSES: Mapping[str, SpectralClass] = MappingProxyType(
    {
        s.name.lower(): s
        for s in (
            _cls("EM1", (4, 1.5), (4, 2.5), 2.82, 1.71, 11.22),
            _cls("EM2", (4, 1.5), (4, 3.0), 2.72, 2.05, 11.22),
            _cls("EM3", (4, 1.5), (4, 3.0), 1.93, 1.73, 11.22),
            _cls("EM4", (4, 1.5), (4, 3.0), 0.60, 0.96, 11.22),
            _cls("EM5", (4, 1.5), (1, 3.5), 1.11, 1.94, 17.78),
            _cls("EM6", (2, 6.5), (2, 9.0), 0.79, 1.65, 17.78),
            _cls("EM7", (8, 3.0), (8, 3.5), 9.25, 2.36, 11.22),
            _cls("EM8", (4, 3.0), (2, 3.0), 1.45, 1.05, 17.78),
            _cls("EM9", (4, 3.5), (2, 4.0), 2.10, 1.63, 17.78),
        )
    }
)


def shape(spectral_class: SpectralClass, f_hz: ArrayLike) -> FloatArray:
    """Squared Butterworth magnitude ``|H_hp(f) H_lp(f)|^2`` of a class (dimensionless).

    ``|H_hp|^2 = r^2n / (1 + r^2n)`` with ``r = f / f_hp``; ``|H_lp|^2 = 1 / (1 + (f/f_lp)^2n)``.
    """
    f = np.abs(np.asarray(f_hz, dtype=np.float64))
    hp = (f / spectral_class.hp_hz) ** (2 * spectral_class.hp_order)
    lp = (f / spectral_class.lp_hz) ** (2 * spectral_class.lp_order)
    return hp / (1.0 + hp) / (1.0 + lp)


def target_psd(spectral_class: SpectralClass, f_hz: ArrayLike) -> FloatArray:
    """The class's nominal base-acceleration PSD ``c |H_hp H_lp|^2`` [(m/s^2)^2/Hz]."""
    return spectral_class.c * shape(spectral_class, f_hz)


def band_rms(acc: FloatArray, period_s: float, low_hz: float, high_hz: float) -> float:
    """R.m.s. of ``acc`` restricted to ``low_hz <= f <= high_hz`` (Parseval on its FFT).

    The FFT is taken on ``acc`` zero-padded to the next fast length
    (:func:`fast_fft_len`): a finer grid over the same spectrum, whose squared magnitudes
    still sum to the record's energy, so the band's share is the same up to the
    leakage at its edges.

    Parameters
    ----------
    acc
        Acceleration [m/s^2] at ``period_s``.
    period_s
        Sample period [s].
    low_hz, high_hz
        Band edges [Hz], inclusive.

    Returns
    -------
    float
        [m/s^2]; equals the plain r.m.s. when the band covers 0 to Nyquist.
    """
    n = acc.size
    n_fft = fast_fft_len(n)
    spectrum = np.fft.rfft(acc, n=n_fft)
    freqs = np.fft.rfftfreq(n_fft, d=period_s)
    # One-sided power: bins with a mirror image count twice (not DC, not an even Nyquist).
    weight = np.full(freqs.size, 2.0)
    weight[0] = 1.0
    if n_fft % 2 == 0:
        weight[-1] = 1.0
    inside = (freqs >= low_hz) & (freqs <= high_hz)
    # Parseval on the padded grid: sum |X_k|^2 = n_fft * sum x^2; the mean is over n.
    power = np.sum(weight[inside] * np.abs(spectrum[inside]) ** 2) / (n_fft * n)
    return float(np.sqrt(power))


def iso7096(
    spectral_class: SpectralClass | str,
    duration_s: float,
    period_s: float,
    seed: int,
    taper_s: float = 0.5,
    highpass_hz: float = DRIFT_CUTOFF_HZ,
) -> BaseMotion:
    """Random base motion of an ISO 7096 input spectral class (docs/design.md 6).

    Parameters
    ----------
    spectral_class
        A :class:`SpectralClass` or its name (``em3``, case-insensitive).
    duration_s
        Duration D [s]; N = round(D / T) steps, N + 1 samples.
    period_s
        Sample period T [s].
    seed
        Seed of ``numpy.random.default_rng``; the same seed gives the same signal.
    taper_s
        Cosine fade at each end [s] (:func:`apply_end_taper`).
    highpass_hz
        Content below this is removed from all three signals so displacement does not
        drift [Hz].

    Returns
    -------
    BaseMotion
        Named after the class (``em3``), acceleration r.m.s. over the class band equal to
        ``rms_m_s2``.
    """
    if isinstance(spectral_class, str):
        cls = SPECTRAL_CLASSES.get(spectral_class.lower())
        if cls is None:
            raise ConfigError(
                "excitation.name", f"unknown spectral class '{spectral_class}'", SPECTRAL_CLASSES
            )
    else:
        cls = spectral_class
    n = sample_count(duration_s, period_s) + 1
    n_fft = fast_fft_len(n)
    freqs = np.fft.rfftfreq(n_fft, d=period_s)
    rng = np.random.default_rng(seed)
    draws = rng.standard_normal((2, freqs.size))
    # Overall level is irrelevant here: step 4 rescales to the target r.m.s.
    spectrum = np.sqrt(shape(cls, freqs)) * (draws[0] + 1j * draws[1])
    z, zd, zdd = kinematics_from_spectrum(spectrum, n_fft, period_s, highpass_hz)
    z, zd, zdd = apply_end_taper(z[:n], zd[:n], zdd[:n], taper_s, period_s)
    measured = band_rms(zdd, period_s, *cls.band_hz)
    if measured <= 0.0:
        raise ConfigError(
            "excitation.duration_s",
            f"{duration_s:g} s is too short for {cls.name} to hold any content in its band "
            f"({cls.band_hz[0]:g}-{cls.band_hz[1]:g} Hz)",
            "a longer excitation (seconds, not milliseconds)",
        )
    gain = cls.rms_m_s2 / measured
    t = np.arange(n, dtype=np.float64) * period_s
    return BaseMotion(
        t=t, z=gain * z, zd=gain * zd, zdd=gain * zdd, name=cls.name.lower(), period_s=period_s
    )
