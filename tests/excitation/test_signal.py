"""Kinematic helpers of :mod:`seatctl.excitation.signal`: the fast FFT length."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import fft

from seatctl.excitation.iso7096 import band_rms
from seatctl.excitation.signal import fast_fft_len


def test_fast_fft_len_is_scipys_next_fast_len_for_real_transforms() -> None:
    for n in [*range(1, 3000), 10001, 60001, 300001, 310001, 1800001, 2**20 + 1]:
        assert fast_fft_len(n) == fft.next_fast_len(n, real=True), n


def test_fast_fft_len_refuses_an_empty_length() -> None:
    with pytest.raises(ValueError, match="at least 1"):
        fast_fft_len(0)


@pytest.mark.parametrize("n", [10001, 60001, 4096])
def test_padded_band_rms_is_the_plain_rms_over_the_whole_band(n: int) -> None:
    x = np.random.default_rng(n).standard_normal(n)
    # The top edge above Nyquist: rfftfreq's last bin may round a hair above 500 Hz.
    assert band_rms(x, 0.001, 0.0, 1e3) == pytest.approx(np.sqrt(np.mean(x**2)), rel=1e-12)


def test_padded_band_rms_of_a_sine_inside_the_band_is_its_rms() -> None:
    # 3.3 Hz over 60.001 s is not on the record's own FFT grid, so the padding matters.
    t = np.arange(60001) * 0.001
    x = 1.5 * np.sin(2 * np.pi * 3.3 * t) + 0.2 * np.sin(2 * np.pi * 40.0 * t)
    assert band_rms(x, 0.001, 0.89, 11.22) == pytest.approx(1.5 / np.sqrt(2), rel=1e-3)
