"""The transform at chosen frequencies against numpy's FFT and against a direct sum."""

from __future__ import annotations

import numpy as np
import pytest

from seatctl.metrics.dtft import dtft


def test_values_on_an_fft_grid_are_the_zero_padded_fft() -> None:
    x = np.random.default_rng(11).standard_normal(310_001)
    n_fft = 1 << 19
    bins = np.array([0, 1, 250, 40_000, n_fft // 2])
    expected = np.fft.rfft(x, n=n_fft)[bins]
    got = dtft(x, bins * 1000.0 / n_fft, 1000.0)
    scale = np.sum(np.abs(x))
    np.testing.assert_allclose(got / scale, expected / scale, rtol=0, atol=1e-12)


@pytest.mark.parametrize("f_hz", [0.5003, 2.4999186, 79.91])
def test_values_between_bins_are_the_direct_sum(f_hz: float) -> None:
    x = np.random.default_rng(12).standard_normal(50_000)
    m = np.arange(x.size)
    # The phase reduced to one cycle in integer-exact steps, so numpy's exp is exact too.
    phase = -2.0 * np.pi * np.mod(m * (f_hz / 1000.0), 1.0)
    expected = np.sum(x * np.exp(1j * phase))
    got = dtft(x, [f_hz], 1000.0)[0]
    assert abs(got - expected) <= 1e-12 * np.sum(np.abs(x))


def test_refuses_a_two_dimensional_record() -> None:
    with pytest.raises(ValueError, match="one-dimensional"):
        dtft(np.zeros((2, 3)), [1.0], 1000.0)
