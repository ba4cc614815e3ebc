"""The base-motion value every excitation returns, and its kinematic helpers (docs/design.md 6).

A :class:`BaseMotion` is the lower-plate trajectory on the control grid ``t = k*T``,
``k = 0..N`` with ``N = round(D/T)``: displacement, velocity and acceleration that are
consistent with each other, so the simulator can use whichever it needs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from seatctl.errors import UsageError

FloatArray = NDArray[np.float64]

#: Content below this frequency is removed before integrating acceleration, so the
#: displacement does not drift (docs/design.md 6: "content below ~0.5 Hz removed").
DRIFT_CUTOFF_HZ = 0.5


@dataclass(frozen=True, slots=True)
class BaseMotion:
    """Base (lower plate) motion sampled at the control period (docs/design.md 6).

    Attributes
    ----------
    t
        Sample times [s], ``k * period_s``.
    z, zd, zdd
        Base displacement [m], velocity [m/s] and acceleration [m/s^2], up positive.
    name
        What produced it (``em3``, ``harmonic``, ``file:drive.csv`` ...).
    period_s
        Sample period [s].

    The arrays are read-only float64 copies, so a motion can be shared without surprises.
    """

    t: FloatArray
    z: FloatArray
    zd: FloatArray
    zdd: FloatArray
    name: str
    period_s: float

    def __post_init__(self) -> None:
        n = None
        for attr in ("t", "z", "zd", "zdd"):
            arr = np.array(getattr(self, attr), dtype=np.float64, copy=True)
            if arr.ndim != 1:
                raise ValueError(f"BaseMotion.{attr} must be one-dimensional")
            if n is None:
                n = arr.size
            elif arr.size != n:
                raise ValueError(
                    f"BaseMotion.{attr} has {arr.size} samples, t has {n}; lengths must match"
                )
            arr.flags.writeable = False
            object.__setattr__(self, attr, arr)
        if not self.period_s > 0.0:
            raise ValueError(f"BaseMotion.period_s must be positive, got {self.period_s}")

    @property
    def n_samples(self) -> int:
        """Number of samples (N + 1)."""
        return int(self.t.size)

    @property
    def duration_s(self) -> float:
        """Duration [s] from the first to the last sample, ``N * period_s``."""
        return (self.t.size - 1) * self.period_s


@dataclass(frozen=True, slots=True)
class MotionSummary:
    """Headline figures of a base motion, for the command line and reports."""

    name: str
    samples: int
    period_s: float
    duration_s: float
    z_rms_m: float
    z_peak_m: float
    zd_rms_m_s: float
    acc_rms_m_s2: float
    acc_peak_m_s2: float


def summarise(motion: BaseMotion) -> MotionSummary:
    """R.m.s. and peak (largest absolute value) of displacement and acceleration.

    Parameters
    ----------
    motion
        Any base motion.

    Returns
    -------
    MotionSummary
        Over the whole signal, in SI units; nothing is skipped.
    """
    return MotionSummary(
        name=motion.name,
        samples=motion.n_samples,
        period_s=motion.period_s,
        duration_s=motion.duration_s,
        z_rms_m=_rms(motion.z),
        z_peak_m=float(np.max(np.abs(motion.z))),
        zd_rms_m_s=_rms(motion.zd),
        acc_rms_m_s2=_rms(motion.zdd),
        acc_peak_m_s2=float(np.max(np.abs(motion.zdd))),
    )


def _rms(x: FloatArray) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def sample_count(duration_s: float, period_s: float) -> int:
    """Number of steps N = round(D / T) of a signal of duration D; it has N + 1 samples.

    Raises
    ------
    UsageError
        If the duration is shorter than one period or either value is not finite.
    """
    if not (np.isfinite(duration_s) and np.isfinite(period_s)) or period_s <= 0.0:
        raise UsageError(f"duration {duration_s} s / period {period_s} s must be finite, > 0")
    steps = round(duration_s / period_s)
    if steps < 1:
        raise UsageError(
            f"duration {duration_s} s is shorter than one control period ({period_s} s)"
        )
    return int(steps)


def sample_times(duration_s: float, period_s: float) -> FloatArray:
    """Sample times ``k * T`` for ``k = 0..N``, ``N = round(D / T)`` [s]."""
    # k*T rather than cumulative sums: no rounding drift over a long signal.
    return np.arange(sample_count(duration_s, period_s) + 1, dtype=np.float64) * period_s


def fast_fft_len(n: int) -> int:
    """Smallest length ``>= n`` whose real FFT is fast: ``2^a 3^b 5^c``.

    The same numbers as ``scipy.fft.next_fast_len(n, real=True)``, without importing
    ``scipy.fft`` (0.12-0.18 s here). numpy's FFT on a length with a large prime factor
    falls back to a slower algorithm: 310001 = 41 x 7561 samples take 57 ms against
    3 ms for 311040.

    Parameters
    ----------
    n
        Minimum length, >= 1.

    Returns
    -------
    int
        The fast length.
    """
    if n < 1:
        raise ValueError(f"FFT length must be at least 1, got {n}")
    best = 1 << (n - 1).bit_length()
    p5 = 1
    while p5 < best:
        p35 = p5
        while p35 < best:
            q = p35
            while q < n:
                q *= 2
            best = min(best, q)
            p35 *= 3
        p5 *= 5
    return best


def kinematics_from_spectrum(
    acc_spectrum: NDArray[np.complex128],
    n_samples: int,
    period_s: float,
    highpass_hz: float = DRIFT_CUTOFF_HZ,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Displacement, velocity and acceleration from the one-sided spectrum of acceleration.

    Integration in the frequency domain: Z = A / (j w)^2, Zd = A / (j w). Bins below
    ``highpass_hz`` (and DC) are removed from all three, so they stay exact derivatives
    of each other and the displacement has no drift.

    Parameters
    ----------
    acc_spectrum
        ``numpy.fft.rfft`` of the acceleration [m/s^2 per bin], length ``n // 2 + 1``.
    n_samples
        Length of the time signal the spectrum belongs to.
    period_s
        Sample period [s].
    highpass_hz
        Bins strictly below this frequency are zeroed [Hz].

    Returns
    -------
    z, zd, zdd
        [m], [m/s], [m/s^2], each of length ``n_samples``; periodic over the record.
    """
    freqs = np.fft.rfftfreq(n_samples, d=period_s)
    keep = (freqs >= highpass_hz) & (freqs > 0.0)
    jw = 2j * np.pi * freqs
    acc = np.where(keep, acc_spectrum, 0.0)
    if n_samples % 2 == 0:
        # The Nyquist bin of a real signal has no phase; integrating it would make an
        # imaginary part irfft silently discards, so the derivatives would disagree.
        acc[-1] = 0.0
    safe_jw = np.where(keep, jw, 1.0)
    vel = np.where(keep, acc / safe_jw, 0.0)
    disp = np.where(keep, vel / safe_jw, 0.0)
    z = np.fft.irfft(disp, n=n_samples)
    zd = np.fft.irfft(vel, n=n_samples)
    zdd = np.fft.irfft(acc, n=n_samples)
    return z, zd, zdd


