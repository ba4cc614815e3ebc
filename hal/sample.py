"""One sensor sample: the three channels of the rig plus the amplifier's current monitor."""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntFlag


class SampleStatus(IntFlag):
    """Status flags a source attaches to a sample (bit values are part of the wire format)."""

    OK = 0
    SENSOR_FAULT = 1
    AMPLIFIER_THERMAL = 2
    AMPLIFIER_FAULT = 4
    AMPLIFIER_DISABLED = 8
    FAR_END_SAFE = 16


@dataclass(frozen=True, slots=True)
class Sample:
    """A sensor sample as the source clock saw it.

    Attributes
    ----------
    seq
        Sequence number assigned by the source; advances by one per sample.
    t
        Source timestamp [s].
    acc_seat, acc_base
        Upper- and lower-plate accelerations [m/s^2], up positive.
    rel_disp
        Relative displacement q = x - z [m].
    i_meas
        Amplifier current monitor [A], NaN where the rig has none.
    status
        :class:`SampleStatus` bits.
    """

    seq: int
    t: float
    acc_seat: float
    acc_base: float
    rel_disp: float
    i_meas: float = math.nan
    status: int = 0
