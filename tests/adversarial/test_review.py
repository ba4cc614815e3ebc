"""Second-look attacks on the issue 12 fixes, replayed end to end against the real daemon.

Each test here is an attack the first round of fixes still let through, found when the
landed changes were reviewed: the real ``seatctl run`` process, forged datagrams from the
target's own socket (the helpers of ``test_udp_forgery``), real CAN frames on python-can's
``virtual`` bus.
"""

from __future__ import annotations

import time
from pathlib import Path

from test_udp_forgery import _assert_the_stream_went_on, _kept_pace, _rows, _sleep_until, link

from drivers.sequence import RESYNC_RUN
from drivers.udp_protocol import SensorPacket, pack_sensor


def test_a_burst_of_forged_consecutive_datagrams_neither_silences_the_stream_nor_moves_the_counters(
    tmp_path: Path,
) -> None:
    """One forged datagram far ahead was refused, but a whole resync run of them, sent
    back to back between two real packets, was believed: the real stream was refused
    until the next silence (a stale trip) and ``missed_slots`` grew by the jump."""
    attacks: list[int] = []
    with link(tmp_path) as s:
        s.wait_activated()
        start = time.monotonic()
        for k, at_s in enumerate((0.8, 1.4, 2.0)):
            _sleep_until(start + at_s)
            seq = s.fake.seq
            base = seq + 2**30 + 1000 * k
            for j in range(RESYNC_RUN):
                forged = SensorPacket((base + j) & 0xFFFFFFFF, time.monotonic_ns(),
                                      0.0, 0.0, 0.0, 0.0, 0)  # fmt: skip
                s.fake.send_datagram(pack_sensor(forged))
            attacks.append(seq)
        result = s.finish()
    counters, timing = result["backend_counters"], result["timing"]
    print(f"\nforged bursts of {RESYNC_RUN}: {len(attacks)}; counters {counters}; "
          f"trips {result['watchdog_trips']}; missed_slots {timing['missed_slots']}")  # fmt: skip
    if _kept_pace(result):
        assert counters["reject_seq_jump"] == RESYNC_RUN * len(attacks)
    else:  # a paused host's dropped real frames add refusals of their own
        assert counters["reject_seq_jump"] >= RESYNC_RUN * len(attacks)
    assert counters["reject_sequence"] == 0
    assert timing["missed_slots"] < 100_000  # the believed burst: about 2**30 per attack
    _assert_the_stream_went_on(result, _rows(s.record), attacks)
