"""Every public numpydoc ``Parameters`` section names exactly its signature's parameters.

As python-control's docstring test does: walk every module of ``hal``, ``drivers`` and
``seatctl``, and for each public function, method and class (whose ``Parameters`` document
``__init__``) compare the documented names, in order, with the signature's (without
``self``/``cls``; ``*args``/``**kwargs`` documented with their stars). A docstring without
a ``Parameters`` section is not checked: the section is optional, a wrong one is not.
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest
from numpydoc.docscrape import NumpyDocString

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("hal", "drivers", "seatctl")


def _modules() -> Iterator[ModuleType]:
    for name in PACKAGES:
        package = importlib.import_module(name)
        yield package
        for info in pkgutil.walk_packages(package.__path__, prefix=f"{name}."):
            if info.name.endswith("__main__"):
                continue  # running it is its import
            yield importlib.import_module(info.name)


def _unwrap(obj: Any) -> Any:
    # Compiled kernels (numba dispatchers) keep the Python function they compile.
    return getattr(obj, "py_func", obj)


def _public(module: ModuleType) -> Iterator[tuple[str, Callable[..., Any], Callable[..., Any]]]:
    """(qualified name, object holding the docstring, callable with the signature)."""
    for name, obj in vars(module).items():
        obj = _unwrap(obj)
        if name.startswith("_") or getattr(obj, "__module__", None) != module.__name__:
            continue
        if inspect.isfunction(obj):
            yield f"{module.__name__}.{name}", obj, obj
        elif inspect.isclass(obj):
            yield f"{module.__name__}.{name}", obj, obj.__init__
            for attr, member in vars(obj).items():
                if attr.startswith("_"):
                    continue
                if isinstance(member, (staticmethod, classmethod)):
                    member = member.__func__
                member = _unwrap(member)
                if inspect.isfunction(member):
                    yield f"{module.__name__}.{name}.{attr}", member, member


def _documented(doc: str) -> list[str] | None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # unknown section names are not this test's job
        parsed = NumpyDocString(doc)
    params = list(parsed["Parameters"]) + list(parsed["Other Parameters"])
    if not params:
        return None
    names: list[str] = []
    for p in params:
        # "lo, hi" documents two parameters in one entry.
        names += [n.strip() for n in p.name.split(",") if n.strip()]
    return names


def _signature_names(fn: Callable[..., Any]) -> list[str] | None:
    try:
        sig = inspect.signature(fn)
    except (TypeError, ValueError):
        return None
    # Only a method's first parameter is the instance or the class; a function may well
    # take a parameter named cls.
    is_method = "." in getattr(fn, "__qualname__", "").replace("<locals>.", "")
    names = []
    for i, p in enumerate(sig.parameters.values()):
        if i == 0 and is_method and p.name in ("self", "cls"):
            continue
        if p.kind is p.VAR_POSITIONAL:
            names.append(f"*{p.name}")
        elif p.kind is p.VAR_KEYWORD:
            names.append(f"**{p.name}")
        else:
            names.append(p.name)
    return names


def mismatches() -> dict[str, tuple[list[str], list[str]]]:
    """Qualified name -> (documented, signature) for every disagreeing docstring."""
    out: dict[str, tuple[list[str], list[str]]] = {}
    seen: set[int] = set()
    for module in _modules():
        for qualname, holder, fn in _public(module):
            doc = inspect.getdoc(holder) if inspect.isclass(holder) else holder.__doc__
            if not doc or id(holder) in seen:
                continue
            seen.add(id(holder))
            documented = _documented(inspect.cleandoc(doc))
            if documented is None:
                continue
            actual = _signature_names(fn)
            if actual is not None and documented != actual:
                out[qualname] = (documented, actual)
    return out


def test_every_parameters_section_matches_its_signature() -> None:
    wrong = mismatches()
    report = "\n".join(f"{k}: documented {d}, signature {s}" for k, (d, s) in wrong.items())
    assert not wrong, report


def test_the_check_catches_a_wrong_section(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # The test above must be able to fail: a module documenting a parameter it lacks.
    (tmp_path / "docbad.py").write_text(
        'def f(a, *rest, b=1, **kw):\n    """Do.\n\n    Parameters\n    ----------\n'
        "    a\n        A.\n    c\n        Not there.\n    *rest\n        More.\n"
        '    **kw\n        Keywords.\n    """\n',
        encoding="utf-8",
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    module = importlib.import_module("docbad")
    found = {q: (_documented(inspect.cleandoc(h.__doc__ or "")), _signature_names(fn))
             for q, h, fn in _public(module)}  # fmt: skip
    assert found == {"docbad.f": (["a", "c", "*rest", "**kw"], ["a", "*rest", "b", "**kw"])}
