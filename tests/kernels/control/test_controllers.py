"""Controller laws: tracking, bounds, equivalences and finiteness (paper 3; docs/design.md 5)."""

import numpy as np
import pytest

from seatctl.config import EXCITATIONS, load_config
from seatctl.config.controllers import CONTROLLERS
from seatctl.kernels.control.backstepping import _release_limit
from seatctl.kernels.control.estimator import ESTIMATE_SIZE, estimator_params, new_estimator_state
from seatctl.kernels.control.params import (
    HELD_CURRENT,
    RECORD_SIZE,
    controller_params,
    controller_state_size,
)
from seatctl.kernels.simulation import simulate_trace
from seatctl.kernels.tick import TickInputs, TickOutputs, TickParams, TickState, control_tick
from seatctl.kernels.watchdog import is_latched, new_watchdog_state, watchdog_params


def test_abc_tracks_the_reference_where_a_damper_can() -> None:
    # Ideal sensors, no actuator delay, the true mass, the paper's reference, and an
    # input slow enough that the reference asks for motion a damper can produce.
    config = load_config(
        None,
        [
            "controller.name=abc",
            "plant.delay_s=0",
            "plant.current_lag_s=0",
            "controller.mass_init_kg=60",
            "controller.eps10_hz=1.0",
            "excitation.name=harmonic",
            "excitation.frequency_hz=0.5",
            "excitation.duration_s=20",
        ],
    )
    trace = simulate_trace(config, ideal_sensors=True)
    e1, x1r = trace.channel("e1")[5000:], trace.channel("x1r")[5000:]
    assert np.sqrt(np.mean(e1**2)) < 0.5 * np.sqrt(np.mean(x1r**2))


@pytest.mark.parametrize("name", ["abc", "abcc", "abcc-paper"])
@pytest.mark.parametrize("excitation", ["em3", "bump", "harmonic"])
def test_theta_hat_never_leaves_its_bounds(name: str, excitation: str) -> None:
    config = load_config(
        None,
        [
            f"controller.name={name}",
            f"excitation.name={excitation}",
            "excitation.duration_s=10",
            "controller.r=1.0",
        ],
    )
    theta = simulate_trace(config).channel("theta_hat")
    assert theta.min() >= 1 / 110 - 1e-15
    assert theta.max() <= 1 / 50 + 1e-15


@pytest.mark.parametrize("variant", ["abcc", "abcc-paper"])
def test_abcc_with_zero_window_is_abc(variant: str) -> None:
    # abcc's theta^ is the paper's adaptation here, as in ABC (by default it is 1/M^).
    common = ["controller.tau_c_s=0", "excitation.duration_s=10", "controller.abcc_theta=adaptive"]
    abc = simulate_trace(load_config(None, [*common, "controller.name=abc"]))
    abcc = simulate_trace(load_config(None, [*common, f"controller.name={variant}"]))
    assert np.array_equal(abc.channel("i_cmd"), abcc.channel("i_cmd"))


@pytest.mark.parametrize("name", CONTROLLERS)
@pytest.mark.parametrize("excitation", EXCITATIONS)
def test_no_controller_produces_nan_and_currents_stay_in_bounds(name: str, excitation: str) -> None:
    config = load_config(
        None,
        [f"controller.name={name}", f"excitation.name={excitation}", "excitation.duration_s=6"],
    )
    trace = simulate_trace(config)
    assert np.all(np.isfinite(trace.data))
    current = trace.channel("i_cmd")
    assert current.min() >= 0.0
    assert current.max() <= 2.0
    assert sum(trace.watchdog_trips.values()) == 0


def test_skyhook_switches_on_when_seat_and_relative_velocity_agree() -> None:
    config = load_config(None, ["controller.name=skyhook", "excitation.duration_s=5"])
    trace = simulate_trace(config, ideal_sensors=True)
    xd = trace.channel("rel_vel") + trace.channel("zd")
    on = (xd * trace.channel("rel_vel")) > 0
    assert np.array_equal(trace.channel("i_cmd") == 2.0, on)


def _abcc_current(*overrides: str) -> np.ndarray:
    config = load_config(None, ["controller.name=abcc", "excitation.duration_s=10", *overrides])
    return simulate_trace(config).channel("i_cmd")


def test_abcc_current_falls_no_faster_than_its_release_rate_while_not_backed_off() -> None:
    # Back-off pushed out of reach and the passive gate off: only the release limit
    # shapes the fall.
    off = ("controller.backoff_start_hz=90", "controller.backoff_end_hz=100")
    current = _abcc_current(*off, "controller.passive_gate=false")
    step = np.diff(current)
    assert step.min() >= -12.0 * 1e-3 - 1e-12
    assert step.max() > 0.5  # it still rises at once
    free = _abcc_current(*off, "controller.passive_gate=false", "controller.release_rate_a_s=0")
    assert np.diff(free).min() < -0.5  # without the limit it drops in one tick


def test_abcc_release_limit_opens_up_as_it_backs_off() -> None:
    p = controller_params(load_config(None, []))
    state = np.zeros(controller_state_size(p))
    assert _release_limit(p, state, 2.0, 1.0) == 2.0
    assert _release_limit(p, state, 0.0, 1.0) == pytest.approx(2.0 - 0.012)
    assert _release_limit(p, state, 0.0, 0.5) == pytest.approx(2.0 - 0.012 - 0.012 - 0.05)
    assert _release_limit(p, state, 1.95, 1.0) == 1.95  # rising is never held back


def test_abcc_forgets_its_held_current_while_the_watchdog_holds_zero() -> None:
    # Without this, a re-armed abcc would resume near the current it held before a
    # stale-data trip (falling only 12 mA per tick), whatever the law now asks for.
    config = load_config(None, [])
    cp = controller_params(config)
    ctrl = np.zeros(controller_state_size(cp))
    ctrl[HELD_CURRENT] = 2.0
    wp, wd = watchdog_params(config.watchdog), new_watchdog_state()
    ep, es = estimator_params(config.estimator, 0.001), new_estimator_state()
    est, rec = np.zeros(ESTIMATE_SIZE), np.zeros(RECORD_SIZE)
    nan = float("nan")
    for tick in range(1, 7):  # no sample for 6 ms: stale at 5 ms
        current = control_tick(
            TickParams(ep, cp, wp),
            TickState(es, ctrl, wd),
            TickInputs(False, tick * 0.001, nan, nan, nan, False, False),
            TickOutputs(est, rec),
        )
    assert is_latched(wd) and current == 0.0
    assert ctrl[HELD_CURRENT] == 0.0
