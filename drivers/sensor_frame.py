"""A sensor frame, whatever link it came over, as the :class:`hal.Sample` the loop reads."""

from __future__ import annotations

from typing import Protocol

from hal import Sample


class SensorReadings(Protocol):
    """The three measurements every link's sensor frame carries."""

    @property
    def acc_seat(self) -> float: ...

    @property
    def acc_base(self) -> float: ...

    @property
    def rel_disp(self) -> float: ...


def to_sample(frame: SensorReadings, seq: int, t: float, i_meas: float, status: int) -> Sample:
    """The sample of ``frame``'s measurements.

    Parameters
    ----------
    frame
        The decoded sensor frame.
    seq
        The sample's sequence number (unwrapped where the wire's counter is short).
    t
        Time stamp [s]: the far end's clock where the frame carries one, else arrival.
    i_meas
        Measured amplifier current [A].
    status
        :class:`hal.SampleStatus` bits.
    """
    return Sample(
        seq=seq,
        t=t,
        acc_seat=frame.acc_seat,
        acc_base=frame.acc_base,
        rel_disp=frame.rel_disp,
        i_meas=i_meas,
        status=status,
    )
