"""Fixtures of the identify tests."""

from __future__ import annotations

import pytest
from identify_helpers import DATA_DIR

from seatctl.identify.datasets import ForceTest, load_tests


@pytest.fixture(scope="session")
def real_tests() -> list[ForceTest]:
    """All 30 tests of the provided dataset, or a skip when it is not beside the clone."""
    if not DATA_DIR.is_dir():
        pytest.skip(f"provided MR-damper dataset not found at {DATA_DIR}")
    return load_tests([DATA_DIR])
