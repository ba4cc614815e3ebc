"""The one place that decides how hot kernels are compiled.

Kernels are compiled with numba (cached on disk, so a restarted daemon loads machine code
instead of compiling) and called both by the 1 kHz daemon, one tick at a time, and by the
simulator's whole-run loop. Set ``NUMBA_DISABLE_JIT=1`` to run them as plain Python.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

import numba

F = TypeVar("F", bound=Callable[..., Any])


def kernel(func: F) -> F:
    """Compile ``func`` as a cached, GIL-free numba kernel (no fastmath: results must be
    bit-identical between the per-tick and the whole-run callers)."""
    return numba.njit(cache=True, nogil=True)(func)  # type: ignore[no-any-return]
