"""State estimator against closed forms (docs/design.md 4.6)."""

import numpy as np
import pytest

from seatctl.config import EstimatorConfig, load_config
from seatctl.kernels.control.estimator import (
    EST_QD,
    EST_XD,
    EST_ZD,
    ESTIMATE_SIZE,
    estimator_params,
    estimator_step,
    new_estimator_state,
)
from seatctl.kernels.simulation import simulate_trace

FS = 1000.0


def _fit_sine(t: np.ndarray, y: np.ndarray, w: float) -> complex:
    basis = np.column_stack([np.sin(w * t), np.cos(w * t), np.ones_like(t)])
    (a, b, _), *_ = np.linalg.lstsq(basis, y, rcond=None)
    return complex(a, b)  # y = Im-free phasor: a sin + b cos


def test_velocities_at_2_hz_within_2_percent_and_5_degrees() -> None:
    w = 2 * np.pi * 2.0
    t = np.arange(0, 60.0, 1 / FS)
    x_amp, z_amp, phase = 0.006, 0.008, 0.7
    x = x_amp * np.sin(w * t + phase)
    z = z_amp * np.sin(w * t)
    acc_seat, acc_base, q = -w * w * x, -w * w * z, x - z
    p = estimator_params(EstimatorConfig(), 1 / FS)
    state, est = new_estimator_state(), np.zeros(ESTIMATE_SIZE)
    out = np.zeros((len(t), 3))
    for k in range(len(t)):
        estimator_step(p, state, acc_seat[k], acc_base[k], q[k], est)
        out[k] = est[EST_XD], est[EST_ZD], est[EST_QD]
    keep = t > 40.0  # the 0.1 Hz DC blocks have settled
    truths = (np.gradient(x, 1 / FS), np.gradient(z, 1 / FS), np.gradient(q, 1 / FS))
    for col, truth in enumerate(truths):
        got = _fit_sine(t[keep], out[keep, col], w)
        want = _fit_sine(t[keep], truth[keep], w)
        assert abs(got) / abs(want) == pytest.approx(1.0, abs=0.02)
        phase_error_deg = np.degrees(np.angle(got / want))
        assert abs(phase_error_deg) < 5.0


def test_accelerometer_bias_keeps_displacement_estimates_within_5mm_over_10_minutes() -> None:
    def estimate(bias: float) -> np.ndarray:
        config = load_config(
            None,
            [
                "controller.name=passive",
                "excitation.duration_s=600",
                f"sensors.bias_acc_seat_m_s2={bias}",
                f"sensors.bias_acc_base_m_s2={bias}",
            ],
        )
        trace = simulate_trace(config)
        return trace.channel("est_x")

    biased = estimate(0.05)
    clean = estimate(0.0)
    # What the bias does to the displacement estimate over 10 minutes.
    assert np.abs(biased - clean).max() < 0.005
    # And the estimate itself stays bounded, without drift, against the seat's true motion.
    config = load_config(
        None,
        ["controller.name=passive", "excitation.duration_s=600", "sensors.bias_acc_seat_m_s2=0.05"],
    )
    trace = simulate_trace(config)
    x_true = trace.channel("rel_disp") + trace.channel("z")
    error = trace.channel("est_x") - x_true
    assert np.abs(error[-60000:]).max() < 0.008
    assert abs(error[-60000:].mean()) < 0.001


def test_bilinear_biquad_matches_scipy() -> None:
    from scipy import signal

    from seatctl.kernels.control.estimator import bilinear_biquad

    num, den = (0.3, 2.0, 5.0), (1.0, 1.5, 40.0)
    b, a = bilinear_biquad(num, den, 1000.0)
    b_ref, a_ref = signal.bilinear(num, den, 1000.0)
    assert b == pytest.approx(b_ref, rel=1e-12, abs=1e-15)
    assert a == pytest.approx(a_ref, rel=1e-12, abs=1e-15)
