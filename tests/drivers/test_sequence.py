"""The sequence tracker every link shares: small advances, resync only on a run of frames."""

from __future__ import annotations

import itertools

import pytest
from hypothesis import given
from hypothesis import strategies as st

from drivers.sequence import (
    MAX_ADVANCE,
    MAX_JUMP,
    RESYNC_AFTER_S,
    RESYNC_RUN,
    SequenceTracker,
    Verdict,
    seq16_step,
)
from drivers.udp import seq32_step
from drivers.udp_protocol import Reject

U32 = 2**32
#: Frames 1 ms apart: far inside the resync silence.
DT = 0.001


def _feed(tracker: SequenceTracker, seqs: list[int], t0: float = 0.0) -> list[Verdict]:
    return [tracker.check(seq, t0 + k * DT) for k, seq in enumerate(seqs)]


def test_refusal_names_are_the_links_reject_counters() -> None:
    # The UDP backend and the fake target count a verdict under reject_<value>.
    assert Verdict.NOT_ADVANCING.value == Reject.SEQUENCE.value
    assert Verdict.JUMP.value == Reject.SEQ_JUMP.value


def test_serial_number_steps_are_signed_distances_with_wrap_around() -> None:
    assert seq32_step(6, 5) == 1
    assert seq32_step(0, U32 - 1) == 1
    assert seq32_step(5, 5) == 0
    assert seq32_step(4, 5) == -1
    assert seq32_step(U32 - 1, 0) == -1
    assert seq32_step(2**31, 0) < 0  # exactly half way round: not an advance
    assert seq16_step(0, 0xFFFF) == 1


@given(st.integers(0, U32 - 1), st.lists(st.integers(1, MAX_ADVANCE), min_size=1, max_size=200))
def test_a_stream_with_small_gaps_is_taken_whole(start: int, gaps: list[int]) -> None:
    tracker = SequenceTracker(seq32_step)
    seqs = [start]
    for gap in gaps:
        seqs.append((seqs[-1] + gap) % U32)
    assert all(v is Verdict.ACCEPTED for v in _feed(tracker, seqs))
    assert tracker.extended == sum(gaps)  # the unwrapped count is the true distance
    assert tracker.last == seqs[-1]


@given(
    start=st.integers(0, U32 - 1),
    length=st.integers(2, 60),
    forged_at=st.integers(1, 59),
    jump=st.integers(MAX_ADVANCE + 1, U32 - 1),
)
def test_one_forged_number_changes_nothing(start: int, length: int, forged_at: int,
                                           jump: int) -> None:  # fmt: skip
    """A frame with any number outside the window, among real frames: refused, and the
    real stream goes on as if it had not been sent (base and counts unchanged)."""
    forged_at = min(forged_at, length - 1)
    real = [(start + k) % U32 for k in range(length)]
    forged = (real[forged_at - 1] + jump) % U32
    tracker = SequenceTracker(seq32_step)
    verdicts = _feed(tracker, [*real[:forged_at], forged, *real[forged_at:]])
    assert verdicts[forged_at] is not Verdict.ACCEPTED
    assert verdicts.count(Verdict.ACCEPTED) == length
    assert tracker.last == real[-1] and tracker.extended == length - 1
    assert tracker.resyncs == 0


@given(st.lists(st.integers(0, 40), min_size=1, max_size=300))
def test_no_number_is_taken_twice_while_the_peer_is_heard(seqs: list[int]) -> None:
    """Whatever arrives within one heartbeat, the accepted numbers only ever advance."""
    tracker = SequenceTracker(seq32_step)
    verdicts = [tracker.check(seq, 0.0) for seq in seqs]
    accepted = [s for s, v in zip(seqs, verdicts, strict=True) if v is Verdict.ACCEPTED]
    assert all(b > a for a, b in itertools.pairwise(accepted))


def test_a_jump_is_believed_after_a_run_of_consecutive_frames() -> None:
    tracker = SequenceTracker(seq32_step)
    assert _feed(tracker, [10, 11]) == [Verdict.ACCEPTED] * 2
    # The frame completing the run is MAX_JUMP ahead: the farthest believed while heard.
    run = [11 + MAX_JUMP - RESYNC_RUN + 1 + k for k in range(RESYNC_RUN)]
    verdicts = _feed(tracker, run, t0=0.01)
    assert verdicts == [Verdict.JUMP] * (RESYNC_RUN - 1) + [Verdict.ACCEPTED]
    assert tracker.last == run[-1] and tracker.resyncs == 1
    # Within a heartbeat, the frames really were missed: the count says how many.
    assert tracker.extended == 1 + (run[-1] - 11)
    assert tracker.check(run[-1] + 1, 0.02) is Verdict.ACCEPTED