def from_acceleration(
    acc: ArrayLike,
    period_s: float,
    name: str,
    highpass_hz: float = DRIFT_CUTOFF_HZ,
) -> BaseMotion:
    """Build a base motion from acceleration alone, with DC and drift removed.

    A measured record is not periodic, so dividing its FFT by ``(j w)^2`` directly would
    join its end to its start and, with the mean removed, bend the displacement into a
    parabola. Instead:

    1. integrate twice in time (trapezoid), from rest;
    2. remove the least-squares quadratic from the displacement — an acceleration bias
       and the unknown initial position and velocity are exactly such a quadratic;
    3. remove content below ``highpass_hz`` in the frequency domain, on the displacement
       mirrored about its last sample so the periodic extension has no jump to leak;
    4. velocity and acceleration by differencing that displacement
       (:func:`from_displacement`), so the three are consistent.

    Any drift removal also takes the record's projection on a quadratic and on slow
    content out of the true motion: for a 2 Hz, 8 mm sine over 10 s the displacement
    error is about 0.3 mm mid-record and 1.5 mm at the ends (smaller for longer records).

    Parameters
    ----------
    acc
        Base acceleration [m/s^2] at ``period_s``.
    period_s
        Sample period [s].
    name
        Name of the motion.
    highpass_hz
        Cut-off of the drift removal [Hz].

    Returns
    -------
    BaseMotion
        With ``t = k * period_s``.
    """
    a = np.asarray(acc, dtype=np.float64)
    n = a.size
    if n < 3:
        raise UsageError(f"{name}: need at least 3 samples to integrate, got {n}")
    t = np.arange(n, dtype=np.float64) * period_s
    # Imported here: scipy.integrate costs the daemon most of a second at start-up.
    from scipy.integrate import cumulative_trapezoid

    vel = cumulative_trapezoid(a, dx=period_s, initial=0.0)
    disp = cumulative_trapezoid(vel, dx=period_s, initial=0.0)
    # Fit on t / t_end: a well-conditioned basis whatever the record length.
    scaled = t / t[-1]
    disp = disp - np.polyval(np.polyfit(scaled, disp, 2), scaled)
    mirrored = np.concatenate((disp, disp[-2:0:-1]))
    spectrum = np.fft.rfft(mirrored)
    spectrum[np.fft.rfftfreq(mirrored.size, d=period_s) < highpass_hz] = 0.0
    disp = np.fft.irfft(spectrum, n=mirrored.size)[:n]
    return from_displacement(disp, period_s, name)


