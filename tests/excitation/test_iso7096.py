"""ISO 7096 EM1-EM9 synthesis against the class table of docs/design.md 6."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import integrate
from scipy import signal as sps

from seatctl.excitation.iso7096 import SPECTRAL_CLASSES, iso7096

PERIOD_S = 0.001

# The docs/design.md 6 table, typed in again here so the tests do not read the code's copy:
# name: (hp order, hp Hz, lp order, lp Hz, c, rms target, band top Hz)
TABLE = {
    "em1": (4, 1.5, 4, 2.5, 2.82, 1.71, 11.22),
    "em2": (4, 1.5, 4, 3.0, 2.72, 2.05, 11.22),
    "em3": (4, 1.5, 4, 3.0, 1.93, 1.73, 11.22),
    "em4": (4, 1.5, 4, 3.0, 0.60, 0.96, 11.22),
    "em5": (4, 1.5, 1, 3.5, 1.11, 1.94, 17.78),
    "em6": (2, 6.5, 2, 9.0, 0.79, 1.65, 17.78),
    "em7": (8, 3.0, 8, 3.5, 9.25, 2.36, 11.22),
    "em8": (4, 3.0, 2, 3.0, 1.45, 1.05, 17.78),
    "em9": (4, 3.5, 2, 4.0, 2.10, 1.63, 17.78),
}


def butterworth_power(name: str, f: np.ndarray) -> np.ndarray:
    n_hp, f_hp, n_lp, f_lp, *_ = TABLE[name]
    f = np.asarray(f, dtype=float)
    return (
        1.0 / (1.0 + (f_hp / np.maximum(f, 1e-12)) ** (2 * n_hp)) / (1.0 + (f / f_lp) ** (2 * n_lp))
    )


def level_for_target(name: str) -> float:
    """PSD level that gives the table's r.m.s. over the band with the table's shape."""
    *_, rms, top = TABLE[name]
    area, _ = integrate.quad(lambda f: butterworth_power(name, f), 0.89, top, limit=200)
    return rms**2 / area


def fft_band_rms(x: np.ndarray, lo: float, hi: float) -> float:
    spectrum = np.fft.fft(x)
    f = np.abs(np.fft.fftfreq(x.size, d=PERIOD_S))
    inside = (f >= lo) & (f <= hi)
    return float(np.sqrt(np.sum(np.abs(spectrum[inside]) ** 2)) / x.size)


def test_class_table_matches_design() -> None:
    for name, (n_hp, f_hp, n_lp, f_lp, c, rms, top) in TABLE.items():
        cls = SPECTRAL_CLASSES[name]
        assert (cls.hp_order, cls.hp_hz, cls.lp_order, cls.lp_hz) == (n_hp, f_hp, n_lp, f_lp)
        assert (cls.c, cls.rms_m_s2, cls.band_hz) == (c, rms, (0.89, top))


def test_table_level_and_rms_target_agree_except_em7() -> None:
    # The level implied by the r.m.s. target agrees with the table's c to 1 % for every
    # class but EM7, whose c gives 2.26 m/s^2 against the 2.36 m/s^2 target (the
    # generator follows the r.m.s. target, docs/design.md 6).
    for name, (*_, c, _rms, _top) in TABLE.items():
        ratio = level_for_target(name) / c
        if name == "em7":
            assert ratio == pytest.approx(1.095, abs=0.01)
        else:
            assert ratio == pytest.approx(1.0, abs=0.01), name


@pytest.mark.parametrize("name", sorted(TABLE))
def test_band_rms_of_acceleration_meets_class_target(name: str) -> None:
    *_, rms, top = TABLE[name]
    # 300 s: over 60 s the Welch estimate below scatters by 1.7 % (sd over 100 seeds),
    # which put a 3 % tolerance at 1.8 sigma; over 300 s it is 4 sigma.
    motion = iso7096(name, 300.0, PERIOD_S, seed=7)
    assert fft_band_rms(motion.zdd, 0.89, top) == pytest.approx(rms, rel=0.03)
    # A second estimator: the Welch PSD integrated over the band (leakage at the band
    # edges costs it about a per cent).
    f, psd = sps.welch(motion.zdd, fs=1.0 / PERIOD_S, nperseg=8192)
    inside = (f >= 0.89) & (f <= top)
    assert np.sqrt(np.sum(psd[inside]) * (f[1] - f[0])) == pytest.approx(rms, rel=0.03)


@pytest.mark.parametrize("name", sorted(TABLE))
def test_welch_psd_follows_class_shape(name: str) -> None:
    duration_s, nperseg = 300.0, 8192
    motion = iso7096(name, duration_s, PERIOD_S, seed=11)
    f, psd = sps.welch(motion.zdd, fs=1.0 / PERIOD_S, nperseg=nperseg)
    reference = level_for_target(name) * butterworth_power(name, f)
    # Down to 30 dB below the peak: the passband and the filters' skirts both follow.
    passband = np.flatnonzero(reference >= 1e-3 * reference.max())
    # Welch scatter: K Hann segments at 50 % overlap (variance x1.056) and m adjacent
    # bins per band, Hann-correlated so only about m / 2 are independent. That predicts
    # sigma = 0.06 per band at 300 s, which is what 12 seeds x 9 classes show (no bias
    # above 2 %). Every band must sit within 4.5 sigma (about 27 %).
    per_band = 8
    segments = (motion.zdd.size - nperseg) // (nperseg // 2) + 1
    sigma = np.sqrt(1.056 / segments * 2.0 / per_band)
    bands = [passband[i : i + per_band] for i in range(0, passband.size - per_band + 1, per_band)]
    assert bands, "passband narrower than one band"
    ratios = np.array([psd[b].mean() / reference[b].mean() for b in bands])
    assert np.all(np.abs(ratios - 1.0) < 4.5 * sigma), (ratios, sigma)


def test_same_seed_gives_identical_signal_and_different_seed_differs() -> None:
    a = iso7096("em3", 300.0, PERIOD_S, seed=3)
    b = iso7096("em3", 300.0, PERIOD_S, seed=3)
    c = iso7096("em3", 300.0, PERIOD_S, seed=4)
    np.testing.assert_array_equal(a.zdd, b.zdd)
    np.testing.assert_array_equal(a.z, b.z)
    assert np.max(np.abs(a.zdd - c.zdd)) > 0.5
    # Independent draws: essentially uncorrelated. The sample correlation of two
    # independent records of a band of about 1.5 Hz over T seconds scatters by about
    # 1 / sqrt(3 T): 0.13 over 20 s, 0.033 over the 300 s used here (0.2 is 6 sigma).
    assert abs(np.corrcoef(a.zdd, c.zdd)[0, 1]) < 0.2


def test_em3_displacement_rms_is_about_12_mm_and_does_not_drift() -> None:
    rms_mm = []
    for seed in range(4):
        motion = iso7096("em3", 60.0, PERIOD_S, seed=seed)
        rms_mm.append(1e3 * np.sqrt(np.mean(motion.z**2)))
        # No drift: the mean of the first and the last 10 s both stay near zero.
        ten = int(10.0 / PERIOD_S)
        assert abs(motion.z[:ten].mean()) < 5e-3
        assert abs(motion.z[-ten:].mean()) < 5e-3
    # Expected from the PSD: rms_z^2 = integral of S(f)/(2 pi f)^4 above 0.5 Hz -> 11.7 mm.
    assert 10.0 < np.mean(rms_mm) < 13.5, rms_mm


def test_random_signal_starts_and_ends_at_rest_and_is_consistent() -> None:
    motion = iso7096("em1", 10.0, PERIOD_S, seed=1)
    assert motion.z[0] == pytest.approx(0.0, abs=1e-12)
    assert motion.zd[0] == pytest.approx(0.0, abs=1e-12)
    assert motion.zdd[0] == pytest.approx(0.0, abs=1e-9)
    assert motion.z[-1] == pytest.approx(0.0, abs=1e-9)
    assert motion.zd[-1] == pytest.approx(0.0, abs=1e-9)
    dz = np.gradient(motion.z, PERIOD_S)
    ddz = np.gradient(motion.zd, PERIOD_S)
    zd_scale = np.max(np.abs(motion.zd))
    zdd_scale = np.max(np.abs(motion.zdd))
    assert np.max(np.abs(dz - motion.zd)[1:-1]) < 1e-3 * zd_scale
    assert np.max(np.abs(ddz - motion.zdd)[1:-1]) < 1e-3 * zdd_scale


def test_sample_count_is_round_duration_over_period_plus_one() -> None:
    motion = iso7096("em3", 2.5004, PERIOD_S, seed=0)
    assert motion.n_samples == 2501
    np.testing.assert_allclose(motion.t, np.arange(2501) * PERIOD_S)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["em3", "em7"])
def test_long_record_psd_follows_class_shape_tightly(name: str) -> None:
    # 1800 s: sigma per 8-bin band falls to about 0.025, so bias above ~10 % would show.
    motion = iso7096(name, 1800.0, PERIOD_S, seed=5)
    f, psd = sps.welch(motion.zdd, fs=1.0 / PERIOD_S, nperseg=8192)
    reference = level_for_target(name) * butterworth_power(name, f)
    passband = np.flatnonzero(reference >= 1e-3 * reference.max())
    bands = [passband[i : i + 8] for i in range(0, passband.size - 7, 8)]
    ratios = np.array([psd[b].mean() / reference[b].mean() for b in bands])
    assert np.all(np.abs(ratios - 1.0) < 0.11), ratios
