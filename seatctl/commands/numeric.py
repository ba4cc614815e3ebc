"""Range checks of numeric command-line options, refused as usage errors naming the option.

``type=float`` accepts ``nan``, ``inf`` and ``1e309``; every numeric option a command
uses as a length, a rate or a count is checked here against what it can physically mean.
"""

from __future__ import annotations

import math

from seatctl.errors import UsageError


def check_option(
    option: str,
    value: float,
    lo: float,
    hi: float,
    *,
    lo_open: bool = False,
    unit: str = "",
) -> float:
    """Return ``value`` if it is finite and within [lo, hi] (or (lo, hi]), else refuse it.

    Parameters
    ----------
    option
        The option as typed (``--duration``), for the message.
    value
        Its parsed value.
    lo, hi
        Allowed range, inclusive (``lo_open`` makes the lower end exclusive).
    lo_open
        The lower end is excluded: ``value`` must be above ``lo``.
    unit
        Unit for the message (``s``, ``Hz``).

    Raises
    ------
    UsageError
        Naming the option, the value and the allowed range.
    """
    low_ok = value > lo if lo_open else value >= lo
    if math.isfinite(value) and low_ok and value <= hi:
        return value
    suffix = f" {unit}" if unit else ""
    low = f"above {lo:g}" if lo_open else f"{lo:g}"
    raise UsageError(f"{option} must be from {low} to {hi:g}{suffix}, got {value}")
