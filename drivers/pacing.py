"""What paces the loop (``runtime.pacing``): the far end's samples, or the host's clock.

``input``
    ``read`` blocks up to its timeout for a sensor frame: the far end paces the loop.
``clock``
    ``read`` never blocks: the host's timer paces the loop and ``read`` takes what has
    arrived since the last tick.
"""

from __future__ import annotations

from hal import HalConfigurationError

PACINGS = ("input", "clock")


def check_pacing(pacing: str) -> str:
    """``pacing`` itself when it is one of :data:`PACINGS`.

    Raises
    ------
    HalConfigurationError
        Naming the allowed values otherwise.
    """
    if pacing not in PACINGS:
        raise HalConfigurationError(f"pacing: expected input or clock, got {pacing!r}")
    return pacing
