"""The passive seat's transmissibility from the project's own model, for the scope.

The scope draws its live estimate beside what the model says the passive seat (damper
at ``controller.passive_current_a``) does: a simulated sweep of the same seated mass on
the virtual clock, through the same H1 estimator (:mod:`seatctl.metrics.transmissibility`).
"""

from __future__ import annotations

import functools
import math

import numpy as np
import numpy.typing as npt

from seatctl.config import load_config
from seatctl.kernels.simulation import simulate_trace
from seatctl.metrics.transmissibility import transmissibility

#: The sweep's band [Hz] (the ``sweep`` excitation spans 0.1-5 Hz).
BAND_HZ = (0.3, 5.0)


@functools.lru_cache(maxsize=4)
def passive_transmissibility(mass_kg: float) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """|T| of the passive seat over :data:`BAND_HZ`: ``(f_hz, gain)``.

    Parameters
    ----------
    mass_kg
        Seated mass [kg] (the daemon's ``plant.mass_kg``).
    """
    config = load_config(
        None,
        [
            "controller.name=passive",
            "excitation.name=sweep",
            f"plant.mass_kg={mass_kg!r}",
            "runtime.clock=virtual",
        ],
    )
    trace = simulate_trace(config)
    fs_hz = 1.0 / trace.period_s
    tr = transmissibility(trace.channel("acc_base"), trace.channel("acc_seat"), fs_hz)
    f = np.asarray(tr.freq_hz)
    band = (f >= BAND_HZ[0]) & (f <= BAND_HZ[1])
    return tuple(f[band].tolist()), tuple(tr.gain[band].tolist())


def on_grid(
    model: tuple[tuple[float, ...], tuple[float, ...]], f_hz: npt.ArrayLike
) -> list[float | None]:
    """The model's gain at the frequencies ``f_hz`` (None outside its band)."""
    f_model, gain = (np.asarray(x, dtype=float) for x in model)
    f = np.asarray(f_hz, dtype=float)
    values = np.interp(f, f_model, gain, left=math.nan, right=math.nan)
    return [None if not math.isfinite(v) else round(float(v), 5) for v in values]
