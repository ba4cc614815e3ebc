"""Seated-mass identification and the passive gate (issue 15, item 3).

The identification is checked against the plant's own mass (an independent number: the
controller never sees it), its actuator pipeline against the plant's actuator, and the
gate's free-seat ratio against the simulated 0 A seat's SEAT value computed by the ISO
2631-1 metrics code (a second implementation of the weighting).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from seatctl.config import load_config
from seatctl.kernels.control import mass_estimate as me
from seatctl.kernels.control import passive_gate as pg
from seatctl.kernels.control.controller import Controller, controller_reset
from seatctl.kernels.control.params import (
    COEF_GATE,
    COEF_MASS,
    COEF_MASS_AT,
    controller_params,
    controller_state_size,
)
from seatctl.kernels.model.plant import (
    actual_current,
    command_history_size,
    plant_params,
    plant_step,
    seat_acceleration,
)
from seatctl.kernels.simulation import simulate, simulate_trace
from seatctl.runtime.loop import run_daemon

#: Bounds wide enough that the projection cannot make an edge mass pass by itself.
WIDE = ("controller.mass_min_kg=30", "controller.mass_max_kg=150")


def _estimate_after(seconds: float, *overrides: str) -> float:
    config = load_config(None, [f"excitation.duration_s={seconds}", *WIDE, *overrides])
    return float(simulate_trace(config).channel("mass_estimate")[-1])


@pytest.mark.parametrize("seed", [2, 3])
@pytest.mark.parametrize("mass_kg", [50, 65, 80, 95, 110])
def test_mass_estimate_is_within_5_percent_after_10_s_of_em3(mass_kg: int, seed: int) -> None:
    # Realistic sensors (the default noise) and the state estimator in the loop; abcc
    # steers the seat with the estimate while it is being formed.
    estimate = _estimate_after(10.0, f"plant.mass_kg={mass_kg}", f"excitation.seed={seed}")
    assert abs(estimate / mass_kg - 1.0) < 0.05


@pytest.mark.parametrize("excitation", ["em1", "em5", "em7", "em9"])
def test_mass_estimate_is_within_5_percent_on_other_roads(excitation: str) -> None:
    # EM5-EM9 at 95 kg are where the gate backs abcc off to 0 A: the estimate must not
    # depend on the law holding the seat stiff.
    estimate = _estimate_after(
        10.0, "plant.mass_kg=95", f"excitation.name={excitation}", "excitation.seed=4"
    )
    assert abs(estimate / 95.0 - 1.0) < 0.05


def test_mass_estimate_holds_its_bounds_when_the_seat_is_outside_them() -> None:
    heavy = _estimate_after(10.0, "plant.mass_kg=140", "controller.mass_max_kg=110")
    light = _estimate_after(10.0, "plant.mass_kg=35", "controller.mass_min_kg=50")
    assert heavy == 110.0
    assert light == 50.0


@pytest.mark.parametrize(
    ("delay_s", "lag_s"), [(0.040, 0.010), (0.0405, 0.010), (0.0237, 0.0), (0.0, 0.004)]
)
def test_believed_current_follows_the_plants_actuator(delay_s: float, lag_s: float) -> None:
    # Random commands through the plant's actuator (RK4, sub-steps, fractional delays) and
    # through the identification's model of it: the same current at every tick.
    config = load_config(None, [f"plant.delay_s={delay_s}", f"plant.current_lag_s={lag_s}"])
    cp = controller_params(config)
    pp = plant_params(config.plant, config.runtime.period_s)
    state = np.zeros(controller_state_size(cp))
    controller_reset(cp, state)
    at = int(cp.coef[COEF_MASS_AT])
    plant, history = np.zeros(3), np.zeros(command_history_size(pp))
    rng = np.random.default_rng(5)
    commands = np.repeat(rng.uniform(0.0, 2.0, 300), 7)  # held a few ticks, then a jump
    worst = 0.0
    for k, command in enumerate(commands):
        me.mass_estimate_step(cp.coef, COEF_MASS, pp, state, at, 0.0, 0.0, 0.0)
        actual = actual_current(plant, history, k, pp)  # the coil at the sample's instant
        worst = max(worst, abs(state[at + me.I_MODEL] - actual))
        me.mass_estimate_command(cp.coef, COEF_MASS, state, at, float(command))
        plant_step(plant, history, k, float(command), 0.0, 0.0, pp)
    # Exact (to the plant's RK4) for whole-tick delays; a fractional one with a lag is
    # averaged over the tick.
    whole = delay_s * 1e3 == round(delay_s * 1e3) or lag_s == 0.0
    assert worst < (1e-6 if whole else 0.05)


def _synthetic_run(mass_kg: float, moving_s: float, still_s: float) -> np.ndarray:
    # The plant itself, driven by a two-tone base and a current that jumps every 50 ms,
    # then at rest with only accelerometer noise; the identification sees the true q, q'.
    # Returns M^ per tick.
    config = load_config(None, [f"plant.mass_kg={mass_kg}"])
    cp = controller_params(config)
    pp = plant_params(config.plant, config.runtime.period_s)
    state = np.zeros(controller_state_size(cp))
    controller_reset(cp, state)
    at = int(cp.coef[COEF_MASS_AT])
    rng = np.random.default_rng(9)
    period_s = config.runtime.period_s
    n_move, n_still = int(moving_s / period_s), int(still_s / period_s)
    out = np.empty(n_move + n_still)
    plant, history = np.zeros(3), np.zeros(command_history_size(pp))
    command = 0.0
    for k in range(n_move + n_still):
        t = k * period_s
        zdd = 3.0 * math.sin(2 * math.pi * 2.1 * t) + 1.5 * math.sin(2 * math.pi * 3.3 * t)
        zdd = zdd if k < n_move else 0.0
        acc = seat_acceleration(plant, history, k, pp) + 0.02 * rng.standard_normal()
        out[k] = me.mass_estimate_step(cp.coef, COEF_MASS, pp, state, at, acc, plant[0], plant[1])
        if k % 50 == 0:
            command = float(rng.uniform(0.0, 2.0))
        me.mass_estimate_command(cp.coef, COEF_MASS, state, at, command)
        plant_step(plant, history, k, command, zdd, zdd, pp)
    return out


def test_mass_estimate_holds_when_the_seat_comes_to_rest() -> None:
    # 20 s of motion, then 200 s (several memory lengths) with only sensor noise: the
    # forgetting would otherwise hand the estimate to the noise.
    m_hat = _synthetic_run(95.0, 20.0, 200.0)
    assert abs(m_hat[19_999] / 95.0 - 1.0) < 0.01
    assert abs(m_hat[-1] / 95.0 - 1.0) < 0.01


def test_mass_estimate_starts_at_its_initial_value_and_reset_returns_there() -> None:
    config = load_config(None, ["controller.mass_init_kg=72", "excitation.duration_s=5"])
    ctrl = Controller(config)
    assert ctrl.mass_estimate_kg() == 72.0
    at = int(ctrl.params.coef[COEF_MASS_AT])
    ctrl.state[at + me.M_HAT] = 101.0
    ctrl.reset()
    assert ctrl.mass_estimate_kg() == 72.0


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.floats(-1e6, 1e6),
            st.floats(-1.0, 1.0),
            st.floats(-1e3, 1e3),
            st.floats(allow_nan=True, allow_infinity=True),
        ),
        min_size=1,
        max_size=400,
    )
)
def test_mass_estimate_stays_finite_and_in_bounds_whatever_it_is_fed(
    samples: list[tuple[float, float, float, float]],
) -> None:
    config = load_config(None, ["controller.mass_forget_s=1"])
    cp = controller_params(config)
    state = np.zeros(controller_state_size(cp))
    controller_reset(cp, state)
    at = int(cp.coef[COEF_MASS_AT])
    coef = cp.coef.copy()
    coef[COEF_MASS + me.C_SETTLE_TICKS] = 0.0  # judge every sample, not only settled ones
    for acc, q, qd, command in samples:
        m_hat = me.mass_estimate_step(coef, COEF_MASS, cp.model, state, at, acc, q, qd)
        me.mass_estimate_command(coef, COEF_MASS, state, at, command)
        assert 50.0 <= m_hat <= 110.0


@pytest.mark.parametrize(
    ("excitation", "mass_kg"), [("em3", 60), ("em5", 110), ("em7", 110), ("em8", 60)]
)
def test_gate_ratio_matches_the_simulated_free_seat(excitation: str, mass_kg: int) -> None:
    # The gate's model 0 A seat, fed the base acceleration of a simulated 0 A run with the
    # true mass, against that run's SEAT value from the metrics code (full Wk, and the
    # plant's RK4 rather than the gate's Euler step).
    config = load_config(
        None,
        [
            "controller.name=passive",
            f"excitation.name={excitation}",
            f"plant.mass_kg={mass_kg}",
            "excitation.seed=6",
            "excitation.duration_s=30",
            "metrics.skip_s=0",
        ],
    )
    run = simulate(config)
    cp = controller_params(load_config(None, ["controller.passive_gate_window_s=600"]))
    state = np.zeros(pg.STATE_SIZE)
    for acc_base in run.trace.channel("acc_base_meas"):
        pg.passive_gate_step(cp.coef, COEF_GATE, cp.model, state, 0, acc_base, float(mass_kg))
    ratio = math.sqrt(state[pg.MS_FREE] / state[pg.MS_BASE])
    assert ratio == pytest.approx(run.metrics.seat, rel=0.03)


def test_gate_backs_abcc_off_to_the_free_seat_only_where_that_rides_better() -> None:
    def current(excitation: str, mass_kg: int) -> float:
        config = load_config(
            None,
            [
                f"excitation.name={excitation}",
                f"plant.mass_kg={mass_kg}",
                "excitation.seed=4",
                "excitation.duration_s=12",
            ],
        )
        return float(simulate_trace(config).channel("i_cmd")[4000:].mean())

    assert current("em7", 110) < 0.05  # the free seat is 25 % better here: 0 A
    assert current("em3", 60) > 1.0  # held seat better: abcc as before


@pytest.mark.parametrize("excitation", ["em3", "em7"])
def test_daemon_on_the_virtual_clock_reports_the_simulators_mass_estimate(
    excitation: str,
) -> None:
    config = load_config(
        None,
        [
            "plant.mass_kg=95",
            f"excitation.name={excitation}",
            "excitation.duration_s=5",
            "runtime.clock=virtual",
        ],
    )
    daemon = run_daemon(config, duration_s=5.0, handle_signals=False)
    offline = simulate_trace(config)
    assert daemon.mass_estimate_kg == offline.mass_estimate_kg
    assert offline.mass_estimate_kg is not None
    assert abs(offline.mass_estimate_kg / 95.0 - 1.0) < 0.05


@pytest.mark.parametrize("name", ["passive", "skyhook"])
def test_laws_without_an_estimate_report_none(name: str) -> None:
    config = load_config(None, [f"controller.name={name}", "excitation.duration_s=3"])
    assert simulate_trace(config).mass_estimate_kg is None


@pytest.mark.parametrize("name", ["abc", "abcc-paper"])
def test_paper_laws_report_their_theta_as_a_mass(name: str) -> None:
    config = load_config(None, [f"controller.name={name}", "excitation.duration_s=5"])
    trace = simulate_trace(config)
    assert trace.mass_estimate_kg == pytest.approx(1.0 / trace.channel("theta_hat")[-1], rel=1e-3)


@pytest.mark.slow
@pytest.mark.parametrize("mass_kg", [95, 110])
def test_abcc_over_every_em_class_is_no_worse_than_the_best_constant_current(
    mass_kg: int,
) -> None:
    # The heavy seat was abcc's weak side (+4.7 % and +7.7 % over EM1-EM9 with 20 s runs,
    # the paper's theta^ at its bound and absolute back-off frequencies).
    from seatctl.studies.comparison import CONSTANT_CURRENTS_A

    def fw_rms(excitation: str, *overrides: str) -> float:
        config = load_config(
            None,
            [
                f"excitation.name={excitation}",
                f"plant.mass_kg={mass_kg}",
                "excitation.seed=7",
                "excitation.duration_s=20",
                *overrides,
            ],
        )
        return simulate(config).metrics.fw_rms

    relative = []
    for excitation in [f"em{i}" for i in range(1, 10)]:
        best = min(
            fw_rms(excitation, "controller.name=passive", f"controller.passive_current_a={i}")
            for i in CONSTANT_CURRENTS_A
        )
        relative.append(fw_rms(excitation) / best - 1.0)
    assert float(np.mean(relative)) <= 0.0
    assert max(relative) < 0.01  # and no single class is given away
