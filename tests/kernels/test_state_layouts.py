"""The kernels' vector layouts: declared once, tiled without overlap or gap, and the only
source of the offsets the kernels index with (seatctl/kernels/layout.py)."""

from __future__ import annotations

import ast
import importlib
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

from seatctl.config import load_config
from seatctl.kernels import jit
from seatctl.kernels.control import (
    base_predictor,
    mass_estimate,
    mpc,
    passive_gate,
    plan_search,
    reference,
)
from seatctl.kernels.control.estimator import ESTIMATE_SIZE, new_estimator_state
from seatctl.kernels.control.mass_estimate import mass_estimate_state_size
from seatctl.kernels.control.params import (
    COEF_GATE_AT,
    COEF_MASS,
    COEF_MASS_AT,
    COEF_MPC,
    COEF_MPC_AT,
    COEF_SIZE,
    RECORD_NAMES,
    RECORD_SIZE,
    RING_START,
    controller_params,
    controller_state_size,
)
from seatctl.kernels.layout import LAYOUTS, Layout, declare_layout
from seatctl.kernels.watchdog import REASON_NAMES, new_watchdog_state

#: Module-level integers in kernel files that are codes, not offsets (what a kind, a
#: compensator variant or a trip reason is called inside the kernels).
CODE_PREFIXES = ("KIND_", "COMP_", "REASON_")
CODE_NAMES = {"_N_REASONS", "_NOISE_SEED_OFFSET", "TAIL_STEP_COST"}  # counts and costs, not offsets
#: How a function is marked as a kernel.
KERNEL_DECORATORS = ("kernel", "jit.kernel", "inlined_kernel")


def _kernel_modules() -> list[tuple[ModuleType, Path]]:
    modules = []
    # Sources may sit outside the kernels' package (``../metrics/sos.py``): name each by its
    # place under the directory that holds ``seatctl``.
    package_root = jit._PACKAGE.parent.parent
    for name in jit._KERNEL_SOURCES:
        path = (jit._PACKAGE / name).resolve()
        dotted = ".".join(path.relative_to(package_root).with_suffix("").parts)
        modules.append((importlib.import_module(dotted), path))
    return modules


def _is_code(name: str) -> bool:
    return name.startswith(CODE_PREFIXES) or name in CODE_NAMES


def _layout_names(tree: ast.Module, module: ModuleType) -> set[str]:
    return {
        target.id
        for node in tree.body
        if isinstance(node, (ast.Assign, ast.AnnAssign))
        for target in (node.targets if isinstance(node, ast.Assign) else [node.target])
        if isinstance(target, ast.Name) and isinstance(getattr(module, target.id, None), Layout)
    }


def _derived_from_layout(value: ast.expr | None, layouts: set[str]) -> bool:
    # ``LAYOUT["block"]`` or ``LAYOUT.size``, with LAYOUT bound to a declare_layout call.
    if isinstance(value, ast.Subscript) and isinstance(value.value, ast.Name):
        return value.value.id in layouts
    if isinstance(value, ast.Attribute) and isinstance(value.value, ast.Name):
        return value.value.id in layouts and value.attr == "size"
    return False


def _offset_constants() -> tuple[dict[str, set[str]], list[str]]:
    """Per module, the integer constants read off a layout; and every other integer
    constant that is not a code (which is what this test forbids)."""
    derived: dict[str, set[str]] = {}
    hand_numbered = []
    for module, path in _kernel_modules():
        tree = ast.parse(path.read_text())
        layouts = _layout_names(tree, module)
        derived[module.__name__] = set()
        for node in tree.body:
            if isinstance(node, ast.Assign):
                targets, value = node.targets, node.value
            elif isinstance(node, ast.AnnAssign):
                targets, value = [node.target], node.value
            else:
                continue
            names = [
                element.id
                for target in targets
                for element in (target.elts if isinstance(target, ast.Tuple) else [target])
                if isinstance(element, ast.Name)
            ]
            for name in names:
                held = getattr(module, name, None)
                if not isinstance(held, int) or isinstance(held, bool):
                    continue
                if _derived_from_layout(value, layouts):
                    derived[module.__name__].add(name)
                elif not _is_code(name):
                    hand_numbered.append(f"{path.name}: {name} = {ast.unparse(value or node)}")
    return derived, hand_numbered


