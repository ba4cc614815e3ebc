"""Sequence numbers on a link: take small advances, resynchronise only on a run of frames.

Every link numbers its frames with a wrapping counter. :class:`SequenceTracker` decides,
frame by frame, whether a number continues the stream:

- A frame that advances by 1 to :data:`MAX_ADVANCE` on the last accepted one is taken (a
  lost frame or two on the way is normal).
- A frame that does not advance (a replay, a reordered or duplicated frame) is refused,
  so a sample is never handed out twice.
- A frame that jumps further ahead is refused too: one frame, whatever its number, never
  becomes the new base. A jump of up to :data:`MAX_JUMP` is believed once
  :data:`RESYNC_RUN` consecutive frames (each exactly one ahead of the one before) have
  followed it; the frame completing the run is taken, the earlier ones stay refused. A
  frame forged with a far number (a valid CRC is no signature) therefore moves nothing:
  neither the base nor the counters, and the real stream goes on as if it had not been
  sent. A run further ahead than :data:`MAX_JUMP` is treated like a run that goes back:
  while the far end is heard it is never taken, so a forger who sends a whole run of far
  numbers back to back between two real frames moves nothing either.
- After :attr:`SequenceTracker.resync_after_s` of silence (nothing accepted, the heartbeat
  of docs/design.md 8) a run of :data:`RESYNC_RUN` consecutive frames is taken whatever its
  numbers, so a restarted far end, whose counter starts again from zero, is heard again
  without restarting the daemon. While the far end is heard, a run that goes backwards is
  never taken: that is what replaying an old stretch of the stream looks like.

Runs are counted over frames that arrive back to back: an accepted in-order frame ends
any run in progress, so frames of a forged run interleaved with the live stream never
add up to a resync while the live stream flows.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from enum import Enum

#: Silence after which either end accepts the other's sequence afresh (the heartbeat).
RESYNC_AFTER_S = 0.050

#: Largest advance taken from one frame. Three keeps a forged number inside the window
#: from pushing more than three real frames aside (fewer than any link's stale-tick
#: limit), while a lost frame or two never costs a resync.
MAX_ADVANCE = 3

#: Consecutive frames it takes to believe a jump, or a restart after a silence.
RESYNC_RUN = 3

#: Largest jump believed while the far end is heard [frames]. Frames lost without a
#: silence are at most the resync time's worth (50 at the links' 1 kHz); twice that
#: leaves room. A farther number is no loss but a far end that restarted (it then falls
#: silent first) or a forger; taking it would refuse the real stream behind it until the
#: next silence and add the jump to every count made from the sequence numbers.
MAX_JUMP = 100


class Verdict(Enum):
    """What :meth:`SequenceTracker.check` made of one frame's number.

    The values of the refusals are the suffixes of the links' ``reject_*`` counters.
    """

    ACCEPTED = "accepted"
    #: Not ahead of the last accepted frame (replay, reorder, duplicate).
    NOT_ADVANCING = "sequence"
    #: Too far ahead to take from one frame; may become a resync run.
    JUMP = "seq_jump"


class SequenceTracker:
    """The last accepted sequence number of one direction of a link.

    Parameters
    ----------
    step
        Signed distance of ``seq`` ahead of ``last`` on the wire's counter (serial-number
        arithmetic; 0 or negative when it does not advance), for instance
        :func:`seq16_step`.
    resync_after_s
        Silence [s] after which a run of consecutive frames is accepted afresh.
    max_advance
        Largest advance accepted from a single frame.
    resync_run
        Consecutive frames needed to accept a jump (or a restart after a silence).
    max_jump
        Largest jump a run is believed for while the far end is heard.
    """

    __slots__ = (
        "_last_rx_t",
        "_run_last",
        "_run_length",
        "_step",
        "extended",
        "last",
        "max_advance",
        "max_jump",
        "resync_after_s",
        "resync_run",
        "resyncs",
    )

    def __init__(
        self,
        step: Callable[[int, int], int],
        resync_after_s: float = RESYNC_AFTER_S,
        max_advance: int = MAX_ADVANCE,
        resync_run: int = RESYNC_RUN,
        max_jump: int = MAX_JUMP,
    ) -> None:
        if max_advance < 1 or resync_run < 2 or max_jump < max_advance:
            raise ValueError("need max_advance >= 1, resync_run >= 2, max_jump >= max_advance")
        self._step = step
        self.resync_after_s = resync_after_s
        self.max_advance = max_advance
        self.resync_run = resync_run
        self.max_jump = max_jump
        #: Wire number of the last accepted frame (None before the first).
        self.last: int | None = None
        #: Unwrapped count: -1 before the first frame, then advanced by each accepted step
        #: (by 1 across a silence, where the far end's count says nothing about ours).
        self.extended = -1
        #: Times a run of frames moved the base (jumps believed and restarts heard).
        self.resyncs = 0
        self._last_rx_t = -math.inf
        self._run_last: int | None = None
        self._run_length = 0

    def check(self, seq: int, now: float) -> Verdict:
        """Judge ``seq``; when accepted, it becomes the last accepted number.

        Parameters
        ----------
        seq
            The frame's number as on the wire.
        now
            Arrival time [s] on ``time.monotonic``.
        """
        last = self.last
        if last is None:
            self._take(seq, now, 1)
            return Verdict.ACCEPTED
        step = self._step(seq, last)
        if 0 < step <= self.max_advance:
            self._take(seq, now, step)
            return Verdict.ACCEPTED
        run_last = self._run_last
        if run_last is not None and self._step(seq, run_last) == 1:
            self._run_length += 1
        else:
            self._run_length = 1
        self._run_last = seq
        silent = now - self._last_rx_t > self.resync_after_s
        if self._run_length >= self.resync_run and (silent or 0 < step <= self.max_jump):
            # Across a silence the far end may have restarted: its count says nothing
            # about how many frames we missed, so the unwrapped count moves by one.
            self._take(seq, now, 1 if silent else step)
            self.resyncs += 1
            return Verdict.ACCEPTED
        return Verdict.JUMP if step > 0 else Verdict.NOT_ADVANCING

    def accept(self, seq: int, now: float) -> bool:
        """True (and ``seq`` recorded) when :meth:`check` accepts ``seq``.

        Parameters
        ----------
        seq
            The frame's number as on the wire.
        now
            Arrival time [s] on ``time.monotonic``.
        """
        return self.check(seq, now) is Verdict.ACCEPTED

    def _take(self, seq: int, now: float, step: int) -> None:
        self.last = seq
        self._last_rx_t = now
        self.extended += step
        self._run_last = None
        self._run_length = 0


def seq16_step(seq: int, last: int) -> int:
    """How far 16-bit ``seq`` is ahead of ``last`` (0 or negative: not advancing)."""
    diff = (seq - last) & 0xFFFF
    return diff if diff < 0x8000 else diff - 0x10000
