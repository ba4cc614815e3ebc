"""System identification of the seat's force elements from test-machine data.

``datasets`` reads force tests (CSV with a header, or the provided MR-damper test
dataset's name-encoded text files), ``damper_fit`` and ``spring_fit`` fit the plant's
damper and air-spring laws to them, ``inverse_check`` round-trips a fitted damper through
its inverse, and ``plots`` draws measured against fitted loops. Everything here returns
frozen result objects; printing, JSON and YAML happen in ``seatctl.commands.identify``.
"""

from __future__ import annotations

from seatctl.identify.damper_fit import DamperFit, fit_damper
from seatctl.identify.datasets import ForceTest, load_tests
from seatctl.identify.inverse_check import InverseCheck, check_inverse
from seatctl.identify.spring_fit import SpringFit, fit_spring

__all__ = [
    "DamperFit",
    "ForceTest",
    "InverseCheck",
    "SpringFit",
    "check_inverse",
    "fit_damper",
    "fit_spring",
    "load_tests",
]