def test_every_layout_tiles_its_vector_without_overlap_or_gap() -> None:
    _kernel_modules()  # every kernel module declares its layouts on import
    assert len(LAYOUTS) >= 12
    for layout in LAYOUTS:
        owners = np.zeros(layout.size, dtype=int)
        for _, first, end in layout.spans():
            assert first < end
            owners[first:end] += 1
        assert owners.tolist() == [1] * layout.size, layout


def test_layout_sizes_match_the_vectors_the_code_allocates() -> None:
    assert new_estimator_state().size == 21
    assert ESTIMATE_SIZE == 8
    assert new_watchdog_state().size == 7 + len(REASON_NAMES)
    assert RECORD_SIZE == len(RECORD_NAMES) == 8
    # Blocks that hold another layout are exactly that layout's size.
    assert RING_START == reference.STATE_SIZE + 7
    assert COEF_SIZE == mass_estimate.COEF_SIZE + passive_gate.COEF_SIZE + 5 + mpc.COEF_SIZE
    # The predictive law's blocks, as they were numbered by hand before the declaration
    # (one coefficient more since plan blocks may grow, one in the predictor's gate_min).
    assert (mpc.O_RING, mpc.K_STATE_SIZE, mpc.K_TAIL, mpc.SCALARS) == (14, 23, 24, 14)
    assert mpc.K_AR == mpc.K_TAIL + plan_search.TAIL_SIZE == 24 + 94
    assert mpc.COEF_SIZE == mpc.K_AR + base_predictor.COEF_SIZE == 127
    assert (plan_search.S_WK, plan_search.S_COST, plan_search.LEVEL_SIZE) == (3, 9, 10)
    assert (base_predictor.GATE_COUNT, base_predictor.AR_COEF) == (5, 6)


@pytest.mark.parametrize("tau_c_s", [0.0, 0.001, 0.04, 0.2])
@pytest.mark.parametrize("controller", ["passive", "abcc"])
def test_controller_state_blocks_tile_the_state_for_any_delay(
    controller: str, tau_c_s: float
) -> None:
    # The ring and the two blocks after it move with tau_c: laid end to end, they must
    # neither overlap nor leave a hole, whatever the delay.
    config = load_config(None, [f"controller.name={controller}", f"controller.tau_c_s={tau_c_s}"])
    p = controller_params(config)
    mass_at, gate_at = int(p.coef[COEF_MASS_AT]), int(p.coef[COEF_GATE_AT])
    assert mass_at == RING_START + max(p.tau_c_ticks, 1)
    assert gate_at == mass_at + mass_estimate_state_size(p.coef, COEF_MASS)
    assert gate_at - mass_at > mass_estimate.CMD_RING  # the command ring is not empty
    mpc_at = int(p.coef[COEF_MPC_AT])
    assert mpc_at == gate_at + passive_gate.STATE_SIZE
    assert controller_state_size(p) == mpc_at + mpc.mpc_state_size(p.coef, COEF_MPC)


def test_no_kernel_file_numbers_an_offset_by_hand() -> None:
    _, hand_numbered = _offset_constants()
    assert hand_numbered == []


def test_every_offset_a_kernel_uses_comes_from_a_layout() -> None:
    derived, _ = _offset_constants()
    every_derived = set().union(*derived.values())
    used_outside = []
    for module, path in _kernel_modules():
        tree = ast.parse(path.read_text())
        # ``from ... import C_HIGH_PASS as GATE_WK``: the alias is the offset it names.
        aliases = {
            alias.asname: alias.name
            for node in tree.body
            if isinstance(node, ast.ImportFrom)
            for alias in node.names
            if alias.asname is not None
        }
        for node in ast.walk(tree):
            if not isinstance(node, ast.FunctionDef):
                continue
            if not any(ast.unparse(d) in KERNEL_DECORATORS for d in node.decorator_list):
                continue
            for name in {n.id for n in ast.walk(node) if isinstance(n, ast.Name)}:
                held = getattr(module, name, None)
                if not isinstance(held, int) or isinstance(held, bool) or _is_code(name):
                    continue
                if aliases.get(name, name) not in every_derived:
                    used_outside.append(f"{path.name}:{node.name} uses {name}")
    assert used_outside == []


def test_a_declared_block_must_have_a_length() -> None:
    before = len(LAYOUTS)
    with pytest.raises(ValueError, match="'ring' has length 0"):
        declare_layout("scratch", ("head", 1), ("ring", 0))
    with pytest.raises(ValueError, match="'head' declared twice"):
        declare_layout("scratch", ("head", 1), ("head", 2))
    assert len(LAYOUTS) == before
