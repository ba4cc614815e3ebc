"""The kernels' step-stability check reaches a fresh ``seatctl`` process before anything opens.

The config engine does not import the kernels; they add the check to it. These run real
processes, where nothing a test imported earlier can have added it instead.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest
from seatctl_children import child_env, seatctl_command

from drivers.sim import APPLIED_LOG_ENV


@pytest.mark.parametrize("command", [["run", "--backend", "sim", "--duration", "1"], ["simulate"]])
def test_a_reference_model_too_fast_for_its_step_exits_2_before_the_amplifier_exists(
    command: list[str], tmp_path: Path
) -> None:
    applied = tmp_path / "amplifier.log"
    done = subprocess.run(
        [*seatctl_command(), *command, "--set", "controller.d1=5000"],
        env=child_env(**{APPLIED_LOG_ENV: str(applied)}),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2, done.stderr
    assert "'controller'" in done.stderr
    assert "reference model" in done.stderr
    assert "RK4" in done.stderr
    # The sim amplifier opens this file when it is constructed: it never was.
    assert not applied.exists()
