"""The bound's kernels against the plant, the Wk filter and finite differences."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from seatctl.config import load_config
from seatctl.excitation import make_excitation
from seatctl.kernels.model.plant import (
    command_history_size,
    plant_params,
    plant_step,
    seat_acceleration,
    suspension_force,
)
from seatctl.metrics.weighting import apply_wk, wk_sos
from seatctl.studies.plan_adjoint import (
    force_partials,
    forward_pass,
    sos_filter,
    sos_filter_transposed,
)

#: Plant variants whose index rules and state layouts differ: whole and fractional
#: delays, with and without the coil lag, no delay at all.
PLANTS = [
    [],
    ["plant.delay_s=0.0405"],
    ["plant.current_lag_s=0"],
    ["plant.current_lag_s=0", "plant.delay_s=0.0023"],
    ["plant.delay_s=0"],
]


def test_forward_pass_reproduces_the_plant_kernel_bit_for_bit() -> None:
    for overrides in PLANTS:
        config = load_config(None, ["excitation.duration_s=2", *overrides])
        motion = make_excitation(config.excitation, 0.001)
        n = len(motion.t) - 1
        p = plant_params(config.plant, 0.001)
        command = np.random.default_rng(3).uniform(0.0, 2.0, n)
        stages = np.empty((n, p.substeps, 4, 3))
        acc = np.empty(n)
        forward_pass(command, motion.zdd, p, stages, acc)
        plant, history = np.zeros(3), np.zeros(command_history_size(p))
        for k in range(n):
            assert acc[k] == seat_acceleration(plant, history, k, p), (overrides, k)
            assert stages[k, 0, 0, 0] == plant[0] and stages[k, 0, 0, 1] == plant[1]
            plant_step(plant, history, k, command[k], motion.zdd[k], motion.zdd[k + 1], p)


def test_force_partials_match_central_differences_of_the_plant_force() -> None:
    p = plant_params(load_config(None).plant, 0.001)
    rng = np.random.default_rng(5)
    for q, qd, current in zip(
        rng.uniform(-0.02, 0.02, 50),
        rng.uniform(-0.3, 0.3, 50),
        rng.uniform(0.0, 2.0, 50),
        strict=True,
    ):
        f_q, f_qd, f_i = force_partials(q, qd, current, p)

        fd_q = (suspension_force(q + 1e-7, qd, current, p)
                - suspension_force(q - 1e-7, qd, current, p)) / 2e-7  # fmt: skip
        fd_qd = (suspension_force(q, qd + 1e-6, current, p)
                 - suspension_force(q, qd - 1e-6, current, p)) / 2e-6  # fmt: skip
        fd_i = (suspension_force(q, qd, current + 1e-5, p)
                - suspension_force(q, qd, current - 1e-5, p)) / 2e-5  # fmt: skip
        assert f_q == pytest.approx(fd_q, rel=1e-6, abs=1e-3)
        assert f_qd == pytest.approx(fd_qd, rel=1e-6, abs=1e-3)
        assert f_i == pytest.approx(fd_i, rel=1e-6, abs=1e-6)


def test_sos_filter_is_the_metrics_wk_weighting() -> None:
    x = np.random.default_rng(1).standard_normal(5000)
    out = np.empty_like(x)
    sos_filter(wk_sos(1000.0), x, out)
    # One recursion for both: the bound's objective is the metrics' a_w to the last bit.
    np.testing.assert_array_equal(out, apply_wk(x, 1000.0))
    np.testing.assert_allclose(out, signal.sosfilt(wk_sos(1000.0), x), rtol=0, atol=1e-12)


def test_transposed_filter_is_the_adjoint_of_the_filter() -> None:
    rng = np.random.default_rng(2)
    x, y = rng.standard_normal(3000), rng.standard_normal(3000)
    sos = wk_sos(1000.0)
    lx, lty = np.empty_like(x), np.empty_like(y)
    sos_filter(sos, x, lx)
    sos_filter_transposed(sos, y, lty)
    # <L x, y> = <x, L^T y> for every pair: the definition of the transpose.
    assert float(lx @ y) == pytest.approx(float(x @ lty), rel=1e-11)
    assert math.isfinite(float(lty[0]))
