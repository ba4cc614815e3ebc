"""Shared helpers of the campaign tests: small specs and the real command line."""

from __future__ import annotations

import subprocess
import sys
from typing import Any


def small_spec(**changes: Any) -> dict[str, Any]:
    """A valid campaign spec of 2 controllers x 2 classes x 2 seeds x 2 masses, 3 s runs."""
    spec: dict[str, Any] = {
        "name": "small",
        "set": {"excitation.duration_s": 3.0, "metrics.skip_s": 0.5},
        "controllers": ["passive", "abcc"],
        "axes": {"excitation": ["em3", "em5"], "seed": [1, 2], "mass": [60, 100]},
        "metrics": ["fw_rms", "vdv", "rms_rd"],
    }
    spec.update(changes)
    return spec


def seatctl(*args: str, timeout: float = 600.0) -> subprocess.CompletedProcess[str]:
    """Run the real command line in a subprocess."""
    return subprocess.run(
        [sys.executable, "-m", "seatctl.cli", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )
