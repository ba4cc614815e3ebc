"""A third-party backend installed through the ``seatctl.backends`` entry point brings its
own settings section, and the daemon runs on it.

The distribution is built in a temporary folder as an installer leaves it (a package and
its ``.dist-info`` with ``entry_points.txt``) and put on ``PYTHONPATH``, where
``importlib.metadata`` finds it; ``seatctl run`` is a real child process.
"""

from __future__ import annotations

import os
import subprocess
import textwrap
from pathlib import Path

import pytest
from seatctl_children import child_env, json_payload, seatctl_command

PLUGIN = '''
"""A loopback seat: zero motion in, every command counted; its gain is its own key."""

from __future__ import annotations

import math
from typing import Any

from hal import (
    AmplifierStatus, Backend, BackendContext, CurrentPort, Sample, SensorPort, setting,
    settings_section,
)


@settings_section
class LoopbackSettings:
    gain: float = setting(1.0, lo=0.0, hi=10.0, doc="reported back, to prove it arrived")


class _Sensors(SensorPort):
    def __init__(self) -> None:
        self.seq = 0

    def read(self, timeout_s: float) -> Sample | None:
        self.seq += 1
        return Sample(seq=self.seq, t=self.seq * 1e-3, acc_seat=0.0, acc_base=0.0,
                      rel_disp=0.0, i_meas=math.nan)


class _Current(CurrentPort):
    def __init__(self) -> None:
        self.enabled = False
        self.writes = 0
        self.safe_calls = 0

    def write(self, current_a: float) -> None:
        self.writes += 1

    def enable(self) -> None:
        self.enabled = True

    def safe(self) -> None:
        self.enabled = False
        self.safe_calls += 1

    def status(self) -> AmplifierStatus:
        return AmplifierStatus(enabled=self.enabled)


class LoopbackBackend(Backend):
    name = "loopback"
    settings = {"loopback": LoopbackSettings}

    def __init__(self, gain: float, period_s: float) -> None:
        self.gain = gain
        self.period_s = period_s
        self._sensors = _Sensors()
        self._current = _Current()

    @classmethod
    def from_context(cls, context: BackendContext, **options: Any) -> LoopbackBackend:
        own = context.section("loopback", LoopbackSettings)
        return cls(own.gain, context.limits.period_s)

    @property
    def sensors(self) -> _Sensors:
        return self._sensors

    @property
    def current(self) -> _Current:
        return self._current

    def open(self) -> None:
        pass

    def close(self) -> None:
        self._current.safe()

    def counters(self) -> dict[str, int]:
        return {
            "gain_milli": round(self.gain * 1000),
            "period_us": round(self.period_s * 1e6),
            "writes": self._current.writes,
            "safe_calls": self._current.safe_calls,
        }
'''


@pytest.fixture(scope="module")
def plugin_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder holding the ``loopback-seat`` distribution, installed as pip leaves it."""
    site = tmp_path_factory.mktemp("site")
    (site / "loopback_seat").mkdir()
    (site / "loopback_seat" / "__init__.py").write_text(textwrap.dedent(PLUGIN))
    info = site / "loopback_seat-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: loopback-seat\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(
        "[seatctl.backends]\nloopback = loopback_seat:LoopbackBackend\n"
    )
    return site


def _run(site: Path | None, *sets: str) -> subprocess.CompletedProcess[str]:
    env = child_env()
    if site is not None:
        env["PYTHONPATH"] = os.pathsep.join(p for p in (str(site), env.get("PYTHONPATH")) if p)
    args = [arg for s in sets for arg in ("--set", s)]
    return subprocess.run(
        [*seatctl_command(), "run", "--backend", "loopback", "--duration", "0.5", "--json",
         "--controller", "passive", *args],
        env=env, capture_output=True, text=True, timeout=300,
    )  # fmt: skip


def test_the_daemon_runs_on_an_entry_point_backend_with_its_own_settings(
    plugin_path: Path,
) -> None:
    done = _run(plugin_path, "backend.loopback.gain=3.5", "runtime.period_s=0.002")
    assert done.returncode == 0, done.stderr
    summary = json_payload(done.stdout)
    assert summary["backend"] == "loopback"
    counters = summary["backend_counters"]
    # The value set on the command line reached the backend, through its own section.
    assert counters["gain_milli"] == 3500
    assert counters["period_us"] == 2000
    assert counters["writes"] >= summary["ticks"] > 0
    # The safe stop went through the plugin's driver.
    assert counters["safe_calls"] >= 1
    assert summary["final_current_a"] == 0.0
    assert summary["amplifier_enabled_at_exit"] is False


def test_a_bad_value_of_the_plugins_own_key_is_refused_naming_it(plugin_path: Path) -> None:
    done = _run(plugin_path, "backend.loopback.gain=99")
    assert done.returncode == 2, done.stderr
    assert "backend.loopback.gain" in done.stderr
    assert "0.0 to 10.0" in done.stderr
    assert "Traceback" not in done.stderr


def test_without_the_distribution_its_key_does_not_exist() -> None:
    done = _run(None, "backend.loopback.gain=3.5")
    assert done.returncode == 2, done.stderr
    assert "backend.loopback" in done.stderr and "unknown key" in done.stderr
