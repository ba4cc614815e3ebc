"""The plant: resonance, mass dependence and integration accuracy (docs/design.md 4.4)."""

import numpy as np
import pytest

from seatctl.config import load_config
from seatctl.kernels.simulation import simulate, simulate_trace
from seatctl.metrics.transmissibility import resonance_hz, transmissibility


def _resonance(mass_kg: float) -> float:
    config = load_config(
        None,
        [
            "controller.name=passive",
            "excitation.name=sweep",
            "excitation.duration_s=120",
            f"plant.mass_kg={mass_kg}",
        ],
    )
    trace = simulate_trace(config)
    tr = transmissibility(trace.channel("acc_base"), trace.channel("acc_seat"), 1000.0)
    return resonance_hz(tr, (0.8, 4.0))


def test_sweep_resonance_at_60kg_between_2_1_and_2_5_hz_and_falls_with_mass() -> None:
    f60 = _resonance(60.0)
    assert 2.1 <= f60 <= 2.5
    f80, f110 = _resonance(80.0), _resonance(110.0)
    assert f60 > f80 > f110


@pytest.mark.parametrize("controller", ["passive", "abcc"])
def test_halving_the_integration_step_changes_fw_rms_by_less_than_0_1_percent(
    controller: str,
) -> None:
    common = [f"controller.name={controller}", "excitation.duration_s=30"]
    coarse = simulate(load_config(None, [*common, "plant.substeps=4"])).metrics.fw_rms
    fine = simulate(load_config(None, [*common, "plant.substeps=8"])).metrics.fw_rms
    assert abs(fine / coarse - 1.0) < 1e-3


def test_transport_delay_shifts_the_actual_current_by_tau_p() -> None:
    config = load_config(
        None,
        [
            "controller.name=skyhook",
            "excitation.name=harmonic",
            "excitation.duration_s=4",
            "plant.current_lag_s=0",
            "sensors.noise_acc_seat_m_s2=0",
            "sensors.noise_acc_base_m_s2=0",
            "sensors.noise_rel_disp_m=0",
        ],
    )
    trace = simulate_trace(config, ideal_sensors=True)
    cmd, actual = trace.channel("i_cmd"), trace.channel("i_actual")
    lag = 40  # ticks of 1 ms
    # i_actual at tick k is the coil current over tick k - 1, i.e. the command of
    # tick k - 1 - lag.
    assert np.array_equal(actual[lag + 1 :], cmd[: -(lag + 1)])


def test_seat_without_excitation_or_offset_force_stays_at_rest() -> None:
    config = load_config(
        None,
        [
            "controller.name=passive",
            "excitation.name=bump",
            "excitation.bump_height_m=0",
            "excitation.duration_s=2",
            "plant.damper.f0=0",
        ],
    )
    trace = simulate_trace(config, ideal_sensors=True)
    assert np.abs(trace.channel("rel_disp")).max() == 0.0
    assert np.abs(trace.channel("acc_seat")).max() == 0.0


def test_without_delay_or_lag_the_actual_current_is_the_last_command() -> None:
    config = load_config(
        None,
        [
            "controller.name=skyhook",
            "excitation.name=harmonic",
            "excitation.duration_s=2",
            "plant.current_lag_s=0",
            "plant.delay_s=0",
        ],
    )
    trace = simulate_trace(config, ideal_sensors=True)
    cmd, actual = trace.channel("i_cmd"), trace.channel("i_actual")
    assert np.array_equal(actual[1:], cmd[:-1])
