"""tools/mpc_claims.py: the claims' verdicts, and one case run as the docs run it."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parents[2]
TOOL = ROOT / "tools" / "mpc_claims.py"


def _tool() -> ModuleType:
    spec = importlib.util.spec_from_file_location("mpc_claims", TOOL)
    assert spec and spec.loader
    module = importlib.util.module_from_spec(spec)
    sys.modules["mpc_claims"] = module  # dataclasses look their module up by name
    spec.loader.exec_module(module)
    return module


def _result(tool: ModuleType, case: str, mass_kg: float, fw_rms: float, vdv: float = 1.0):  # type: ignore[no-untyped-def]
    return tool.CaseResult(case, mass_kg, 2, 2.0, 1.0, 1.0, fw_rms, vdv)


def test_each_claim_fails_on_the_case_that_breaks_it() -> None:
    tool = _tool()
    good = [
        _result(tool, "em3", 60.0, 0.975),
        _result(tool, "em3", 110.0, 0.96),
        _result(tool, "em1", 60.0, 0.985),
        _result(tool, "em8", 110.0, 1.004, 1.02),
    ]
    assert all(ok for _, ok in tool.verdicts(good))
    for i, broken in enumerate(
        [
            _result(tool, "em3", 60.0, 0.985),  # only 1.5 % below
            _result(tool, "em3", 110.0, 0.97),  # 3 %
            _result(tool, "em1", 60.0, 0.9901),  # 0.99 %
            _result(tool, "em8", 110.0, 1.006, 1.02),  # FW-RMS +0.6 %
            _result(tool, "em8", 110.0, 1.004, 1.031),  # VDV +3.1 %
        ]
    ):
        cases = [broken if (r.excitation, r.mass_kg) == (broken.excitation, broken.mass_kg)
                 else r for r in good]  # fmt: skip
        failed = [text for text, ok in tool.verdicts(cases) if not ok]
        assert len(failed) == 1, (i, failed)


@pytest.mark.slow
def test_one_case_prints_its_row_and_the_claim_it_covers() -> None:
    proc = subprocess.run(
        [sys.executable, str(TOOL), "--seeds", "2", "--cases", "em3:60", "--workers", "1"],
        capture_output=True, text=True, timeout=600, check=False,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    row = next(line for line in proc.stdout.splitlines() if line.startswith("| 2 | EM3 60 kg"))
    against = float(row.split("|")[6].strip().rstrip(" %"))
    assert against < -2.0  # the claim, measured as docs/controllers.md reports it
    assert "- holds: em3 60 kg at least 2.0 % below" in proc.stdout


@pytest.mark.parametrize(
    ("args", "named"),
    [
        (["--cases", "em3"], "expected CLASS:MASS_KG"),
        (["--workers", "0"], "--workers: '0'"),
        (["--set", "controller.mpc_horizn_s=1"], "controller.mpc_horizn_s"),
        (["--set", "controller.mpc_horizon_s=5"], "out of range"),
        (["--cases", "em99:60"], "unknown excitation 'em99'"),
    ],
)
def test_bad_arguments_are_refused_with_exit_2_before_any_run(args: list[str], named: str) -> None:
    proc = subprocess.run(
        [sys.executable, str(TOOL), *args], capture_output=True, text=True, check=False,
        timeout=120,
    )  # fmt: skip
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert named in proc.stderr
    assert "Traceback" not in proc.stderr and "|" not in proc.stdout  # no case was run


def test_an_override_reaches_the_constants_as_well_as_the_law() -> None:
    # A 1 A watchdog limit must bound the constants mpc is judged against, or a plant key
    # would change one side of the comparison only.
    tool = _tool()
    result = tool.run_case("em3", 60.0, 2, ["excitation.duration_s=5", "watchdog.i_max_a=1.0"])
    assert result.best_current_a <= 1.0
