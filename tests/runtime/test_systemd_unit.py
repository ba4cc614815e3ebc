"""The systemd unit: required settings present, and `systemd-analyze verify` clean."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

UNIT = Path(__file__).resolve().parents[2] / "systemd" / "seatctl.service"
ENV_EXAMPLE = UNIT.with_name("seatctl.env.example")


def _settings(text: str) -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    for raw in text.splitlines():
        line = raw.strip()
        if not line or line.startswith(("#", ";", "[")):
            continue
        key, _, value = line.partition("=")
        out.setdefault(key, []).append(value)
    return out


def test_unit_has_the_runtime_contract() -> None:
    s = _settings(UNIT.read_text())
    expected = {
        "Type": "notify",
        "NotifyAccess": "main",
        "WatchdogSec": "2s",
        "Restart": "on-failure",
        "TimeoutStopSec": "5",
        "KillSignal": "SIGTERM",
        "LimitRTPRIO": "99",
        "LimitMEMLOCK": "infinity",
        "User": "seatctl",
        "Group": "dialout",
        "EnvironmentFile": "-/etc/seatctl/seatctl.env",
    }
    for key, value in expected.items():
        assert s.get(key) == [value], key
    assert s["ExecStart"][0].startswith(
        "/usr/local/bin/seatctl run --config /etc/seatctl/seatctl.yaml"
    )
    assert "StartLimitIntervalSec" in s and "StartLimitBurst" in s
    assert "CPUAffinity" in s
    # Only the loop thread is FIFO, set by seatctl itself.
    assert "CPUSchedulingPolicy" not in s
    assert "RestrictRealtime" not in s
    assert "MemoryDenyWriteExecute" not in s  # numba's JIT needs W+X pages
    families = s["RestrictAddressFamilies"][0].split()
    assert {"AF_CAN", "AF_INET", "AF_UNIX"} <= set(families)


def test_env_example_sets_the_loop_thread_keys() -> None:
    text = ENV_EXAMPLE.read_text()
    assert "runtime.rt_priority=" in text and "runtime.cpu=" in text


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="systemd-analyze missing")
@pytest.mark.parametrize("name", ["seatctl.service", "seatctl-scope.service"])
def test_systemd_analyze_verify_is_clean(tmp_path: Path, name: str) -> None:
    # verify checks that ExecStart exists; point it at this environment's executable,
    # which is what an installed /usr/local/bin/seatctl is.
    here = shutil.which("seatctl") or str(Path(sys.executable).with_name("seatctl"))
    if not Path(here).exists():
        pytest.skip("no seatctl executable installed")
    unit = tmp_path / name
    unit.write_text(UNIT.with_name(name).read_text().replace("/usr/local/bin/seatctl", here))
    proc = subprocess.run(
        ["systemd-analyze", "verify", str(unit)],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.strip() == "", proc.stderr
