"""A bad config stops ``seatctl run`` with exit 2 before anything is energised (issue 4).

The message names the key and what is allowed. No backend is built (so no amplifier is
ever enabled); a subprocess check confirms that the sim amplifier never even existed.
"""

from __future__ import annotations

import subprocess
from pathlib import Path
from typing import Any

import pytest
from seatctl_children import child_env, seatctl_command

import seatctl.runtime.loop
from drivers.sim import APPLIED_LOG_ENV, SimBackend
from seatctl.cli import main

CASES = {
    "unknown key": (
        ["--set", "plant.bogus=1"],
        ["'plant.bogus'", "unknown key", "mass_kg"],
    ),
    "unknown section": (
        ["--set", "plantt.mass_kg=80"],
        ["'plantt", "unknown", "plant"],
    ),
    "wrong type": (
        ["--set", "runtime.period_s=fast"],
        ["'runtime.period_s'", "expected a number", "0.0001 to 0.1"],
    ),
    "out of range": (
        ["--set", "watchdog.i_max_a=2.5"],
        ["'watchdog.i_max_a'", "out of range", "0.0 to 2.0"],
    ),
    "negative mass": (
        ["--mass", "-80"],
        ["'plant.mass_kg'", "out of range"],
    ),
    "bad choice": (
        ["--set", "runtime.clock=fast"],
        ["'runtime.clock'", "real, virtual"],
    ),
    "unknown backend": (
        ["--backend", "nope"],
        ["'backend.name'", "unknown backend 'nope'", "sim"],
    ),
}


@pytest.fixture
def built(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """Names of every backend anybody tried to build during the test."""
    calls: list[str] = []
    real_open = seatctl.runtime.loop.open_backend

    def open_backend(config: Any, **options: Any) -> Any:
        calls.append(config.backend.name)
        return real_open(config, **options)

    def from_context(cls: type[SimBackend], context: Any, **options: Any) -> SimBackend:
        calls.append("sim.from_context")
        raise AssertionError("the sim backend was built despite a bad config")

    monkeypatch.setattr(seatctl.runtime.loop, "open_backend", open_backend)
    monkeypatch.setattr(SimBackend, "from_context", classmethod(from_context))
    return calls


@pytest.mark.parametrize("case", list(CASES))
def test_bad_config_exits_2_naming_the_key_before_any_backend_is_built(
    case: str, built: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    args, expected = CASES[case]
    code = main(["run", "--backend", "sim", "--duration", "1", *args])
    out, err = capsys.readouterr()
    assert code == 2
    assert out == ""
    for text in expected:
        assert text in err, (text, err)
    assert built == []


def test_bad_yaml_value_in_a_config_file_exits_2(
    tmp_path: Path, built: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "rig.yaml"
    path.write_text("runtime:\n  period_s: [1, 2]\ncontroller:\n  name: abcc\n")
    code = main(["run", "--config", str(path), "--duration", "1"])
    err = capsys.readouterr().err
    assert code == 2
    assert "runtime.period_s" in err
    assert built == []


def test_config_error_in_a_real_process_never_creates_the_amplifier(tmp_path: Path) -> None:
    applied = tmp_path / "amplifier.log"
    done = subprocess.run(
        [*seatctl_command(), "run", "--backend", "sim", "--set", "watchdog.i_max_a=3"],
        env=child_env(**{APPLIED_LOG_ENV: str(applied)}),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2
    assert "watchdog.i_max_a" in done.stderr
    assert "0.0 to 2.0" in done.stderr
    # The sim amplifier opens this file when it is constructed: it never was.
    assert not applied.exists()


def test_the_build_probe_sees_a_good_config_build_the_backend(
    built: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    # Control for the probe above: with a valid config the backend is built (here the
    # probe refuses, so the run fails with exit 1 instead of running).
    code = main(["run", "--backend", "sim", "--duration", "0.1"])
    capsys.readouterr()
    assert code == 1
    assert built == ["sim", "sim.from_context"]
