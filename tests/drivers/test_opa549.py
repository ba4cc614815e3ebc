"""The OPA549 driver: volts from amps, E/S, thermal and link faults."""

from __future__ import annotations

import math
from typing import Any

import pytest

from drivers.opa549 import OPA549, AmplifierPort
from hal import HalConnectionError
from seatctl.config import AmplifierConfig, build_section


def _amp(**fields: Any) -> AmplifierConfig:
    return build_section(AmplifierConfig, fields, "backend.amplifier")


class RecordingLink:
    """Keeps every setpoint; can be told to refuse or to lose the link."""

    def __init__(self) -> None:
        self.sent: list[tuple[float, float, bool]] = []
        self.deliver = True
        self.lost = False

    def send_setpoint(self, current_a: float, volts: float, enabled: bool) -> bool:
        if self.lost:
            raise HalConnectionError("gone")
        self.sent.append((current_a, volts, enabled))
        return self.deliver


def make_port(**amp: float) -> tuple[AmplifierPort, RecordingLink]:
    link = RecordingLink()
    return AmplifierPort(OPA549(_amp(**amp)), link), link


def test_input_volts_follow_transconductance_and_offset() -> None:
    amp = OPA549(_amp(transconductance_a_v=0.4, offset_v=0.25, v_max=10.0))
    # V = offset + I / g_m, by hand: 0.25 + 1.0 / 0.4 = 2.75 V
    assert amp.input_volts(1.0) == pytest.approx(2.75)
    assert amp.output_current(2.75) == pytest.approx(1.0)
    assert amp.input_volts(0.0) == pytest.approx(0.25)


def test_input_volts_clip_at_the_dac_range() -> None:
    amp = OPA549(_amp(transconductance_a_v=0.1, offset_v=0.0, v_max=10.0))
    assert amp.input_volts(2.0) == 10.0  # 20 V asked, 10 V possible
    assert amp.input_volts(-5.0) == -10.0


def test_disabled_port_sends_zero_with_es_low() -> None:
    port, link = make_port()
    port.write(1.2)
    assert link.sent[-1] == (0.0, 0.0, False)
    port.enable()
    port.write(1.2)
    assert link.sent[-1] == (pytest.approx(1.2), pytest.approx(2.4), True)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -0.5])
def test_non_finite_or_negative_commands_become_zero(bad: float) -> None:
    port, link = make_port()
    port.enable()
    port.write(bad)
    assert link.sent[-1][0] == 0.0


def test_current_is_clamped_in_the_driver_too() -> None:
    port, link = make_port()
    port.enable()
    port.write(7.0)
    assert link.sent[-1][0] == 2.0


def test_thermal_flag_forces_zero_on_the_next_write_and_is_reported() -> None:
    port, link = make_port()
    port.enable()
    port.write(1.0)
    port.report(thermal=True, measured_a=0.0)
    assert port.status().thermal_fault
    port.write(1.0)
    assert link.sent[-1] == (0.0, 0.0, False)
    port.report(thermal=False)
    port.write(1.0)
    assert link.sent[-1][0] == pytest.approx(1.0)


def test_undelivered_setpoint_faults_the_port_until_enabled_again() -> None:
    port, link = make_port()
    port.enable()
    link.deliver = False
    port.write(1.0)
    assert port.status().fault and not port.status().enabled
    link.deliver = True
    port.write(1.0)
    assert link.sent[-1][0] == 0.0
    port.enable()
    port.write(1.0)
    assert link.sent[-1][0] == pytest.approx(1.0)


def test_lost_link_raises_from_write_but_never_from_safe() -> None:
    port, link = make_port()
    port.enable()
    link.lost = True
    with pytest.raises(HalConnectionError):
        port.write(1.0)
    assert port.status().fault
    port.safe()  # must not raise
    port.safe()


def test_a_dropped_frame_heals_after_one_delivered_zero_frame() -> None:
    # One refused CAN frame must not hold the amplifier off for the rest of the run: the
    # port sends 0 A while faulted, and the host watchdog's 20-tick re-arm decides.
    port, link = make_port()
    port.enable()
    link.deliver = False
    port.write(1.0)
    assert port.status().fault
    link.deliver = True
    port.write(1.0)
    assert link.sent[-1][0] == 0.0  # still faulted on this write: 0 A, E/S low
    assert not port.status().fault
    port.write(1.0)
    assert link.sent[-1][0] == pytest.approx(1.0)


def test_a_lost_link_stays_faulted_until_enabled_again() -> None:
    port, link = make_port()
    port.enable()
    link.lost = True
    with pytest.raises(HalConnectionError):
        port.write(1.0)
    link.lost = False
    port.write(1.0)
    port.write(1.0)
    assert port.status().fault
    assert all(sent[0] == 0.0 for sent in link.sent)


def test_safe_tries_again_when_its_frame_is_refused() -> None:
    port, link = make_port()
    port.enable()
    link.deliver = False
    port.safe()
    assert link.sent[-2:] == [(0.0, 0.0, False), (0.0, 0.0, False)]
