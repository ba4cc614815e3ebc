"""Wk weighting against ISO 2631-1:1997 Table 3, analog and as a 1 kHz digital filter."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from seatctl.metrics.weighting import apply_wk, wk_analog_sections, wk_magnitude, wk_sos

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


def _scipy_designed_sos(fs_hz: float) -> np.ndarray:
    """Wk sections with the bilinear ones designed by scipy.signal, as the code used to."""
    rows = []
    for section, row in zip(wk_analog_sections(), wk_sos(fs_hz), strict=True):
        if section.matched or section.corner_hz >= 0.25 * fs_hz:
            rows.append(row)  # magnitude-matched: never went through scipy.signal
            continue
        wc = 2.0 * np.pi * section.corner_hz
        k = wc / np.tan(wc / (2.0 * fs_hz))
        bz, az = signal.bilinear(section.b, section.a, fs=k / 2.0)
        rows.append(np.concatenate([bz / az[0], az / az[0]]))
    return np.array(rows)


@pytest.mark.parametrize("fs_hz", [100.0, 500.0, 1000.0, 2000.0, 10000.0, 44100.0])
def test_closed_form_bilinear_equals_scipy_signal_bilinear(fs_hz: float) -> None:
    np.testing.assert_allclose(wk_sos(fs_hz), _scipy_designed_sos(fs_hz), rtol=0, atol=1e-10)


def test_every_section_is_prewarped_at_its_corner() -> None:
    # Independent of any design routine: each bilinear section's digital response at its
    # corner equals the analog section's there (that is what pre-warping means).
    fs = 1000.0
    for section, row in zip(wk_analog_sections(), wk_sos(fs), strict=True):
        if section.matched:
            continue
        _, h = signal.sosfreqz(row[None, :], worN=[section.corner_hz], fs=fs)
        s = 2j * np.pi * section.corner_hz
        analog = np.polyval(section.b, s) / np.polyval(section.a, s)
        # 1e-9: the 0.4 Hz high-pass evaluated at its corner loses digits to its poles,
        # which sit within 0.2 % of z = 1.
        assert abs(h[0] - analog) < 1e-9 * abs(analog), section.name


def test_digital_filter_at_1khz_matches_table_3_within_a_quarter_per_cent() -> None:
    _, h = signal.sosfreqz(wk_sos(1000.0), worN=FREQS, fs=1000.0)
    deviation = np.abs(h) / TABLE - 1.0
    # Table 3 rounds to three digits, so 1/418 (0.24 %) is the table's own resolution.
    assert np.max(np.abs(deviation)) < 0.0025


def test_invalid_sample_rate_is_refused() -> None:
    with pytest.raises(ValueError, match="sample rate"):
        wk_sos(0.0)
