"""The OPA549 driver: volts from amps, E/S, thermal and link faults."""

from __future__ import annotations

import math
from typing import Any

import pytest

from drivers.opa549 import OPA549, AmplifierPort, AmplifierSettings
from hal import HalConnectionError, SampleStatus, SettingsError
from hal.settings import from_mapping


def _amp(**fields: Any) -> AmplifierSettings:
    return from_mapping(AmplifierSettings, fields, "backend.amplifier")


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


class ManualClock:
    """A monotonic clock the test moves by hand."""

    def __init__(self) -> None:
        self.now_s = 100.0

    def __call__(self) -> float:
        return self.now_s


def make_port(
    clock: ManualClock | None = None, **amp: float
) -> tuple[AmplifierPort, RecordingLink]:
    """A port on a recording link whose far end has just reported a healthy, enabled stage
    (on ``clock``, which stands still unless the test moves it)."""
    link = RecordingLink()
    port = AmplifierPort(OPA549(_amp(**amp)), link, clock=clock or ManualClock())
    port.report(thermal=False, far_end_enabled=True)
    return port, link


def test_input_volts_follow_transconductance_and_offset() -> None:
    amp = OPA549(_amp(transconductance_a_v=0.4, offset_v=0.25, v_max=10.0))
    # V = offset + I / g_m, by hand: 0.25 + 1.0 / 0.4 = 2.75 V
    assert amp.input_volts(1.0) == pytest.approx(2.75)
    assert amp.output_current(2.75) == pytest.approx(1.0)
    assert amp.input_volts(0.0) == pytest.approx(0.25)


def test_input_volts_clip_to_the_voltages_of_zero_to_i_max() -> None:
    amp = OPA549(_amp(transconductance_a_v=0.25, offset_v=1.0, v_max=10.0), i_max_a=1.5)
    # By hand: 0 A at the 1 V offset, 1.5 A at 1 + 1.5 / 0.25 = 7 V (below the DAC's 10 V).
    assert amp.input_volts(5.0) == pytest.approx(7.0)
    assert amp.input_volts(math.inf) == pytest.approx(7.0)
    for bad in (-5.0, -math.inf, math.nan, 0.0):
        assert amp.input_volts(bad) == 1.0  # never below the offset: no negative current
    assert amp.current_range_a() == (0.0, pytest.approx(1.5))


def test_the_fakes_dac_saturates_at_its_range() -> None:
    amp = OPA549(_amp(transconductance_a_v=0.5, offset_v=0.0, v_min=-2.0, v_max=8.0))
    assert amp.coil_current(20.0) == pytest.approx(4.0)  # 8 V at most: 0.5 * 8
    assert amp.coil_current(-20.0) == pytest.approx(-1.0)  # -2 V at least


@pytest.mark.parametrize(
    ("offset_v", "makes"), [(-15.0, "2.5 A"), (-10.5, "0.25 A"), (10.5, "-0.25 A")]
)
def test_an_offset_outside_the_dac_range_is_refused_with_the_current_it_would_make(
    offset_v: float, makes: str
) -> None:
    # A dropped decimal point (-0.15 -> -15): 0 A would need -15 V, the DAC stops at -10 V,
    # and -10 V makes 0.5 A/V * 5 V = 2.5 A.
    with pytest.raises(SettingsError, match=r"backend\.amplifier\.offset_v") as err:
        OPA549(_amp(offset_v=offset_v))
    assert makes in str(err.value) and "-10..10 V" in str(err.value)


def test_a_dac_that_cannot_reach_i_max_is_refused() -> None:
    with pytest.raises(SettingsError, match=r"backend\.amplifier\.v_max") as err:
        OPA549(_amp(transconductance_a_v=0.1, offset_v=0.0, v_max=10.0))
    assert "1 A" in str(err.value) and ">= 20 V" in str(err.value)
    OPA549(_amp(transconductance_a_v=0.1, offset_v=0.0, v_max=10.0), i_max_a=1.0)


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


