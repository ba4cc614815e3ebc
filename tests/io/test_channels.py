"""A daemon row names each column once, and the loop fills each by its name."""

from __future__ import annotations

import pytest

from seatctl.io.channels import channel_offsets, daemon_channels
from seatctl.kernels.control.params import RECORD_NAMES
from seatctl.runtime.loop import RECORD_CHANNELS


def test_the_daemon_row_is_head_controller_record_tail_each_once() -> None:
    assert RECORD_CHANNELS[:7] == (
        "t",
        "seq",
        "acc_seat",
        "acc_base",
        "rel_disp",
        "i_meas",
        "i_cmd",
    )
    assert RECORD_CHANNELS[7 : 7 + len(RECORD_NAMES)] == RECORD_NAMES
    assert RECORD_CHANNELS[-2:] == ("fresh", "latched")
    assert len(set(RECORD_CHANNELS)) == len(RECORD_CHANNELS)


def test_offsets_are_the_positions_of_the_names() -> None:
    at = channel_offsets(RECORD_CHANNELS)
    assert [RECORD_CHANNELS[at[name]] for name in RECORD_CHANNELS] == list(RECORD_CHANNELS)


def test_a_controller_record_reusing_a_row_name_is_refused() -> None:
    with pytest.raises(ValueError, match="i_cmd"):
        daemon_channels(("force_desired", "i_cmd"))
