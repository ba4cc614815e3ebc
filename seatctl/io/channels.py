"""The channels of a daemon recording: one row per tick, each column named once.

A row is the tick's time, sample and command, then the controller's own record (named by
the control kernels, which fill it), then the estimator's states, the tick's timing and
its flags. The writer fills a row by the offsets derived here from the names, so a column
added or moved changes one list and nothing else.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

__all__ = ["HEAD_CHANNELS", "TAIL_CHANNELS", "channel_offsets", "daemon_channels"]

#: Before the controller's record: time [s], the far end's sequence number, the sample
#: (m/s², m/s², m), the measured and the commanded current [A].
HEAD_CHANNELS: tuple[str, ...] = ("t", "seq", "acc_seat", "acc_base", "rel_disp", "i_meas", "i_cmd")
#: After it: the estimator's states (m, m/s), the tick's wake latency and compute time
#: [s], the periods it missed, and whether it had a fresh sample and a latched watchdog.
TAIL_CHANNELS: tuple[str, ...] = (
    "est_x",
    "est_xd",
    "est_zd",
    "est_qd",
    "wake_latency_s",
    "compute_s",
    "missed",
    "fresh",
    "latched",
)


def daemon_channels(controller_record: Sequence[str]) -> tuple[str, ...]:
    """The columns of a daemon recording around the controller's record.

    Parameters
    ----------
    controller_record
        Names of the controller's record, in the order the control kernels fill it.

    Returns
    -------
    tuple of str
        Every column, in row order.

    Raises
    ------
    ValueError
        When a name appears twice.
    """
    names = (*HEAD_CHANNELS, *controller_record, *TAIL_CHANNELS)
    twice = sorted({name for name in names if names.count(name) > 1})
    if twice:
        raise ValueError(f"recording channels named twice: {', '.join(twice)}")
    return names


def channel_offsets(channels: Sequence[str]) -> Mapping[str, int]:
    """Column index of each channel of a row.

    Parameters
    ----------
    channels
        The row's columns, in order.

    Returns
    -------
    Mapping
        Channel name -> its index in the row.
    """
    return {name: index for index, name in enumerate(channels)}
