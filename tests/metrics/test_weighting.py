"""Wk weighting against ISO 2631-1:1997 Table 3, analog and as a 1 kHz digital filter."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from seatctl.metrics.weighting import apply_wk, wk_magnitude, wk_sos

# ISO 2631-1:1997 Table 3, Wk column, factor × 1000 (as quoted in DESIGN §7).
TABLE_3_WK = {
    0.5: 418,
    1.0: 482,
    2.0: 531,
    4.0: 967,
    5.0: 1039,
    6.3: 1054,
    8.0: 1036,
    10.0: 988,
    16.0: 768,
    20.0: 636,
    31.5: 405,
    80.0: 132,
}
FREQS = np.array(list(TABLE_3_WK))
TABLE = np.array(list(TABLE_3_WK.values())) / 1000.0


def test_analog_magnitude_matches_table_3_within_one_percent() -> None:
    deviation = wk_magnitude(FREQS) / TABLE - 1.0
    assert np.max(np.abs(deviation)) < 0.01


def test_digital_filter_at_1khz_matches_table_3_within_one_percent() -> None:
    _, h = signal.sosfreqz(wk_sos(1000.0), worN=FREQS, fs=1000.0)
    deviation = np.abs(h) / TABLE - 1.0
    assert np.max(np.abs(deviation)) < 0.01


@pytest.mark.parametrize("fs_hz", [500.0, 1000.0, 2000.0, 5000.0])
def test_digital_filter_follows_analog_over_the_iso_band(fs_hz: float) -> None:
    f = np.geomspace(0.5, 80.0, 200)
    _, h = signal.sosfreqz(wk_sos(fs_hz), worN=f, fs=fs_hz)
    limit = 0.01 if fs_hz >= 1000.0 else 0.03
    assert np.max(np.abs(np.abs(h) / wk_magnitude(f) - 1.0)) < limit


def test_digital_filter_is_stable() -> None:
    for fs_hz in (200.0, 1000.0, 10000.0):
        sos = wk_sos(fs_hz)
        poles = np.concatenate([np.roots(row[3:]) for row in sos])
        assert np.all(np.abs(poles) < 1.0)


def test_weighted_sine_settles_to_table_gain() -> None:
    fs = 1000.0
    t = np.arange(int(20 * fs)) / fs
    # 4 Hz: Table 3 gives 0.967; the last 10 s are far past the 0.4 Hz high-pass transient.
    out = apply_wk(2.0 * np.sin(2 * np.pi * 4.0 * t), fs)[int(10 * fs) :]
    assert np.max(np.abs(out)) == pytest.approx(2.0 * 0.967, rel=0.01)


def test_invalid_sample_rate_is_refused() -> None:
    with pytest.raises(ValueError, match="sample rate"):
        wk_sos(0.0)
