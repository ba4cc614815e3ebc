"""Fixtures of the driver tests."""

from __future__ import annotations

import pytest
from drivers_support import TRANSPORTS


@pytest.fixture(params=TRANSPORTS)
def transport(request: pytest.FixtureRequest) -> str:
    """Each of the three transports in turn."""
    return str(request.param)
