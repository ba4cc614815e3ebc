"""Force ratios from the scissor geometry (paper eq. 2-3, Table 1)."""

import math

import pytest

from seatctl.config import GeometryConfig
from seatctl.kernels.model.geometry import force_ratios


def test_force_ratios_match_table_1_geometry() -> None:
    ratios = force_ratios(GeometryConfig())
    assert ratios.r_s == pytest.approx(0.42577, abs=5e-5)
    assert ratios.r_d == pytest.approx(0.82815, abs=5e-5)


def test_vertical_stiffness_gives_the_papers_resonance_near_2_hz() -> None:
    r_s = force_ratios(GeometryConfig()).r_s
    k_vertical = r_s**2 * 68.9e3
    assert k_vertical == pytest.approx(12.49e3, rel=2e-3)
    assert math.sqrt(k_vertical / 60.0) / (2 * math.pi) == pytest.approx(2.30, abs=0.01)
    assert math.sqrt(k_vertical / 80.0) / (2 * math.pi) == pytest.approx(1.99, abs=0.01)
