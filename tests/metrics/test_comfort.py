"""ISO 2631-1 metrics against closed forms for sines and against their definitions."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from seatctl.metrics.comfort import (
    crest_factor,
    dominant_frequency_amplitude,
    fw_rms,
    mtvv,
    peak_to_peak,
    rms,
    running_rms,
    spectrum,
    vdv,
)
from seatctl.metrics.weighting import apply_wk, wk_magnitude

FS = 1000.0


def _sine(amplitude: float, f_hz: float, duration_s: float, phase: float = 0.0) -> np.ndarray:
    t = np.arange(round(duration_s * FS)) / FS
    return amplitude * np.sin(2 * np.pi * f_hz * t + phase)


@pytest.mark.parametrize("f_hz", [1.0, 2.0, 5.0, 16.0])
def test_fw_rms_of_sine_is_weighted_amplitude_over_root_two(f_hz: float) -> None:
    amplitude = 1.5
    # 0.4 Hz high-pass: after 10 s its transient has decayed by e^-(2π·0.4·0.707·10) ≈ 1e-8.
    weighted = apply_wk(_sine(amplitude, f_hz, 30.0), FS)[int(10 * FS) :]
    expected = amplitude * float(wk_magnitude(f_hz)) / math.sqrt(2.0)
    assert fw_rms(weighted) == pytest.approx(expected, rel=2e-3)


def test_vdv_of_sine_matches_closed_form() -> None:
    # ∫ (A sin ωt)⁴ dt over whole periods = (3/8) A⁴ T.
    amplitude, duration = 2.0, 7.0
    expected = (3.0 / 8.0) ** 0.25 * amplitude * duration**0.25
    assert vdv(_sine(amplitude, 2.0, duration), FS) == pytest.approx(expected, rel=1e-6)


def test_vdv_of_constant_is_level_times_duration_to_the_quarter() -> None:
    assert vdv(np.full(4000, 0.5), FS) == pytest.approx(0.5 * 4.0**0.25, rel=1e-12)


def test_crest_factor_of_sine_is_root_two() -> None:
    assert crest_factor(_sine(3.0, 2.0, 10.0, phase=0.1)) == pytest.approx(math.sqrt(2), rel=1e-3)


def test_mtvv_of_stationary_sine_equals_its_rms() -> None:
    # Every 1 s window holds whole periods of a 2 Hz sine.
    signal_ = _sine(1.0, 2.0, 10.0)
    assert mtvv(signal_, FS) == pytest.approx(1.0 / math.sqrt(2.0), rel=1e-6)


def test_mtvv_catches_a_one_second_burst() -> None:
    quiet = np.zeros(int(20 * FS))
    quiet[5000:6000] = 2.0
    # One window sits exactly on the burst: r.m.s. 2; the whole record only 2/√20.
    assert mtvv(quiet, FS) == pytest.approx(2.0)
    assert fw_rms(quiet) == pytest.approx(2.0 / math.sqrt(20.0))


def test_running_rms_is_linear_integration_over_the_window() -> None:
    x = np.random.default_rng(3).standard_normal(3000)
    values = running_rms(x, FS, 1.0)
    assert values.size == 2001
    assert values[0] == pytest.approx(math.sqrt(np.mean(x[:1000] ** 2)))
    assert values[-1] == pytest.approx(math.sqrt(np.mean(x[-1000:] ** 2)))


def test_mtvv_of_record_shorter_than_window_is_nan() -> None:
    assert math.isnan(mtvv(np.ones(500), FS, 1.0))


@settings(max_examples=60, deadline=None)
@given(
    windows=st.integers(min_value=1, max_value=6),
    data=st.data(),
)
def test_mtvv_is_never_below_fw_rms_over_whole_windows(windows: int, data: st.DataObject) -> None:
    n = 100  # window of 0.1 s at 1 kHz
    x = data.draw(
        arrays(
            np.float64,
            windows * n,
            elements=st.floats(-50.0, 50.0, allow_nan=False, allow_infinity=False),
        )
    )
    # Disjoint windows average to the whole mean square, so one of them is at least it.
    assert mtvv(x, FS, 0.1) >= fw_rms(x) * (1.0 - 1e-12)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_mtvv_is_not_below_fw_rms_for_weighted_random_and_shock_signals(seed: int) -> None:
    rng = np.random.default_rng(seed)
    x = rng.standard_normal(int(30 * FS))
    x[int(12 * FS) : int(12.3 * FS)] += 20.0 * np.hanning(300)
    weighted = apply_wk(x, FS)[int(2 * FS) :]
    assert mtvv(weighted, FS) >= fw_rms(weighted)


def test_rms_and_peak_to_peak() -> None:
    x = np.array([1.0, -3.0, 2.0, 0.0])
    assert rms(x) == pytest.approx(math.sqrt(14.0 / 4.0))
    assert peak_to_peak(x) == 5.0


@pytest.mark.parametrize("f_hz", [2.0, 2.0371, 7.9])
def test_dominant_frequency_and_amplitude_of_sine_plus_smaller_sine(f_hz: float) -> None:
    x = _sine(1.2, f_hz, 40.0, phase=0.4) + _sine(0.3, 11.0, 40.0)
    freq, amp = dominant_frequency_amplitude(x, FS)
    assert freq == pytest.approx(f_hz, abs=0.1 / 40.0)
    assert amp == pytest.approx(1.2, rel=1e-3)


def test_dominant_frequency_ignores_drift_below_the_iso_band() -> None:
    x = _sine(5.0, 0.1, 60.0) + _sine(0.5, 3.0, 60.0)
    freq, _ = dominant_frequency_amplitude(x, FS)
    assert freq == pytest.approx(3.0, abs=0.01)


def test_spectrum_reads_amplitude_of_bin_centred_sine() -> None:
    freq, amp = spectrum(_sine(0.8, 5.0, 10.0), FS)
    assert freq[1] == pytest.approx(0.1)
    k = int(np.argmax(amp))
    assert freq[k] == pytest.approx(5.0)
    assert amp[k] == pytest.approx(0.8, rel=1e-3)