def from_displacement(
    z: ArrayLike,
    period_s: float,
    name: str,
    zd: ArrayLike | None = None,
) -> BaseMotion:
    """Build a base motion from displacement (and optionally velocity) by differencing.

    Velocity is the second-order central difference of displacement (one-sided
    second-order at the ends); acceleration is the central difference of that velocity,
    or of ``zd`` when it is given. Finite differences, not FFT differentiation, because a
    recorded displacement is not periodic and spectral derivatives would ring at its ends.

    Parameters
    ----------
    z
        Base displacement [m] at ``period_s``.
    period_s
        Sample period [s].
    name
        Name of the motion.
    zd
        Measured base velocity [m/s], used as is when given.

    Returns
    -------
    BaseMotion
        With ``t = k * period_s``.
    """
    disp = np.asarray(z, dtype=np.float64)
    if disp.size < 3:
        raise UsageError(f"{name}: need at least 3 samples to differentiate, got {disp.size}")
    vel = (
        np.gradient(disp, period_s, edge_order=2)
        if zd is None
        else np.asarray(zd, dtype=np.float64)
    )
    acc = np.gradient(vel, period_s, edge_order=2)
    t = np.arange(disp.size, dtype=np.float64) * period_s
    return BaseMotion(t=t, z=disp, zd=vel, zdd=acc, name=name, period_s=period_s)


def apply_end_taper(
    z: FloatArray, zd: FloatArray, zdd: FloatArray, taper_s: float, period_s: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Fade displacement in and out over ``taper_s`` at each end, keeping derivatives exact.

    The window is the cosine taper ``w(u) = u - sin(2 pi u) / (2 pi)``, ``u = t / taper_s``,
    mirrored at the end. Its slope ``w' = (1 - cos(2 pi u)) / taper_s`` is a raised cosine,
    so w, w' and w'' are all continuous: unlike a raised-cosine window on displacement it
    puts no step into the acceleration where the taper ends, and the base starts and ends
    with z = zd = zdd = 0. The product rule gives the derivatives
    (``zd' = w' z + w zd``, ``zdd' = w'' z + 2 w' zd + w zdd``), so the three stay
    consistent.

    Parameters
    ----------
    z, zd, zdd
        Displacement [m], velocity [m/s], acceleration [m/s^2].
    taper_s
        Taper length at each end [s]; 0 leaves the signal as is. Limited to half the
        record.
    period_s
        Sample period [s].

    Returns
    -------
    z, zd, zdd
        Tapered copies.
    """
    n = z.size
    t = np.arange(n, dtype=np.float64) * period_s
    total = (n - 1) * period_s
    taper = min(taper_s, total / 2.0)
    if taper <= 0.0:
        return z.copy(), zd.copy(), zdd.copy()
    w = np.ones(n)
    dw = np.zeros(n)
    ddw = np.zeros(n)
    two_pi = 2.0 * np.pi
    for tau, sign in ((t, 1.0), (total - t, -1.0)):
        inside = tau < taper
        u = tau[inside] / taper
        w[inside] = u - np.sin(two_pi * u) / two_pi
        # d/dt of the mirrored end carries the chain-rule sign of tau = total - t.
        dw[inside] = sign * (1.0 - np.cos(two_pi * u)) / taper
        ddw[inside] = two_pi * np.sin(two_pi * u) / taper**2
    return (
        w * z,
        dw * z + w * zd,
        ddw * z + 2.0 * dw * zd + w * zdd,
    )
