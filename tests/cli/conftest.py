"""Fixtures of the command-line tests."""

from __future__ import annotations

import subprocess

import pytest
from run_helpers import child_env, seatctl_command


@pytest.fixture(scope="session")
def warm_caches() -> None:
    """Run the daemon once so numba's on-disk caches are filled before anything is timed."""
    subprocess.run(
        [*seatctl_command(), "run", "--backend", "sim", "--duration", "0.5", "--json"],
        env=child_env(),
        capture_output=True,
        timeout=600,
        check=True,
    )
