"""Second-order-section filtering from rest, without ``scipy.signal``.

``scipy.signal`` costs a metrics command 0.6-0.7 s at import (scipy 1.17 parses the
docstrings of its array-API wrappers), for one recursion of a dozen lines. This is that
recursion: the direct form II transposed of ``scipy.signal.sosfilt``, compiled by numba
on first use and cached on disk. numba itself is imported on first use too, so importing
:mod:`seatctl.metrics` stays cheap for the commands that only need its names.

A blocked, pure-numpy evaluation (block convolutions plus a scan of the block-end states)
was tried first and rejected: for the 0.4 Hz Wk high-pass at 1-10 kHz, whose poles sit
within 0.2 % of z = 1, splitting the record into blocks loses six to nine digits.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike, NDArray

_Kernel = Callable[[NDArray[np.float64], NDArray[np.float64]], None]


def filter_in_place(sos: NDArray[np.float64], y: NDArray[np.float64]) -> None:
    """Filter ``y`` from rest through second-order sections, overwriting it.

    The one recursion of the package, as plain Python so that it can be compiled where it
    is called: :func:`sosfilt` compiles it on first use, and the clairvoyant bound's
    kernels (:mod:`seatctl.studies.plan_adjoint`) compile it with their own.

    Parameters
    ----------
    sos
        Sections, shape (n_sections, 6), rows ``[b0, b1, b2, 1, a1, a2]``.
    y
        Input samples, replaced by the output.
    """
    # Same recursion and operation order as scipy.signal.sosfilt (direct form II
    # transposed), so the two agree to rounding.
    n = y.shape[0]
    for s in range(sos.shape[0]):
        b0, b1, b2 = sos[s, 0], sos[s, 1], sos[s, 2]
        a1, a2 = sos[s, 4], sos[s, 5]
        z1 = 0.0
        z2 = 0.0
        for i in range(n):
            xi = y[i]
            yi = b0 * xi + z1
            z1 = b1 * xi - a1 * yi + z2
            z2 = b2 * xi - a2 * yi
            y[i] = yi


@lru_cache(maxsize=1)
def _kernel() -> _Kernel:
    # Imported here: numba costs about 0.15 s at import, which a command that only
    # reads metric names should not pay.
    import numba

    kernel: _Kernel = numba.njit(cache=True, nogil=True)(filter_in_place)
    return kernel


def sosfilt(sos: ArrayLike, x: ArrayLike) -> NDArray[np.float64]:
    """Filter ``x`` from rest through a cascade of second-order sections.

    The same result as ``scipy.signal.sosfilt(sos, x)`` for a one-dimensional ``x`` and
    no initial state (tests check agreement to 1e-12).

    Parameters
    ----------
    sos
        Sections, shape (n_sections, 6), rows ``[b0, b1, b2, a0, a1, a2]`` with
        ``a0 == 1``.
    x
        Input samples, one-dimensional.

    Returns
    -------
    numpy.ndarray
        Filtered samples, float64, same length as ``x``.

    Raises
    ------
    ValueError
        If ``sos`` is not (n, 6) with ``a0 == 1`` or ``x`` is not one-dimensional.
    """
    sections = np.ascontiguousarray(sos, dtype=np.float64)
    if sections.ndim != 2 or sections.shape[1] != 6:
        raise ValueError(f"sos must have shape (n_sections, 6), got {sections.shape}")
    if not np.all(sections[:, 3] == 1.0):
        raise ValueError("sos rows must be normalised so that a0 == 1")
    y = np.array(x, dtype=np.float64, copy=True)
    if y.ndim != 1:
        raise ValueError(f"x must be one-dimensional, got shape {y.shape}")
    if y.size:
        _kernel()(sections, y)
    return y
