"""The discrete-time Fourier transform of a record at a few chosen frequencies.

A zero-padded FFT evaluates the transform on a grid fine enough to read a peak between
bins, at the cost of the whole padded spectrum (2^21 points for a 310 s record at
1 kHz). Near one peak only a handful of values are needed; this evaluates exactly those,
X(f) = sum_m x[m] exp(-2 pi i f m / fs), in one pass over the record, compiled by numba
on first use and cached on disk (numba itself is imported on first use, as in
:mod:`seatctl.metrics.sos`).
"""

from __future__ import annotations

from collections.abc import Callable
from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike, NDArray

_Kernel = Callable[[NDArray[np.float64], NDArray[np.float64], NDArray[np.complex128]], None]

#: Samples between exact re-evaluations of each phasor. The recurrence z <- z * r gains
#: about one rounding error per step; restarting from cos/sin every 1024 samples keeps
#: the phase error below 1e-13 rad on any record length.
_RESYNC = 1024


def _transform_at(
    x: NDArray[np.float64], cycles: NDArray[np.float64], out: NDArray[np.complex128]
) -> None:
    # All frequencies in one pass over the record, on real and imaginary parts kept
    # apart: the record is read once, and the inner loop is plain multiply-adds.
    n = x.shape[0]
    k = cycles.shape[0]
    step_re = np.cos(-2.0 * np.pi * cycles)
    step_im = np.sin(-2.0 * np.pi * cycles)
    acc_re = np.zeros(k)
    acc_im = np.zeros(k)
    z_re = np.empty(k)
    z_im = np.empty(k)
    m = 0
    while m < n:
        for j in range(k):
            # The phase is reduced to one cycle before cos/sin so it stays exact on long
            # records.
            phase = -2.0 * np.pi * ((cycles[j] * m) % 1.0)
            z_re[j] = np.cos(phase)
            z_im[j] = np.sin(phase)
        stop = min(n, m + _RESYNC)
        for j in range(k):
            zr, zi = z_re[j], z_im[j]
            sr, si = step_re[j], step_im[j]
            ar, ai = 0.0, 0.0
            for i in range(m, stop):
                xi = x[i]
                ar += xi * zr
                ai += xi * zi
                zr, zi = zr * sr - zi * si, zr * si + zi * sr
            acc_re[j] += ar
            acc_im[j] += ai
        m = stop
    for j in range(k):
        out[j] = complex(acc_re[j], acc_im[j])


@lru_cache(maxsize=1)
def _kernel() -> _Kernel:
    # Imported here: numba costs about 0.15 s at import, which a command that only
    # reads metric names should not pay.
    import numba

    kernel: _Kernel = numba.njit(cache=True, nogil=True)(_transform_at)
    return kernel


def dtft(x: ArrayLike, freq_hz: ArrayLike, fs_hz: float) -> NDArray[np.complex128]:
    """The transform ``X(f) = sum_m x[m] exp(-2 pi i f m / fs)`` at each frequency.

    The same numbers as ``np.fft.rfft(x, n=L)[k]`` at ``f = k fs / L`` for any ``L``, but
    at any frequency and without the rest of the spectrum (tests check agreement to
    1e-12 relative to the signal's sum of magnitudes).

    Parameters
    ----------
    x
        Samples, one-dimensional, uniformly spaced at ``fs_hz``; sample 0 is at time 0.
    freq_hz
        Frequencies to evaluate, Hz.
    fs_hz
        Sample rate, Hz.

    Returns
    -------
    numpy.ndarray
        Complex transform values, one per frequency, in the unit of ``x``.

    Raises
    ------
    ValueError
        If ``x`` is not one-dimensional.
    """
    samples = np.ascontiguousarray(x, dtype=np.float64)
    if samples.ndim != 1:
        raise ValueError(f"x must be one-dimensional, got shape {samples.shape}")
    cycles = np.ascontiguousarray(np.atleast_1d(np.asarray(freq_hz, dtype=np.float64)) / fs_hz)
    out = np.zeros(cycles.shape[0], dtype=np.complex128)
    if samples.size and cycles.size:
        _kernel()(samples, cycles, out)
    return out
