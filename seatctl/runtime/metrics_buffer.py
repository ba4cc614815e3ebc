"""Bounded in-memory copy of the channels the end-of-run metrics need."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

#: Columns kept: measured seat and base acceleration, relative displacement, command.
METRIC_COLUMNS = ("acc_seat", "acc_base", "rel_disp", "i_cmd")


class MetricsBuffer:
    """Append-only store in fixed-size blocks, keeping at most ``max_ticks`` rows.

    A block is allocated once every ``block_ticks`` ticks (not per tick); when the
    store is full the oldest block is dropped, so a service that runs for days keeps the
    last ``max_ticks`` for its summary.
    """

    def __init__(self, block_ticks: int = 10_000, max_ticks: int = 3_600_000) -> None:
        self._block_ticks = block_ticks
        self._max_blocks = max(1, max_ticks // block_ticks)
        self._blocks: list[NDArray[np.float64]] = []
        self._fill = block_ticks  # forces a block on the first append
        self.dropped_ticks = 0

    def append(self, acc_seat: float, acc_base: float, rel_disp: float, i_cmd: float) -> None:
        """Store one tick's values."""
        if self._fill == self._block_ticks:
            if len(self._blocks) == self._max_blocks:
                self._blocks.pop(0)
                self.dropped_ticks += self._block_ticks
            self._blocks.append(np.empty((self._block_ticks, len(METRIC_COLUMNS))))
            self._fill = 0
        row = self._blocks[-1][self._fill]
        row[0] = acc_seat
        row[1] = acc_base
        row[2] = rel_disp
        row[3] = i_cmd
        self._fill += 1

    def array(self) -> NDArray[np.float64]:
        """Everything kept, oldest first, shape ``(ticks, 4)``."""
        if not self._blocks:
            return np.zeros((0, len(METRIC_COLUMNS)))
        parts = [*self._blocks[:-1], self._blocks[-1][: self._fill]]
        return np.concatenate(parts, axis=0)
