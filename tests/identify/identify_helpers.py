"""Helpers of the identify tests: the provided dataset's location, synthetic tests."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from seatctl.identify.datasets import ForceTest
from seatctl.kernels.model.damper import DamperParams, damper_force_array

#: The provided MR-damper test dataset; CI has shared/ beside the clone.
DATA_DIR = Path(__file__).parents[2] / ".." / "shared" / "data" / "mr-damper-tests"

FIXTURES = Path(__file__).parents[1] / "fixtures"


def synthetic_damper_tests(
    params: DamperParams, *, noise_fraction: float = 0.005, seed: int = 0, dt_s: float = 2e-3
) -> list[ForceTest]:
    """Harmonic tests at 4 strokes x 5 currents from ``params``, with white force noise.

    The noise is ``noise_fraction`` of each test's peak-to-peak force (0.5 %: a good
    load cell on a test machine).
    """
    rng = np.random.default_rng(seed)
    tests = []
    for amp_m, freq_hz in ((0.008, 1.0), (0.008, 2.0), (0.008, 4.0), (0.02, 0.5)):
        for current_a in (0.0, 0.5, 1.0, 1.5, 2.0):
            t = np.arange(0.0, 2.0 / freq_hz, dt_s)
            omega = 2.0 * np.pi * freq_hz
            x = amp_m * np.sin(omega * t)
            v = amp_m * omega * np.cos(omega * t)
            force = damper_force_array(current_a, x, v, params)
            force = force + rng.normal(0.0, noise_fraction * np.ptp(force), t.shape)
            name = f"syn_{amp_m * 1e3:g}mm_{freq_hz:g}Hz_{current_a:g}A"
            tests.append(ForceTest(name, name, t, x, v, force, np.full(t.shape, current_a)))
    return tests
