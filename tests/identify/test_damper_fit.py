"""Fitting the MR damper's tanh model (seatctl/identify/damper_fit.py)."""

from __future__ import annotations

import numpy as np
import pytest
from identify_helpers import synthetic_damper_tests

from seatctl.config import DamperConfig
from seatctl.errors import UsageError
from seatctl.identify.damper_fit import PARAM_NAMES, fit_damper, nrmse, split_holdout
from seatctl.identify.datasets import ForceTest
from seatctl.kernels.model.damper import damper_force_array, damper_params

DEFAULTS = damper_params(DamperConfig())

#: The provided dataset's 1 Hz and 0.25 Hz tests are fitted; these are held out.
HOLD_OUT_ALL_BUT_1HZ_025HZ = ("2mm5Hz*", "5mm3Hz*", "25mm0x1Hz*", "25mm0x5Hz*")


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_recovers_default_parameters_from_a_random_start(seed: int) -> None:
    tests = synthetic_damper_tests(DEFAULTS, seed=seed)
    fit = fit_damper(tests, n_starts=1, seed=seed, include_guess=False)
    for name in PARAM_NAMES:
        true = getattr(DEFAULTS, name)
        assert getattr(fit.params, name) == pytest.approx(true, rel=0.05), name
    # With 0.5 % noise the best possible NRMSE is 0.5 %.
    assert fit.max_nrmse == pytest.approx(0.005, rel=0.1)


def test_all_starts_reach_the_same_optimum_on_synthetic_data() -> None:
    fit = fit_damper(synthetic_damper_tests(DEFAULTS, seed=4), n_starts=4, seed=4)
    assert fit.n_starts_agreeing == 4


def test_nrmse_is_rms_error_over_peak_to_peak() -> None:
    measured = np.array([0.0, 10.0, 0.0, -10.0])
    assert nrmse(measured + 1.0, measured) == pytest.approx(1.0 / 20.0)


def test_hold_out_patterns_split_by_file_name() -> None:
    tests = synthetic_damper_tests(DEFAULTS)
    fit_part, held = split_holdout(tests, ["*_2A"])
    assert {t.name for t in held} == {t.name for t in tests if t.name.endswith("_2A")}
    assert len(fit_part) + len(held) == len(tests)
    with pytest.raises(UsageError, match="matches none"):
        split_holdout(tests, ["nothing*"])
    with pytest.raises(UsageError, match="no test to fit"):
        split_holdout(tests, ["*"])


def test_single_current_level_fits_totals_and_says_so() -> None:
    tests = [t for t in synthetic_damper_tests(DEFAULTS) if t.nominal_current_a == 1.0]
    fit = fit_damper(tests, n_starts=2)
    assert fit.params.k1 == 0.0 and fit.params.k2 == 0.0
    assert any("cannot be identified" in note for note in fit.notes)
    # b1 and b2 now carry the damper at 1 A: k1 I + b1 and k2 I + b2.
    assert fit.params.b1 == pytest.approx(DEFAULTS.b1 + DEFAULTS.k1, rel=0.05)
    assert fit.params.b2 == pytest.approx(DEFAULTS.b2 + DEFAULTS.k2, rel=0.05)


def test_saturating_current_model_recovers_saturation() -> None:
    # Data from a coil that saturates: effective current 1.2 tanh(I / 1.2).
    i_sat = 1.2
    tests = []
    for test in synthetic_damper_tests(DEFAULTS, noise_fraction=0.002):
        clean = damper_force_array(
            i_sat * np.tanh(test.current_a / i_sat), test.x_m, test.v_m_s, DEFAULTS
        )
        tests.append(
            ForceTest(test.name, test.path, test.t_s, test.x_m, test.v_m_s, clean, test.current_a)
        )
    linear = fit_damper(tests, n_starts=2)
    saturating = fit_damper(tests, n_starts=2, current_model="saturating")
    assert saturating.i_sat_a == pytest.approx(i_sat, rel=0.05)
    assert saturating.max_nrmse < 0.2 * linear.max_nrmse


def test_to_config_has_exactly_the_damper_config_keys() -> None:
    fit = fit_damper(synthetic_damper_tests(DEFAULTS), n_starts=1)
    config = fit.to_config()
    assert isinstance(config, DamperConfig)
    assert config.b1 == fit.params.b1 and config.inverse_guard == fit.params.guard


def test_real_data_fit_on_all_files_meets_the_nrmse_targets(real_tests: list) -> None:
    fit = fit_damper(real_tests, n_starts=2)
    assert len(fit.nrmse) == 30
    assert fit.median_nrmse <= 0.08
    assert fit.max_nrmse <= 0.15
    # The dataset's damper, not the paper's: a steep tanh (v in mm/s) and a small k.
    assert fit.params.alpha3 > 30.0
    assert fit.n_starts_agreeing == 2


def test_real_data_fit_on_1hz_and_025hz_predicts_the_rest(real_tests: list) -> None:
    fit = fit_damper(real_tests, holdout=HOLD_OUT_ALL_BUT_1HZ_025HZ, n_starts=2)
    assert sorted(fit.nrmse) == sorted(
        t.name for t in real_tests if t.name.startswith(("10mm1Hz", "25mm0x25Hz"))
    )
    assert len(fit.holdout_nrmse) == 20
    assert fit.holdout_median_nrmse <= 0.09
