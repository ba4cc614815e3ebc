"""Fixtures of the command-line tests."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
import structlog
from seatctl_children import warm_kernels


@pytest.fixture(scope="session")
def warm_caches() -> None:
    """Run the daemon once so numba's on-disk caches are filled before anything is timed."""
    warm_kernels()


@pytest.fixture(autouse=True)
def _restore_logging() -> Iterator[None]:
    """Undo the logging set-up of an in-process ``main(["run", ...])``.

    ``seatctl run`` configures structlog for the whole process with the stderr of the
    moment, which under pytest is a capture file closed after the test; later tests that
    log would write into a closed file.
    """
    saved = structlog.get_config()
    yield
    structlog.configure(**saved)
