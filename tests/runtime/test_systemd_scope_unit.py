"""The scope's systemd unit: independent of the daemon's, and `systemd-analyze verify` clean."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

UNITS = Path(__file__).resolve().parents[2] / "systemd"
SCOPE_UNIT = UNITS / "seatctl-scope.service"


def _settings(text: str) -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    for raw in text.splitlines():
        line = raw.strip()
        if not line or line.startswith(("#", ";", "[")):
            continue
        key, _, value = line.partition("=")
        out.setdefault(key, []).append(value)
    return out


def test_scope_unit_never_binds_its_fate_to_the_daemons() -> None:
    s = _settings(SCOPE_UNIT.read_text())
    for key in ("Requires", "Requisite", "BindsTo", "PartOf", "Wants", "Conflicts"):
        assert key not in s, key
    assert s["ExecStart"][0].startswith("/usr/local/bin/seatctl scope --bind 127.0.0.1:8470")
    assert "--socket /run/seatctl/telemetry.sock" in s["ExecStart"][0]
    daemon = _settings((UNITS / "seatctl.service").read_text())
    assert daemon["RuntimeDirectory"] == ["seatctl"]  # where the socket lives
    assert "seatctl-scope" not in (UNITS / "seatctl.service").read_text().split("[Service]")[0]


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="systemd-analyze missing")
def test_scope_unit_verifies(tmp_path: Path) -> None:
    here = shutil.which("seatctl") or str(Path(sys.executable).with_name("seatctl"))
    if not Path(here).exists():
        pytest.skip("no seatctl executable installed")
    unit = tmp_path / "seatctl-scope.service"
    unit.write_text(SCOPE_UNIT.read_text().replace("/usr/local/bin/seatctl", here))
    proc = subprocess.run(
        ["systemd-analyze", "verify", str(unit)],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.strip() == "", proc.stderr
