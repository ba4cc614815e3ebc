"""Computing metrics must not import ``scipy.signal`` (0.6-0.7 s at import).

Each case runs a real child interpreter that calls the ``seatctl`` entry point, then
reports whether ``scipy.signal`` ended up in ``sys.modules``.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest
from seatctl_children import child_env

_CHILD = """
import json, sys
from seatctl.cli import main
code = main(sys.argv[1:]) if len(sys.argv) > 1 else 0
print(json.dumps({"code": code, "scipy_signal": "scipy.signal" in sys.modules}))
"""


def _run_child(*argv: str) -> tuple[dict[str, object], str]:
    proc = subprocess.run(
        [sys.executable, "-c", _CHILD, *argv],
        env=child_env(),
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    *output, flags = proc.stdout.strip().splitlines()
    report = json.loads(flags)
    assert report["code"] == 0, proc.stderr
    return report, "\n".join(output)


def test_importing_the_entry_point_does_not_import_scipy_signal() -> None:
    report, _ = _run_child()
    assert report["scipy_signal"] is False


def test_metrics_command_computes_metrics_without_scipy_signal(tmp_path: Path) -> None:
    fs = 1000.0
    rows = ["t,acc_seat,acc_base,rel_disp,i_cmd"]
    for k in range(int(8 * fs)):
        s = math.sin(2 * math.pi * 4.0 * k / fs)
        rows.append(f"{k / fs:.3f},{0.5 * s:.9g},{s:.9g},{0.004 * s:.9g},0.25")
    path = tmp_path / "run.csv"
    path.write_text("\n".join(rows) + "\n", encoding="utf-8")
    report, out = _run_child("metrics", str(path), "--json", "--skip", "4")
    # The metrics really were computed: a 4 Hz sine of 0.5 m/s² weighted by Wk
    # (ISO 2631-1 Table 3: 0.967) has an r.m.s. of 0.5 * 0.967 / sqrt(2).
    assert json.loads(out)["fw_rms"] == pytest.approx(0.5 * 0.967 / math.sqrt(2), rel=0.01)
    assert report["scipy_signal"] is False


def test_simulate_json_computes_metrics_without_scipy_signal() -> None:
    report, out = _run_child("simulate", "--duration", "3", "--json")
    assert json.loads(out)["fw_rms"] > 0.0
    assert report["scipy_signal"] is False
