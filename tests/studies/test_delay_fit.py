"""The actuator-delay fit on records whose delay is known in closed form."""

from __future__ import annotations

import numpy as np
import pytest
from caldelay_synth import PERIOD_S, damper_shape, record

from seatctl.errors import SeatctlError
from seatctl.studies.delay_fit import DelayFit, fit_actuator_delay, relative_motion


def _fit(rec: dict[str, np.ndarray]) -> DelayFit:
    shape = damper_shape()
    return fit_actuator_delay(
        rec["acc_seat"],
        rec["acc_base"],
        rec["rel_disp"],
        rec["command_a"],
        PERIOD_S,
        r_d=shape["r_d"],
        alpha3_s_m=shape["alpha3_s_m"],
        k_1_s=shape["k_1_s"],
        skip_s=0.5,
    )


@pytest.mark.parametrize(
    ("delay_s", "lag_s"),
    [(0.010, 0.010), (0.040, 0.010), (0.060, 0.010), (0.020, 0.030), (0.045, 0.0)],
)
def test_fit_recovers_transport_delay_and_lag_of_a_closed_form_record(
    delay_s: float, lag_s: float
) -> None:
    fit = _fit(record(delay_s, lag_s))
    assert fit.delay_s == pytest.approx(delay_s + lag_s, abs=0.001)
    assert fit.transport_delay_s == pytest.approx(delay_s, abs=0.002)
    assert fit.lag_s == pytest.approx(lag_s, abs=0.002)
    assert fit.r2 > 0.9
    for half in fit.half_delays_s:
        assert half == pytest.approx(delay_s + lag_s, abs=0.002)


def test_fit_holds_with_five_times_the_sensor_noise_and_lost_samples() -> None:
    rec = record(0.040, 0.010, noise=5.0)
    rng = np.random.default_rng(7)
    lost = rng.random(len(rec["acc_seat"])) < 0.02  # 2 % stale ticks
    for key in ("acc_seat", "acc_base", "rel_disp"):
        rec[key] = np.where(lost, np.nan, rec[key])
    fit = _fit(rec)
    assert fit.delay_s == pytest.approx(0.050, abs=0.003)
    assert fit.samples < len(rec["acc_seat"])


def test_relative_velocity_blend_matches_the_analytic_derivative() -> None:
    rec = record(0.040, 0.010, noise=0.0)
    q, qd = relative_motion(rec["acc_seat"], rec["acc_base"], rec["rel_disp"], PERIOD_S)
    t = np.arange(len(q)) * PERIOD_S
    w = 2 * np.pi * 2.0
    exact = 0.004 * w * np.cos(w * t) + 0.0008 * 3 * w * np.cos(3 * w * t + 0.4)
    inner = slice(1000, -1000)  # the zero-phase filters' ends
    assert np.max(np.abs(qd[inner] - exact[inner])) < 0.01 * np.max(np.abs(exact))


def test_a_current_that_never_changes_is_refused() -> None:
    rec = record(0.040, 0.010)
    rec["command_a"] = np.full_like(rec["command_a"], 1.0)
    with pytest.raises(SeatctlError, match="never changed"):
        _fit(rec)


def test_a_seat_that_does_not_move_is_refused() -> None:
    rec = record(0.040, 0.010)
    n = len(rec["acc_seat"])
    rng = np.random.default_rng(1)
    # Excitation off: nothing but sensor noise, whatever the current does.
    rec["acc_seat"] = 0.02 * rng.standard_normal(n)
    rec["acc_base"] = 0.02 * rng.standard_normal(n)
    rec["rel_disp"] = 5e-5 * rng.standard_normal(n)
    with pytest.raises(SeatctlError, match="excitation"):
        _fit(rec)


def test_a_too_short_record_is_refused() -> None:
    rec = {k: v[:300] for k, v in record(0.040, 0.010, seconds=1.0).items()}
    with pytest.raises(SeatctlError, match="too short"):
        _fit(rec)
