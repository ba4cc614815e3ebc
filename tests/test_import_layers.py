"""The layering of pyproject.toml's import-linter contracts holds, and an upward import
breaks it (so the check can fail)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
LAYERS_CONTRACT = "seatctl layers: imports only point downward"


def _lint_imports(cwd: Path) -> subprocess.CompletedProcess[str]:
    script = Path(sys.executable).with_name("lint-imports")
    env = {**os.environ, "PYTHONPATH": str(cwd)}
    return subprocess.run(
        [str(script), "--no-cache"],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_every_import_contract_is_kept() -> None:
    done = _lint_imports(REPO)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "0 broken" in done.stdout


def test_a_kernel_importing_a_command_breaks_the_layers_contract(tmp_path: Path) -> None:
    for name in ("seatctl", "hal", "drivers"):
        shutil.copytree(REPO / name, tmp_path / name, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(REPO / "pyproject.toml", tmp_path / "pyproject.toml")
    geometry = tmp_path / "seatctl" / "kernels" / "model" / "geometry.py"
    geometry.write_text(geometry.read_text() + "\nimport seatctl.commands.run  # noqa: E402\n")
    done = _lint_imports(tmp_path)
    assert done.returncode != 0, done.stdout
    assert f"{LAYERS_CONTRACT} BROKEN" in done.stdout
    assert "seatctl.kernels.model.geometry -> seatctl.commands.run" in done.stdout
