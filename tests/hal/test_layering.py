"""Contract for the import linter: hal imports nothing of ours, drivers import hal only.

The one exception docs/design.md §2 allows is the sim driver's plant model
(``seatctl.kernels.model``), whose kernels the simulated seat steps. Every ``import``
statement counts, at any depth of a module (a function-level import is an arrow too).
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

from hal import backend_class
from hal.registry import BUILTIN_BACKENDS, backend_settings

REPO = Path(__file__).resolve().parents[2]
#: module (dotted, relative to the repository) -> the seatctl packages it may import.
ALLOWED_SEATCTL = {"drivers.sim": ("seatctl.kernels.model",)}


def _imports(path: Path) -> list[str]:
    tree = ast.parse(path.read_text(), str(path))
    names: list[str] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.extend(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.append(node.module)
    return names


def _modules(package: str) -> list[tuple[str, Path]]:
    root = REPO / package
    return [
        (".".join(p.relative_to(REPO).with_suffix("").parts), p) for p in sorted(root.rglob("*.py"))
    ]


def _top(name: str) -> str:
    return name.partition(".")[0]


@pytest.mark.parametrize(("module", "path"), _modules("hal"))
def test_hal_imports_neither_drivers_nor_seatctl(module: str, path: Path) -> None:
    wrong = [n for n in _imports(path) if _top(n) in ("drivers", "seatctl")]
    assert not wrong, f"{module} imports {wrong}"


@pytest.mark.parametrize(("module", "path"), _modules("drivers"))
def test_drivers_import_no_seatctl_module_but_the_sim_model(module: str, path: Path) -> None:
    allowed = ALLOWED_SEATCTL.get(module, ())
    wrong = [
        n
        for n in _imports(path)
        if _top(n) == "seatctl" and not any(n == a or n.startswith(a + ".") for a in allowed)
    ]
    assert not wrong, f"{module} imports {wrong}"


def test_the_contract_catches_a_function_level_import(tmp_path: Path) -> None:
    bad = tmp_path / "bad.py"
    bad.write_text("def f() -> None:\n    from seatctl.config import Config\n")
    assert _imports(bad) == ["seatctl.config"]


@pytest.mark.parametrize("name", sorted(BUILTIN_BACKENDS))
def test_the_registry_lists_the_settings_each_backend_class_declares(name: str) -> None:
    assert dict(backend_settings(name)) == dict(backend_class(name).settings)


def test_composing_the_config_imports_no_transport_library() -> None:
    code = (
        "import sys; from seatctl.config import load_config; load_config(None, []);"
        "print(sorted(m for m in ('can', 'cantools', 'serial', 'drivers.can') if m in sys.modules))"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True
    )
    assert done.stdout.strip() == "[]", done.stdout
