"""The one context-manager base (hal.resource.Resource) and who uses it."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from hal.resource import Resource

ROOT = Path(__file__).resolve().parents[2]


class _Link(Resource):
    def __init__(self) -> None:
        self.events: list[str] = []

    def open(self) -> None:
        self.events.append("open")

    def close(self) -> None:
        self.events.append("close")


def test_with_opens_once_and_closes_on_a_normal_end() -> None:
    with _Link() as link:
        assert link.events == ["open"]
    assert link.events == ["open", "close"]


@pytest.mark.parametrize("error", [RuntimeError("boom"), KeyboardInterrupt()])
def test_an_exception_closes_and_is_not_swallowed(error: BaseException) -> None:
    link = _Link()
    with pytest.raises(type(error)), link:
        raise error
    assert link.events == ["open", "close"]


def test_no_class_outside_the_base_writes_its_own_exit() -> None:
    # Protocols only declare the methods; every implementation inherits them.
    own = []
    for top in ("seatctl", "drivers", "hal"):
        for path in sorted((ROOT / top).rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
                if not isinstance(node, ast.ClassDef):
                    continue
                is_protocol = any(ast.unparse(b).endswith("Protocol") for b in node.bases)
                methods = {f.name for f in node.body if isinstance(f, ast.FunctionDef)}
                if "__exit__" in methods and not is_protocol:
                    own.append(f"{path.relative_to(ROOT)}:{node.name}")
    assert own == ["hal/resource.py:Resource"]


def test_the_users_are_resources() -> None:
    from hal import Backend
    from seatctl.runtime.recorder import Recorder
    from seatctl.runtime.sdnotify import SdNotifier
    from seatctl.studies.calibrate_delay import DaemonRunner, SimulatorRunner
    from seatctl.studies.executors import DaskExecutor, LocalExecutor

    for cls in (Backend, LocalExecutor, DaskExecutor, SdNotifier, Recorder, SimulatorRunner):
        assert issubclass(cls, Resource)
    assert issubclass(DaemonRunner, Resource)
