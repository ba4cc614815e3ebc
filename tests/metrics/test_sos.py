"""The scipy-free second-order-section filter against ``scipy.signal.sosfilt``."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from seatctl.metrics.sos import sosfilt
from seatctl.metrics.weighting import wk_sos


@pytest.mark.parametrize("fs_hz", [200.0, 1000.0, 10000.0])
def test_wk_cascade_output_equals_scipy_sosfilt(fs_hz: float) -> None:
    # White noise plus a slow offset sine: both the broadband path and the near-DC
    # high-pass, whose poles sit closest to z = 1, are exercised.
    n = 60_000
    rng = np.random.default_rng(5)
    t = np.arange(n) / fs_hz
    x = rng.standard_normal(n) + 3.0 * np.sin(2 * np.pi * 0.3 * t) + 1.0
    sos = wk_sos(fs_hz)
    np.testing.assert_allclose(sosfilt(sos, x), signal.sosfilt(sos, x), rtol=0, atol=1e-12)


def test_butterworth_sections_designed_by_scipy_filter_identically() -> None:
    # Sections the code under test did not design: an 8th-order band-pass.
    sos = signal.butter(8, [2.0, 40.0], btype="bandpass", fs=1000.0, output="sos")
    x = np.random.default_rng(6).standard_normal(20_000)
    np.testing.assert_allclose(sosfilt(sos, x), signal.sosfilt(sos, x), rtol=0, atol=1e-12)


def test_impulse_response_of_one_section_is_its_closed_form() -> None:
    # 1 / (1 - 2 r cos(w) z^-1 + r^2 z^-2) has impulse response r^k sin((k+1) w) / sin(w).
    r, w = 0.97, 0.3
    sos = np.array([[1.0, 0.0, 0.0, 1.0, -2.0 * r * np.cos(w), r * r]])
    x = np.zeros(400)
    x[0] = 1.0
    k = np.arange(400)
    expected = r**k * np.sin((k + 1) * w) / np.sin(w)
    np.testing.assert_allclose(sosfilt(sos, x), expected, rtol=0, atol=1e-12)


def test_input_is_not_modified_and_empty_input_gives_empty_output() -> None:
    x = np.arange(10.0)
    before = x.copy()
    sosfilt(wk_sos(1000.0), x)
    np.testing.assert_array_equal(x, before)
    assert sosfilt(wk_sos(1000.0), np.array([])).shape == (0,)


@pytest.mark.parametrize(
    ("sos", "x", "match"),
    [
        (np.ones((2, 5)), np.zeros(4), "shape"),
        (np.array([[1.0, 0.0, 0.0, 2.0, 0.0, 0.0]]), np.zeros(4), "a0 == 1"),
        (np.array([[1.0, 0.0, 0.0, 1.0, 0.0, 0.0]]), np.zeros((2, 2)), "one-dimensional"),
    ],
)
def test_malformed_sections_or_input_are_refused(
    sos: np.ndarray, x: np.ndarray, match: str
) -> None:
    with pytest.raises(ValueError, match=match):
        sosfilt(sos, x)