@given(
    start=st.integers(0, U32 - 1),
    length=st.integers(2, 60),
    forged_at=st.integers(1, 59),
    # Every frame of the longest burst (5 runs) still ahead: half the u32 circle away is
    # as much behind as ahead, and such a frame is refused as not advancing instead.
    jump=st.integers(MAX_JUMP + 1, 2**31 - 1 - 5 * RESYNC_RUN),
    bursts=st.integers(1, 5),
)
def test_a_burst_of_forged_consecutive_frames_far_ahead_changes_nothing(
    start: int, length: int, forged_at: int, jump: int, bursts: int
) -> None:
    """A forger who sends a whole resync run back to back between two real frames (the
    attack of one datagram, repeated RESYNC_RUN times) must neither become the base nor
    move the unwrapped count: the real stream goes on, and the count stays the real one."""
    forged_at = min(forged_at, length - 1)
    real = [(start + k) % U32 for k in range(length)]
    burst = [(real[forged_at - 1] + jump + k) % U32 for k in range(RESYNC_RUN * bursts)]
    tracker = SequenceTracker(seq32_step)
    verdicts = _feed(tracker, [*real[:forged_at], *burst, *real[forged_at:]])
    assert verdicts[forged_at : forged_at + len(burst)] == [Verdict.JUMP] * len(burst)
    assert verdicts.count(Verdict.ACCEPTED) == length
    assert tracker.last == real[-1] and tracker.extended == length - 1
    assert tracker.resyncs == 0


def test_a_far_jump_is_believed_after_a_silence() -> None:
    """A far end that really jumped (or restarted) far ahead is heard once it has been
    silent for the resync time; the count moves by one across the silence."""
    tracker = SequenceTracker(seq32_step)
    _feed(tracker, [10, 11])
    run = [2**30 + k for k in range(RESYNC_RUN)]
    assert _feed(tracker, run, t0=0.001 + RESYNC_AFTER_S + DT) == (
        [Verdict.JUMP] * (RESYNC_RUN - 1) + [Verdict.ACCEPTED]
    )
    assert tracker.last == run[-1] and tracker.extended == 2 and tracker.resyncs == 1


def test_a_run_broken_by_a_real_frame_starts_again() -> None:
    """Forged frames interleaved with the live stream never add up to a resync."""
    tracker = SequenceTracker(seq32_step)
    seqs = []
    for k in range(20):
        seqs += [100 + k, 9000 + k]  # real, forged (consecutive among themselves)
    verdicts = _feed(tracker, seqs)
    assert verdicts[0::2] == [Verdict.ACCEPTED] * 20
    assert verdicts[1::2] == [Verdict.JUMP] * 20
    assert tracker.last == 119


def test_a_backward_run_is_never_taken_while_the_peer_is_heard() -> None:
    tracker = SequenceTracker(seq32_step)
    _feed(tracker, [1000])
    replayed = [900 + k for k in range(10)]
    # 1 ms apart: 10 ms, well inside the heartbeat, so the peer still counts as heard.
    assert _feed(tracker, replayed, t0=DT) == [Verdict.NOT_ADVANCING] * 10
    assert tracker.last == 1000


def test_after_a_silence_a_restarted_far_end_is_heard_through_a_run() -> None:
    tracker = SequenceTracker(seq16_step)
    _feed(tracker, [20000, 20001])  # 1 is behind 20001 on a 16-bit counter
    t0 = 1.0 + RESYNC_AFTER_S
    verdicts = _feed(tracker, [1, 2, 3, 4], t0=t0)
    assert verdicts == [Verdict.NOT_ADVANCING] * (RESYNC_RUN - 1) + [Verdict.ACCEPTED] * 2
    # Across the silence the count moves by one: the old and new counters are unrelated.
    assert tracker.extended == 1 + 1 + 1


def test_after_a_silence_one_lone_frame_is_not_enough() -> None:
    tracker = SequenceTracker(seq32_step)
    _feed(tracker, [7])
    assert tracker.check(123456, 10.0) is Verdict.JUMP
    assert tracker.check(1, 10.1) is Verdict.NOT_ADVANCING
    assert tracker.last == 7


def test_after_a_silence_a_frame_within_the_window_is_taken_at_once() -> None:
    """A host that stalled reads its queued frames: they continue the stream."""
    tracker = SequenceTracker(seq32_step)
    _feed(tracker, [7])
    assert tracker.check(8, 5.0) is Verdict.ACCEPTED


def test_sixteen_bit_counters_resync_across_the_wrap() -> None:
    tracker = SequenceTracker(seq16_step)
    _feed(tracker, [0xFFF0])
    verdicts = _feed(tracker, [0xFFFE, 0xFFFF, 0, 1], t0=DT)
    assert verdicts == [Verdict.JUMP, Verdict.JUMP, Verdict.ACCEPTED, Verdict.ACCEPTED]
    assert tracker.extended == 0x10 + 1  # 0xFFF0 -> 0x0000 is 16 ahead, then one more


def test_a_run_of_one_is_refused_as_a_setting() -> None:
    with pytest.raises(ValueError):
        SequenceTracker(seq32_step, resync_run=1)
    with pytest.raises(ValueError):
        SequenceTracker(seq32_step, max_advance=0)
    with pytest.raises(ValueError):
        SequenceTracker(seq32_step, max_advance=5, max_jump=4)
