"""MR damper tanh model and its inverse (paper eq. 5-8; docs/design.md 4.3)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from seatctl.config import DamperConfig
from seatctl.kernels.model.damper import (
    damper_force,
    damper_force_array,
    damper_params,
    inverse_current,
)

P = damper_params(DamperConfig())


def _cycle(amplitude_m: float = 0.008, frequency_hz: float = 2.0, n: int = 20001):
    t = np.linspace(0.0, 1.0 / frequency_hz, n)
    w = 2 * np.pi * frequency_hz
    return t, amplitude_m * np.sin(w * t), amplitude_m * w * np.cos(w * t)


@pytest.mark.parametrize(("current_a", "peak_n"), [(0.0, 216.1), (2.0, 1151.8)])
def test_peak_force_of_8mm_2hz_cycle_matches_measured_forces(
    current_a: float, peak_n: float
) -> None:
    _, x, v = _cycle()
    assert damper_force_array(current_a, x, v, P).max() == pytest.approx(peak_n, rel=0.01)


def test_force_rises_monotonically_with_current() -> None:
    _, x, v = _cycle()
    peaks = [np.abs(damper_force_array(i, x, v, P)).max() for i in np.linspace(0, 2, 21)]
    assert np.all(np.diff(peaks) > 0)


@pytest.mark.parametrize("current_a", [0.0, 0.5, 1.0, 1.5, 2.0])
def test_energy_dissipated_per_steady_cycle_is_positive(current_a: float) -> None:
    t, x, v = _cycle()
    force = damper_force_array(current_a, x, v, P)
    # Work done on the damper over one cycle: integral of F dx = integral of F v dt.
    work = np.trapezoid(force * v, t)
    assert work > 0.0


def test_array_form_equals_scalar_kernel() -> None:
    _, x, v = _cycle(n=101)
    arr = damper_force_array(0.7, x, v, P)
    assert arr == pytest.approx([damper_force(0.7, a, b, P) for a, b in zip(x, v, strict=True)])


@settings(max_examples=300, deadline=None)
@given(current_a=st.floats(0.0, 2.0), x_d=st.floats(-0.05, 0.05), v_d=st.floats(-0.5, 0.5))
def test_inverse_round_trip_returns_current(current_a: float, x_d: float, v_d: float) -> None:
    n = v_d + P.k * x_d
    denom = P.k1 * np.tanh(P.alpha3 * n) + P.k2 * n
    if abs(denom) < 10 * P.guard:
        return  # inside (or near) the guard band the inverse deliberately answers 0 A
    force = damper_force(current_a, x_d, v_d, P)
    assert inverse_current(force, x_d, v_d, P, 2.0) == pytest.approx(current_a, abs=1e-9)


@settings(max_examples=300, deadline=None)
@given(
    force=st.floats(allow_nan=True, allow_infinity=True),
    x_d=st.floats(-0.1, 0.1),
    v_d=st.floats(-1.0, 1.0),
)
def test_inverse_is_clamped_to_zero_and_i_max(force: float, x_d: float, v_d: float) -> None:
    current = inverse_current(force, x_d, v_d, P, 2.0)
    assert 0.0 <= current <= 2.0


def test_inverse_inside_guard_band_gives_zero() -> None:
    assert inverse_current(500.0, 0.0, 0.0, P, 2.0) == 0.0
