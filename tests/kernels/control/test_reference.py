"""Reference model against its linear transfer function (docs/design.md 5)."""

import math

import numpy as np
import pytest

from seatctl.config import ControllerConfig
from seatctl.kernels.control.reference import (
    STATE_SIZE,
    reference_advance,
    reference_outputs,
    reference_params,
)

DT = 0.001


@pytest.mark.parametrize("f_hz", [0.5, 1.0, 2.0, 3.0, 5.0, 10.0])
def test_constant_cutoff_response_matches_closed_form_within_2_percent(f_hz: float) -> None:
    config = ControllerConfig()
    p = reference_params(config)
    e1, e2 = p.eps10, p.eps20
    w = 2 * math.pi * f_hz
    amp = 0.001  # |q_r| stays below l1 and n1: the cut-offs stay constant
    n = int(round((30.0 + 20.0 / f_hz) / DT))
    t = np.arange(n) * DT
    z, zd = amp * np.sin(w * t), amp * w * np.cos(w * t)
    state = np.zeros(STATE_SIZE)
    x1r = np.zeros(n)
    for k in range(n):
        x1r[k] = reference_outputs(state, z[k], zd[k], p)[0]
        reference_advance(state, z[k], zd[k], p, DT)
    keep = t > 25.0
    basis = np.column_stack([np.sin(w * t[keep]), np.cos(w * t[keep])])
    coef, *_ = np.linalg.lstsq(basis, x1r[keep], rcond=None)
    measured = math.hypot(*coef) / amp
    s = 1j * w
    expected = abs(e2 * (s + e1) / (s * s + 2 * e2 * s + e1 * e2))
    assert measured == pytest.approx(expected, rel=0.02)
