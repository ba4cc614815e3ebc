"""The one place that decides how hot kernels are compiled.

Kernels are compiled with numba and cached on disk, so a restarted daemon loads machine
code instead of compiling, and are called both by the 1 kHz daemon, one tick at a time,
and by the simulator's whole-run loop. Set ``NUMBA_DISABLE_JIT=1`` to run them as plain
Python. :func:`bound_entry` hands the daemon's loop a kernel's compiled entry for the
bundles it passes every tick, without the dispatcher's per-call type resolution.

numba keys each cached function on its own file only, so a kernel that inlines a kernel
from another file would keep the old machine code after that other file changed. The
cache therefore lives in a folder named after a hash of every kernel source file: any
change to any of them starts a fresh cache. The folder is ``$SEATCTL_CACHE_DIR``, else
systemd's ``$CACHE_DIRECTORY``, else ``$XDG_CACHE_HOME/seatctl`` (``~/.cache/seatctl``).
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar, cast

import numba

F = TypeVar("F", bound=Callable[..., Any])

_PACKAGE = Path(__file__).resolve().parent
#: Files whose kernels inline each other; all of them key the cache.
_KERNEL_SOURCES = (
    "jit.py",
    "layout.py",
    "model/spring.py",
    "model/damper.py",
    "model/plant.py",
    "model/sensors.py",
    "control/estimator.py",
    "control/reference.py",
    "control/params.py",
    "control/mass_estimate.py",
    "control/passive_gate.py",
    "control/skyhook.py",
    "control/backstepping.py",
    "control/base_predictor.py",
    "control/plan_search.py",
    "control/mpc.py",
    "control/controller.py",
    "watchdog.py",
    "tick.py",
    "simulation.py",
    # The metrics' SOS recursion, which the clairvoyant bound's kernels compile and call.
    "../metrics/sos.py",
)


def _sources_digest() -> str:
    digest = hashlib.sha256(numba.__version__.encode())
    for name in _KERNEL_SOURCES:
        path = _PACKAGE / name
        digest.update(name.encode())
        try:
            digest.update(path.read_bytes())
        except OSError:
            digest.update(b"missing")
    return digest.hexdigest()[:16]


def cache_dir() -> Path:
    """Folder holding the compiled kernels of this exact source."""
    root = os.environ.get("SEATCTL_CACHE_DIR") or os.environ.get("CACHE_DIRECTORY")
    if not root:
        xdg = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
        root = str(Path(xdg) / "seatctl")
    return Path(root.split(":")[0]) / f"numba-{_sources_digest()}"


def _configure_cache() -> None:
    target = cache_dir()
    try:
        target.mkdir(parents=True, exist_ok=True)
    except OSError:
        return  # numba falls back to __pycache__ beside the sources
    numba.config.CACHE_DIR = str(target)  # type: ignore[attr-defined]


_configure_cache()


def kernel(func: F) -> F:
    """Compile ``func`` as a cached, GIL-free numba kernel (no fastmath: results must be
    bit-identical between the per-tick and the whole-run callers)."""
    return cast(F, numba.njit(cache=True, nogil=True)(func))


def bound_entry(func: F, *args: Any) -> F:
    """The compiled entry of kernel ``func`` for the types of ``args``, resolved once.

    A call through numba's dispatcher works out the numba type of every argument first;
    for a bundle (a NamedTuple of arrays and records) that is done in Python, field by
    field, and on the daemon's tick costs several times what the tick computes. The
    loop calls its tick with the same bundles every time, so it resolves the machine code
    once, here, loading it from the cache (or compiling it) without running it, and then
    calls it directly.

    Parameters
    ----------
    func
        A :func:`kernel`.
    *args
        Example arguments; every later call must pass arguments of exactly these types
        (the compiled entry converts them without checking the types again).

    Returns
    -------
    callable
        The compiled entry, or ``func`` itself when numba is disabled.
    """
    compile_for = getattr(func, "compile", None)
    if compile_for is None:  # NUMBA_DISABLE_JIT: plain Python
        return func
    signature = tuple(numba.typeof(arg) for arg in args)
    return cast(F, compile_for(signature))


def inlined_kernel(func: F) -> F:
    """As :func:`kernel`, but inlined into every kernel that calls it (numba IR level).

    For a small helper that takes several bundles: left as a call, it receives every field
    of every bundle as an argument, which on the per-tick path costs more than its body.
    """
    return cast(F, numba.njit(cache=True, nogil=True, inline="always")(func))
