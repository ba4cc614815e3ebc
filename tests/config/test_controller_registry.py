"""The controller names are defined once, in the registry, and everything reads it."""

from __future__ import annotations

import ast
import subprocess
from pathlib import Path

import pytest
from seatctl_children import seatctl_command

from seatctl.config import load_config
from seatctl.config.controllers import CALIBRATABLE, COMPARED, CONTROLLERS, REGISTRY, kind_of
from seatctl.errors import ConfigError

ROOT = Path(__file__).resolve().parents[2]
REGISTRY_FILE = ROOT / "seatctl" / "controllers.py"


def _name_collections(path: Path) -> list[tuple[int, list[str]]]:
    """Tuple, list and set literals in ``path`` holding two or more controller names."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, (ast.Tuple, ast.List, ast.Set)):
            names = [
                e.value
                for e in node.elts
                if isinstance(e, ast.Constant)
                and isinstance(e.value, str)
                and e.value in CONTROLLERS
            ]
            if len(names) >= 2:
                found.append((node.lineno, names))
    return found


def test_no_source_file_but_the_registry_lists_controller_names() -> None:
    sources = [
        p
        for top in ("seatctl", "drivers", "hal")
        for p in sorted((ROOT / top).rglob("*.py"))
        if p != REGISTRY_FILE
    ]
    assert len(sources) > 50  # the walk found the tree
    offenders = {str(p.relative_to(ROOT)): hits for p in sources if (hits := _name_collections(p))}
    assert offenders == {}


def test_the_checker_finds_a_second_list(tmp_path: Path) -> None:
    # The test above must be able to fail: a module defining its own list is caught.
    bad = tmp_path / "bad.py"
    bad.write_text('LAWS = ("passive", "abcc")\n', encoding="utf-8")
    assert _name_collections(bad) == [(1, ["passive", "abcc"])]


def test_kinds_are_unique_and_the_kernels_dispatch_on_them() -> None:
    from seatctl.kernels.control.params import controller_params

    assert len({c.kind for c in REGISTRY}) == len(REGISTRY)
    for name in CONTROLLERS:
        config = load_config(overrides=[f"controller.name={name}"])
        assert controller_params(config).kind == kind_of(name)


def test_config_refuses_an_unknown_controller_naming_the_registry() -> None:
    with pytest.raises(ConfigError) as info:
        load_config(overrides=["controller.name=fuzzy"])
    assert info.value.key == "controller.name"
    message = str(info.value)
    assert "fuzzy" in message
    for name in CONTROLLERS:
        assert name in message


def test_cli_refuses_an_unknown_controller_with_exit_2() -> None:
    done = subprocess.run(
        [*seatctl_command(), "simulate", "--set", "controller.name=fuzzy"],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert done.returncode == 2
    assert "controller.name" in done.stderr
    assert all(name in done.stderr for name in CONTROLLERS)


def test_compare_and_calibrate_delay_read_the_registry() -> None:
    from seatctl.studies.comparison import plan

    config = load_config()
    laws = {name for _, name, _, current in plan(config, quick=True) if current is None}
    assert laws == set(COMPARED)
    assert set(CALIBRATABLE) == {c.name for c in REGISTRY if c.delay_parameter}
