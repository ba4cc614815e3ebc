"""Inputs a new user plausibly gets wrong: each ends with exit 2 and a message, no traceback."""

from __future__ import annotations

from pathlib import Path

import pytest

from seatctl.cli import main
from seatctl.config import evaluation_skip_s, load_config, resolve_config_path


def _run(args: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    code = main(args)
    _, err = capsys.readouterr()
    assert "Traceback" not in err
    return code, err


def test_simulation_shorter_than_the_evaluation_window_is_refused(
    capsys: pytest.CaptureFixture[str],
) -> None:
    code, err = _run(["simulate", "--duration", "1"], capsys)
    assert code == 2
    assert "metrics.skip_s" in err and "--duration" in err


def test_recording_into_a_missing_folder_is_refused_before_the_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    target = tmp_path / "missing" / "run.h5"
    code, err = _run(["run", "--backend", "sim", "--duration", "1", "--record", str(target)],
                     capsys)  # fmt: skip
    assert code == 2
    assert "does not exist" in err and str(target.parent) in err
    assert not target.parent.exists()


def test_a_driver_refusing_its_address_is_a_config_error(
    capsys: pytest.CaptureFixture[str],
) -> None:
    code, err = _run(["run", "--backend", "udp", "--duration", "1",
                      "--set", "backend.udp.bind=127.0.0.1:99999"], capsys)  # fmt: skip
    assert code == 2
    assert "backend.udp.bind" in err


def test_shipped_configs_are_found_by_name_from_anywhere(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    for spelling in ("rig-udp", "rig-udp.yaml", "configs/rig-udp.yaml"):
        assert resolve_config_path(Path(spelling)).is_file()
        assert load_config(spelling).backend.name == "udp"
    assert resolve_config_path(Path("no-such.yaml")) == Path("no-such.yaml")


def test_a_bump_is_evaluated_from_the_start_not_after_the_transient_skip() -> None:
    bump = load_config(None, ["excitation.name=bump"])
    assert bump.excitation.bump_start_s < bump.metrics.skip_s
    assert evaluation_skip_s(bump) == 0.0
    assert evaluation_skip_s(load_config(None, ["excitation.name=em3"])) == 2.0
    late_bump = load_config(None, ["excitation.name=bump", "excitation.bump_start_s=3"])
    assert evaluation_skip_s(late_bump) == 2.0
