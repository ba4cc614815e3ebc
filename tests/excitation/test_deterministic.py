"""Harmonic, sweep and bump against their closed forms (docs/design.md 6)."""

from __future__ import annotations

import numpy as np
import pytest

from seatctl.excitation import BaseMotion, bump, harmonic, sweep

T = 0.001


def assert_derivatives_consistent(m: BaseMotion, rel: float = 1e-4) -> None:
    # Central differences of z and zd reproduce zd and zdd (error ~ (w T)^2 / 6).
    dz = (m.z[2:] - m.z[:-2]) / (2 * T)
    ddz = (m.zd[2:] - m.zd[:-2]) / (2 * T)
    assert np.max(np.abs(dz - m.zd[1:-1])) <= rel * np.max(np.abs(m.zd)) + 1e-12
    assert np.max(np.abs(ddz - m.zdd[1:-1])) <= rel * np.max(np.abs(m.zdd)) + 1e-12


def test_harmonic_is_a_sine_of_the_given_amplitude_and_frequency() -> None:
    m = harmonic(0.008, 2.0, 3.0, T)
    t = np.arange(3001) * T
    np.testing.assert_allclose(m.t, t)
    np.testing.assert_allclose(m.z, 0.008 * np.sin(4 * np.pi * t), atol=1e-15)
    assert m.zdd.max() == pytest.approx(0.008 * (4 * np.pi) ** 2, rel=1e-6)
    assert_derivatives_consistent(m)


def test_sweep_keeps_amplitude_and_moves_frequency_logarithmically() -> None:
    m = sweep(0.008, 0.1, 5.0, 60.0, T)
    assert np.max(np.abs(m.z)) == pytest.approx(0.008, rel=1e-4)
    assert m.z[0] == 0.0
    # Zero crossings of z are half a period apart: the local frequency.
    crossings = np.flatnonzero(np.diff(np.signbit(m.z)))
    mid_t = 0.5 * (m.t[crossings[1:]] + m.t[crossings[:-1]])
    local_hz = 0.5 / np.diff(m.t[crossings])
    expected = 0.1 * (5.0 / 0.1) ** (mid_t / 60.0)
    late = mid_t > 5.0  # early half-periods are seconds long; skip where f changes within one
    np.testing.assert_allclose(local_hz[late], expected[late], rtol=0.02)
    # Velocity amplitude follows A * 2 pi f(t): at the end f = 5 Hz.
    assert np.max(np.abs(m.zd[-1000:])) == pytest.approx(0.008 * 2 * np.pi * 5.0, rel=0.01)
    assert_derivatives_consistent(m, rel=2e-4)


def test_sweep_with_equal_ends_is_the_harmonic() -> None:
    np.testing.assert_allclose(sweep(0.01, 2.0, 2.0, 2.0, T).z, harmonic(0.01, 2.0, 2.0, T).z)


def test_bump_is_zero_outside_its_window_and_peaks_at_height() -> None:
    h, t0, width = 0.010, 1.38, 0.40
    m = bump(h, t0, width, 3.0, T)
    outside = (m.t < t0 - 1e-9) | (m.t > t0 + width + 1e-9)
    for x in (m.z, m.zd, m.zdd):
        assert np.all(x[outside] == 0.0)
    assert m.z.max() == pytest.approx(h, abs=1e-12)
    assert m.t[np.argmax(m.z)] == pytest.approx(t0 + width / 2, abs=T)
    inside = ~outside
    tau = m.t[inside] - t0
    np.testing.assert_allclose(
        m.z[inside], h / 2 * (1 - np.cos(2 * np.pi * tau / width)), atol=1e-15
    )
    dz = np.gradient(m.z, T)
    # At the edges the central difference straddles the acceleration step: error T*step/4.
    edge_error = T * (h / 2) * (2 * np.pi / width) ** 2 / 4
    assert np.max(np.abs(dz - m.zd)[1:-1]) < 1.01 * edge_error
    # zdd steps at the edges (the closed form); compare away from them.
    core = inside & (m.t > t0 + 0.01) & (m.t < t0 + width - 0.01)
    ddz = np.gradient(m.zd, T)
    assert np.max(np.abs(ddz - m.zdd)[core]) < 1e-3 * np.max(np.abs(m.zdd))


def test_base_motion_refuses_unequal_lengths_and_is_read_only() -> None:
    with pytest.raises(ValueError, match="lengths must match"):
        BaseMotion(np.zeros(3), np.zeros(3), np.zeros(2), np.zeros(3), "x", T)
    m = harmonic(0.008, 2.0, 1.0, T)
    with pytest.raises(ValueError):
        m.z[0] = 1.0
    assert m.z.dtype == np.float64
    assert m.duration_s == pytest.approx(1.0)