def test_no_status_yet_holds_zero_with_es_low_and_reports_a_fault() -> None:
    link = RecordingLink()
    port = AmplifierPort(OPA549(_amp()), link, clock=ManualClock())
    port.enable()
    port.write(1.0)
    assert link.sent[-1] == (0.0, 0.0, False)
    assert port.status().fault and not port.status().enabled


def test_a_stale_status_trips_and_a_fresh_one_lets_current_flow_again() -> None:
    clock = ManualClock()
    port, link = make_port(clock, status_timeout_s=0.005)
    port.enable()
    port.write(1.0)
    assert link.sent[-1][2] and not port.status().fault
    clock.now_s += 0.0049  # within the 5 ms timeout
    assert not port.status().fault
    clock.now_s += 0.0002
    assert port.status().fault
    port.write(1.0)
    assert link.sent[-1] == (0.0, 0.0, False)
    assert port.counts["amp_status_stale"] == 1
    port.report(thermal=False, far_end_enabled=True)
    assert not port.status().fault
    port.write(1.0)
    assert link.sent[-1][0] == pytest.approx(1.0)


def test_a_far_end_that_stays_off_under_es_high_is_a_fault_after_the_grace() -> None:
    clock = ManualClock()
    port, link = make_port(clock, status_timeout_s=0.005)
    port.report(thermal=False, far_end_enabled=False)  # still off from before the enable
    port.enable()
    port.write(1.0)
    assert link.sent[-1][2]
    for _ in range(4):  # the far end answers within a tick or two on a healthy link
        clock.now_s += 0.001
        port.report(thermal=False, far_end_enabled=False)
        assert not port.status().fault
    clock.now_s += 0.0011
    port.report(thermal=False, far_end_enabled=False)  # e.g. its heartbeat timed out
    assert port.status().fault
    assert port.counts["amp_far_end_off"] == 1
    port.report(thermal=False, far_end_enabled=True)
    assert not port.status().fault


def test_the_host_watchdog_latch_drives_es_low_until_it_clears() -> None:
    port, link = make_port()
    port.enable()
    port.write(1.0)
    assert link.sent[-1][2]
    port.host_safe = True
    port.write(0.0)
    assert link.sent[-1] == (0.0, 0.0, False)
    assert not port.status().enabled
    port.host_safe = False
    port.write(1.0)
    assert link.sent[-1] == (pytest.approx(1.0), pytest.approx(2.0), True)


def test_the_status_age_is_judged_against_the_newest_sensor_sample() -> None:
    clock = ManualClock()
    port, link = make_port(clock, status_timeout_s=0.005)
    port.enable()
    port.note_sample()
    clock.now_s += 0.05  # nothing arrives at all (or the host is held off the CPU)
    port.write(1.0)
    # Not the status check's case: the watchdog's stale samples (or the stall) trip on it.
    assert link.sent[-1][0] == pytest.approx(1.0) and not port.status().fault
    port.note_sample()  # sensor frames arrive again, but no status came with them
    assert port.status().fault
    port.write(1.0)
    assert link.sent[-1] == (0.0, 0.0, False)


def test_a_status_carried_in_the_sample_is_as_fresh_as_the_sample() -> None:
    clock = ManualClock()
    port, link = make_port(clock, status_timeout_s=0.005)
    port.enable()
    port.report_status_bits(0, measured_a=0.0)
    clock.now_s += 0.05
    port.report_status_bits(0, measured_a=0.0)
    assert not port.status().fault
    port.write(1.0)
    assert link.sent[-1][2]
    clock.now_s += 0.02  # the far end's heartbeat timed out: FAR_END_SAFE in its samples
    port.report_status_bits(int(SampleStatus.FAR_END_SAFE | SampleStatus.AMPLIFIER_DISABLED))
    assert port.status().fault
