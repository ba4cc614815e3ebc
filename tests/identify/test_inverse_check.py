"""Forward -> inverse -> forward round trip of the damper (seatctl/identify/inverse_check.py)."""

from __future__ import annotations

import numpy as np
import pytest

from seatctl.config import DamperConfig
from seatctl.identify.inverse_check import check_inverse, current_profile
from seatctl.kernels.model.damper import damper_params

DEFAULTS = damper_params(DamperConfig())


def test_round_trip_recovers_current_and_force_outside_the_guard() -> None:
    result = check_inverse(DEFAULTS)
    assert result.current_max_error_outside_guard_a < 1e-9
    assert result.force_max_error_n < 1e-6
    assert result.n_samples == 10001


def test_guard_band_time_and_its_force_cost_are_bounded() -> None:
    # A wide guard: inside it the inverse returns 0 A, so the force error there is at
    # most |dF/dI| x I < guard x i_max (the force is linear in current).
    guard = 200.0
    result = check_inverse(DEFAULTS._replace(guard=guard), i_max_a=2.0)
    assert 0.0 < result.guard_fraction < 0.2
    assert result.current_max_error_outside_guard_a < 1e-9
    assert result.current_max_error_a > 0.1
    assert result.force_max_error_n <= guard * 2.0


def test_velocity_noise_shows_up_as_current_error() -> None:
    clean = check_inverse(DEFAULTS)
    noisy = check_inverse(DEFAULTS, velocity_noise_m_s=0.005, seed=3)
    assert noisy.current_rms_error_a > 1e3 * max(clean.current_rms_error_a, 1e-15)
    assert noisy.force_rms_error_n > 0.0


def test_current_profile_is_a_triangle_between_zero_and_i_max() -> None:
    t = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    assert current_profile(t, 2.0, 4.0) == pytest.approx([0.0, 1.0, 2.0, 1.0, 0.0])
