"""End-to-end replays against ``seatctl bound``: real processes, real signals, odd inputs.

The bound is a claim about every law (none can do better on the model), so it is checked
the way a user would check it: ``seatctl bound --json`` beside ``seatctl simulate --json``
of each law on the same case, as separate processes.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from seatctl.cli import main

LAWS: list[list[str]] = [
    ["--current", "0"],
    ["--current", "2"],
    ["--controller", "skyhook"],
    ["--controller", "abc"],
    ["--controller", "abcc"],
    ["--controller", "abcc-paper"],
]


def _seatctl(args: list[str], timeout_s: float = 900.0) -> dict[str, Any]:
    done = subprocess.run(
        [sys.executable, "-m", "seatctl.cli", *args, "--json"],
        capture_output=True,
        text=True,
        timeout=timeout_s,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    payload: dict[str, Any] = json.loads(done.stdout)
    return payload


@pytest.mark.slow
@pytest.mark.parametrize(
    "case",
    [
        ["--excitation", "em3", "--mass", "60", "--seed", "2"],
        ["--excitation", "em1", "--mass", "60", "--seed", "2"],
        ["--excitation", "em5", "--mass", "60", "--seed", "2"],
        ["--excitation", "em3", "--mass", "110", "--seed", "2"],
    ],
    ids=["em3-60kg", "em1-60kg", "em5-60kg", "em3-110kg"],
)
def test_bound_is_at_or_below_every_law_on_60_s_cases_of_an_untuned_seed(
    case: list[str],
) -> None:
    bound = _seatctl(["bound", *case])
    for law in LAWS:
        simulated = _seatctl(["simulate", *case, *law])
        assert bound["fw_rms"] <= simulated["fw_rms"], law
    assert bound["fw_rms"] < bound["best_constant_fw_rms"]
    if case[1] == "em3" and case[3] == "60":
        assert bound["headroom_fraction"] >= 0.05


def _cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")
def test_sigint_during_the_search_exits_130_promptly_and_writes_no_plan(tmp_path: Path) -> None:
    plan = tmp_path / "plan.csv"
    proc = subprocess.Popen(
        # A search that never counts as converged runs until it is interrupted.
        [
            sys.executable,
            "-m",
            "seatctl.cli",
            "bound",
            "--out",
            str(plan),
            "--json",
            "--set",
            "bound.tolerance=0",
            "--set",
            "bound.max_iterations=100000",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        # A shell's background job may inherit SIGINT ignored; the user's Ctrl-C is not.
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    try:
        # Imports and loading the cached kernels take about 1.5 s of CPU; past 5 s the
        # process is searching.
        deadline = time.monotonic() + 300.0
        while _cpu_seconds(proc.pid) < 5.0:
            assert proc.poll() is None, proc.communicate()[1]
            assert time.monotonic() < deadline
            time.sleep(0.1)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60.0)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err
    assert not plan.exists()


def test_a_zero_current_limit_bounds_the_0a_seat(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    plan = tmp_path / "plan.csv"
    args = ["--duration", "4", "--set", "watchdog.i_max_a=0", "--json"]
    assert main(["bound", *args, "--out", str(plan)]) == 0
    bound = json.loads(capsys.readouterr().out)
    assert main(["simulate", "--current", "0", *args]) == 0
    passive = json.loads(capsys.readouterr().out)
    assert bound["fw_rms"] == passive["fw_rms"]
    assert bound["headroom_fraction"] == 0.0
    assert np.all(np.loadtxt(plan, delimiter=",", skiprows=1)[:, 1] == 0.0)


def test_a_replayed_drive_file_is_bounded_like_a_generated_case(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    drive = tmp_path / "drive.csv"
    assert main(["excitation", "em4", "--duration", "4", "--out", str(drive)]) == 0
    capsys.readouterr()
    assert main(["bound", "--excitation", f"file:{drive}", "--json"]) == 0
    bound = json.loads(capsys.readouterr().out)
    assert bound["duration_s"] == pytest.approx(4.0)
    assert bound["fw_rms"] < bound["best_constant_fw_rms"]


def test_a_plant_integration_that_diverges_is_refused_naming_the_keys(
    capsys: pytest.CaptureFixture[str],
) -> None:
    code = main(["bound", "--duration", "3", "--set", "plant.current_lag_s=0.00001"])
    _, err = capsys.readouterr()
    assert code == 2
    assert "plant.substeps" in err and "plant.current_lag_s" in err
    assert "Traceback" not in err


def test_a_day_long_run_is_refused_at_once_not_after_generating_it(
    capsys: pytest.CaptureFixture[str],
) -> None:
    start = time.perf_counter()
    code = main(["bound", "--duration", "86400"])
    _, err = capsys.readouterr()
    assert code == 2
    assert "--duration" in err and "GiB" in err
    # Generating a day of EM3 alone takes minutes here; the refusal comes first.
    assert time.perf_counter() - start < 60.0
