"""The metrics set of a record: keys, window, and values from closed forms."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from seatctl.metrics.summary import METRIC_KEYS, Metrics, base_metrics, compute_metrics
from seatctl.metrics.weighting import wk_magnitude

FS = 1000.0
DESIGN_KEYS = (
    "fw_rms", "vdv", "mtvv", "crest", "rms_rd", "acc_pp", "rd_pp", "acc_peak", "seat", "i_mean",
)  # fmt: skip


def _record(duration_s: float = 22.0) -> dict[str, np.ndarray]:
    t = np.arange(round(duration_s * FS)) / FS
    base = 2.0 * np.sin(2 * np.pi * 2.0 * t)
    current = np.where(t < 12.0, 2.0, 0.5)
    return {
        "t": t,
        "acc_base": base,
        "acc_seat": 0.5 * base,
        "rel_disp": 0.004 * np.sin(2 * np.pi * 2.0 * t + 0.3),
        "current": current,
    }


def test_metric_fields_are_the_design_keys_then_window_and_dominant() -> None:
    names = tuple(f.name for f in dataclasses.fields(Metrics))
    assert names[:10] == DESIGN_KEYS == METRIC_KEYS
    assert set(names[10:]) == {"window_start_s", "window_end_s", "dominant_hz", "dominant_amp"}


def test_compute_metrics_of_sines_matches_closed_forms() -> None:
    r = _record()
    m = compute_metrics(
        r["acc_seat"],
        FS,
        acc_base=r["acc_base"],
        rel_disp=r["rel_disp"],
        current=r["current"],
        skip_s=10.0,
    )
    amplitude = 1.0
    a_w = amplitude * float(wk_magnitude(2.0)) / math.sqrt(2)
    assert m.fw_rms == pytest.approx(a_w, rel=2e-3)
    assert m.vdv == pytest.approx((3 / 8) ** 0.25 * math.sqrt(2) * a_w * 12.0**0.25, rel=3e-3)
    assert m.mtvv == pytest.approx(a_w, rel=3e-3)
    assert m.crest == pytest.approx(math.sqrt(2), rel=3e-3)
    assert m.seat == pytest.approx(0.5, rel=1e-9)
    assert m.acc_pp == pytest.approx(2 * amplitude, rel=1e-4)
    assert m.acc_peak == pytest.approx(amplitude, rel=1e-4)
    assert m.rms_rd == pytest.approx(0.004 / math.sqrt(2), rel=1e-4)
    assert m.rd_pp == pytest.approx(0.008, rel=1e-4)
    assert m.i_mean == pytest.approx((2.0 * 2000 + 0.5 * 10000) / 12000)
    assert (m.window_start_s, m.window_end_s) == pytest.approx((10.0, 22.0))
    assert m.dominant_hz == pytest.approx(2.0, abs=0.005)
    assert m.dominant_amp == pytest.approx(amplitude, rel=1e-3)


def test_absent_channels_give_nan() -> None:
    r = _record(6.0)
    m = compute_metrics(r["acc_seat"], FS)
    assert all(math.isnan(getattr(m, k)) for k in ("seat", "rms_rd", "rd_pp", "i_mean"))
    assert math.isfinite(m.fw_rms)


def test_window_is_reported_on_the_record_clock() -> None:
    r = _record(6.0)
    m = compute_metrics(r["acc_seat"], FS, skip_s=2.0, t0_s=100.0)
    assert (m.window_start_s, m.window_end_s) == pytest.approx((102.0, 106.0))


def test_base_metrics_has_the_same_keys_and_describes_the_base() -> None:
    r = _record(12.0)
    m = base_metrics(r["acc_base"], FS, skip_s=4.0)
    d = m.to_dict()
    assert tuple(d)[:10] == DESIGN_KEYS
    assert d["fw_rms"] == pytest.approx(2.0 * float(wk_magnitude(2.0)) / math.sqrt(2), rel=2e-3)
    assert d["acc_peak"] == pytest.approx(2.0, rel=1e-4)
    assert math.isnan(d["seat"])
    # Nothing reports the base's dominant frequency, and it is the costliest metric.
    assert math.isnan(m.dominant_hz) and math.isnan(m.dominant_amp)


def test_skip_beyond_the_record_is_refused() -> None:
    with pytest.raises(ValueError, match="nothing after skipping"):
        compute_metrics(np.zeros(1000), FS, skip_s=1.0)


def test_channel_of_other_length_is_refused() -> None:
    with pytest.raises(ValueError, match="rel_disp"):
        compute_metrics(np.zeros(3000), FS, rel_disp=np.zeros(2999))
