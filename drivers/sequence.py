"""Sequence numbers on a link: refuse what does not advance, start afresh after a silence.

Every link numbers its frames with a wrapping counter. A frame whose number does not
advance (a replay, a reordered or duplicated frame) is refused, so a sample is never
handed out twice. After :data:`RESYNC_AFTER_S` of silence the next number is accepted
whatever it is, so a restarted far end (whose counter starts again from zero) is heard
again without restarting the daemon.
"""

from __future__ import annotations

import math
from collections.abc import Callable

#: Silence after which either end accepts the other's sequence afresh (the heartbeat).
RESYNC_AFTER_S = 0.050


class SequenceTracker:
    """The last accepted sequence number of one direction of a link.

    Parameters
    ----------
    step
        How far ``seq`` is ahead of ``last`` on the wire's counter; 0 or negative when it
        does not advance (:func:`drivers.can_protocol.seq16_step`, for instance).
    resync_after_s
        Silence [s] after which the next number is accepted afresh.
    """

    __slots__ = ("_last_rx_t", "_step", "extended", "last", "resync_after_s")

    def __init__(
        self, step: Callable[[int, int], int], resync_after_s: float = RESYNC_AFTER_S
    ) -> None:
        self._step = step
        self.resync_after_s = resync_after_s
        #: Wire number of the last accepted frame (None before the first).
        self.last: int | None = None
        #: Unwrapped count: -1 before the first frame, then advanced by each step.
        self.extended = -1
        self._last_rx_t = -math.inf

    def accept(self, seq: int, now: float) -> bool:
        """True (and ``seq`` recorded) when ``seq`` advances or follows a silence.

        Parameters
        ----------
        seq
            The frame's number as on the wire.
        now
            Arrival time [s] on ``time.monotonic``.
        """
        if self.last is None or now - self._last_rx_t > self.resync_after_s:
            step = 1
        else:
            step = self._step(seq, self.last)
            if step <= 0:
                return False
        self.last = seq
        self._last_rx_t = now
        self.extended += step
        return True
