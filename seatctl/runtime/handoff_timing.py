"""The loop's timing around the recorder's block hand-offs, from a recording itself.

A recorder that costs the loop shows it at the same place of every block: the tick that
hands a block off (offset 0) and the next ones. Percentiles over the whole run hide it
(one tick in 250); aligning every tick's wake-up latency and compute time to the nearest
preceding hand-off shows it (issue 12, item 10). The recording carries all it takes:
``tick`` (the append count), ``wake_latency_s``, ``compute_s`` and ``block_ticks``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

__all__ = ["NEAR_TICKS", "OFFSETS", "HandoffTiming", "handoff_timing"]

#: Ticks relative to each hand-off (0 = the tick whose append handed the block off).
OFFSETS: tuple[int, ...] = tuple(range(-5, 11))
#: "Near a hand-off": the ticks +1 ... +NEAR_TICKS after it.
NEAR_TICKS = 5


@dataclass(frozen=True, slots=True)
class HandoffTiming:
    """Timing figures aligned to the recorder's hand-offs.

    Attributes
    ----------
    block_ticks
        Rows per block (a hand-off every ``block_ticks`` ticks).
    handoffs
        Hand-offs in the recording.
    offsets
        Tick offsets relative to a hand-off.
    wake_median_s, wake_mean_s, wake_p99_s, compute_median_s, compute_mean_s
        Per offset [s].
    typical_wake_median_s, typical_wake_mean_s, typical_compute_median_s,
    typical_compute_mean_s
        Over every tick [s].
    late_wakeups
        Ticks whose wake-up was later than one period.
    late_near_handoff
        Of those, the ticks +1 ... +:data:`NEAR_TICKS` after a hand-off.
    near_fraction_by_chance
        The share of late wake-ups that would fall there if they had nothing to do with
        the hand-offs (``NEAR_TICKS / block_ticks``).
    """

    block_ticks: int
    handoffs: int
    offsets: tuple[int, ...]
    wake_median_s: tuple[float, ...]
    wake_mean_s: tuple[float, ...]
    wake_p99_s: tuple[float, ...]
    compute_median_s: tuple[float, ...]
    compute_mean_s: tuple[float, ...]
    typical_wake_median_s: float
    typical_wake_mean_s: float
    typical_compute_median_s: float
    typical_compute_mean_s: float
    late_wakeups: int
    late_near_handoff: int
    near_fraction_by_chance: float

    def to_dict(self) -> dict[str, object]:
        """Plain values for JSON."""
        return {name: getattr(self, name) for name in self.__slots__}


def _stat(values: npt.NDArray[np.float64], how: str) -> float:
    if not values.size:
        return float("nan")
    if how == "median":
        return float(np.median(values))
    if how == "p99":
        return float(np.percentile(values, 99.0))
    return float(values.mean())


def handoff_timing(
    tick: npt.NDArray[np.int64],
    wake_latency_s: npt.NDArray[np.float64],
    compute_s: npt.NDArray[np.float64],
    block_ticks: int,
    period_s: float,
    offsets: Sequence[int] = OFFSETS,
) -> HandoffTiming:
    """Align each tick's wake-up latency and compute time to the recorder's hand-offs.

    Parameters
    ----------
    tick
        Append count of each row, increasing (gaps where blocks were dropped).
    wake_latency_s, compute_s
        The rows' timing channels [s].
    block_ticks
        Rows per block: the append of tick ``k`` hands a block off when
        ``(k + 1) % block_ticks == 0``.
    period_s
        Tick period [s]: a wake-up later than this is counted as late.
    offsets
        Offsets to tabulate.

    Returns
    -------
    HandoffTiming
    """
    if block_ticks < 1:
        raise ValueError(f"block_ticks must be >= 1, got {block_ticks}")
    tick = np.asarray(tick, dtype=np.int64)
    wake = np.asarray(wake_latency_s, dtype=np.float64)
    compute = np.asarray(compute_s, dtype=np.float64)
    handoff_ticks = tick[(tick + 1) % block_ticks == 0]
    per: dict[str, list[float]] = {k: [] for k in ("wm", "wa", "w99", "cm", "ca")}
    for offset in offsets:
        wanted = handoff_ticks + offset
        rows = np.searchsorted(tick, wanted)
        inside = rows < tick.size
        rows = rows[inside]
        rows = rows[tick[rows] == wanted[inside]]
        w = wake[rows][np.isfinite(wake[rows])]
        c = compute[rows][np.isfinite(compute[rows])]
        per["wm"].append(_stat(w, "median"))
        per["wa"].append(_stat(w, "mean"))
        per["w99"].append(_stat(w, "p99"))
        per["cm"].append(_stat(c, "median"))
        per["ca"].append(_stat(c, "mean"))
    finite_wake = wake[np.isfinite(wake)]
    finite_compute = compute[np.isfinite(compute)]
    late = np.isfinite(wake) & (wake > period_s)
    since_handoff = tick % block_ticks  # 0 = the tick right after a hand-off
    near = since_handoff < NEAR_TICKS
    return HandoffTiming(
        block_ticks=int(block_ticks),
        handoffs=int(handoff_ticks.size),
        offsets=tuple(int(o) for o in offsets),
        wake_median_s=tuple(per["wm"]),
        wake_mean_s=tuple(per["wa"]),
        wake_p99_s=tuple(per["w99"]),
        compute_median_s=tuple(per["cm"]),
        compute_mean_s=tuple(per["ca"]),
        typical_wake_median_s=_stat(finite_wake, "median"),
        typical_wake_mean_s=_stat(finite_wake, "mean"),
        typical_compute_median_s=_stat(finite_compute, "median"),
        typical_compute_mean_s=_stat(finite_compute, "mean"),
        late_wakeups=int(np.count_nonzero(late)),
        late_near_handoff=int(np.count_nonzero(late & near)),
        near_fraction_by_chance=min(1.0, NEAR_TICKS / block_ticks),
    )
