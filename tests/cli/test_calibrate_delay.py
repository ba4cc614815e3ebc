"""``seatctl calibrate-delay``: JSON contract, config write-back, plot, usage errors, and
real-time sweeps with real signals (simulator through the daemon, fake UDP target)."""

from __future__ import annotations

import itertools
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
import yaml

from seatctl.cli import main
from seatctl.config import default_config_path, load_config

SEATCTL = [sys.executable, "-m", "seatctl.cli"]

#: A small, quick sweep: three tau_c values, short runs.
SMALL = [
    "--tau-min",
    "0.02",
    "--tau-max",
    "0.06",
    "--tau-step",
    "0.02",
    "--refine-step",
    "0",
    "--settle",
    "2",
    "--measure",
    "4",
]


def _run_json(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, dict[str, Any]]:
    code = main(["calibrate-delay", *args, "--json"])
    return code, json.loads(capsys.readouterr().out)


def test_json_has_the_chosen_tau_on_top_and_one_row_per_run(
    capsys: pytest.CaptureFixture[str],
) -> None:
    code, out = _run_json(capsys, *SMALL)
    assert code == 0
    assert out["complete"] is True
    assert out["tau_s"] in (0.02, 0.04, 0.06)
    assert [row["tau_s"] for row in out["table"]] == [0.02, 0.04, 0.06]
    for row in out["table"]:
        for key in ("score", "fw_rms", "acc_peak", "acc_pp", "rms_rd", "rd_pp", "vdv"):
            assert isinstance(row[key], float) and row[key] > 0.0
    assert min(row["score"] for row in out["table"]) == out["best"]["score"]
    assert out["passive"]["score"] == pytest.approx(1.0)
    assert out["abc"]["fw_rms"] > 0.0
    assert out["controller"] == "abcc" and out["backend"] == "sim"
    assert out["excitation"]["name"] == "harmonic"


def test_write_config_changes_only_tau_in_a_copy_of_the_packaged_config(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    target = tmp_path / "calibrated.yaml"
    code, out = _run_json(capsys, *SMALL, "--write-config", str(target), "--plot", str(tmp_path))
    assert code == 0 and out["config_written"] == str(target)
    before = default_config_path().read_text(encoding="utf-8").splitlines()
    after = target.read_text(encoding="utf-8").splitlines()
    diff = [(a, b) for a, b in zip(before, after, strict=True) if a != b]
    assert len(diff) <= 1 and all("tau_c_s:" in a and "tau_c_s:" in b for a, b in diff)
    assert load_config(target).controller.tau_c_s == pytest.approx(out["tau_s"])
    (plot,) = out["plots"]
    assert Path(plot).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_write_config_into_a_minimal_file(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    source = tmp_path / "mini.yaml"
    source.write_text("# my seat\nplant:\n  mass_kg: 75   # heavy driver\n", encoding="utf-8")
    target = tmp_path / "out.yaml"
    code, out = _run_json(capsys, *SMALL, "--config", str(source), "--write-config", str(target))
    assert code == 0
    text = target.read_text(encoding="utf-8")
    assert text.startswith(source.read_text(encoding="utf-8"))
    assert yaml.safe_load(text) == {
        "plant": {"mass_kg": 75},
        "controller": {"tau_c_s": out["tau_s"]},
    }


@pytest.mark.parametrize(
    "args",
    [
        ["--controller", "abc"],
        ["--weights", "1"],
        ["--weights", "a,b"],
        ["--weights", "0,0"],
        ["--tau-min", "0.05", "--tau-max", "0.01"],
        ["--tau-step", "0"],
        ["--tau-max", "0.8"],
        ["--measure", "0"],
        ["--backend", "nonesuch"],
        ["--set", "controller.nope=1"],
    ],
)
def test_bad_usage_exits_2_with_a_message(
    capsys: pytest.CaptureFixture[str], args: list[str]
) -> None:
    assert main(["calibrate-delay", *args]) == 2
    assert "error" in capsys.readouterr().err


# -- real time, real signals -----------------------------------------------------------


def _events(path: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in path.read_text(encoding="utf-8").splitlines() if line]


def _current_at(events: list[dict[str, Any]], t: float) -> float:
    current = 0.0
    for event in events:
        if event["event"] == "applied" and event["t"] <= t:
            current = event["current_a"]
    return current


@pytest.mark.slow
def test_ctrl_c_on_a_real_time_sweep_stops_safely_and_prints_the_partial_table(
    tmp_path: Path,
) -> None:
    # The sim backend on the real clock runs through the daemon exactly as a rig does.
    cmd = [
        *SEATCTL,
        "calibrate-delay",
        "--sequential",
        "--set",
        "runtime.clock=real",
        "--tau-min",
        "0",
        "--tau-max",
        "0.1",
        "--tau-step",
        "0.02",
        "--refine-step",
        "0",
        "--settle",
        "0.5",
        "--measure",
        "1",
        "--pause",
        "0.3",
        "--json",
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(8.0)  # imports, then passive, abc and a few tau_c runs of ~2 s each
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=30)
    assert proc.returncode == 130, stderr
    out = json.loads(stdout)
    assert out["complete"] is False and out["stopped_by"] == "SIGINT"
    assert 1 <= len(out["table"]) < 6
    for row in [out["passive"], *out["table"]]:
        assert row["final_current_a"] == 0.0 and row["amplifier_enabled_at_exit"] is False


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _fake_target_available() -> bool:
    probe = subprocess.run([*SEATCTL, "fake-target", "--help"], capture_output=True, text=True)
    return probe.returncode == 0


@pytest.mark.slow
def test_short_sweep_on_the_fake_udp_target_keeps_0_a_between_runs_and_after_ctrl_c(
    tmp_path: Path,
) -> None:
    if not _fake_target_available():
        pytest.skip("`seatctl fake-target` is not available in this checkout yet")
    target_port, host_port = _free_udp_port(), _free_udp_port()
    link = [
        "--set",
        f"backend.udp.peer=127.0.0.1:{target_port}",
        "--set",
        f"backend.udp.bind=127.0.0.1:{host_port}",
    ]
    rig = str(Path(__file__).resolve().parents[2] / "configs" / "rig-udp.yaml")
    status = tmp_path / "fake.jsonl"
    fake = subprocess.Popen(
        [
            *SEATCTL,
            "fake-target",
            "--config",
            rig,
            *link,
            "--status-file",
            str(status),
            "--set",
            "excitation.name=harmonic",
            "--set",
            "excitation.duration_s=600",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        time.sleep(1.0)
        assert fake.poll() is None, fake.stderr.read() if fake.stderr else ""
        sweep = [
            *SEATCTL,
            "calibrate-delay",
            "--config",
            rig,
            *link,
            "--no-abc",
            "--tau-min",
            "0.02",
            "--tau-max",
            "0.06",
            "--tau-step",
            "0.02",
            "--refine-step",
            "0",
            "--settle",
            "1",
            "--measure",
            "2",
            "--pause",
            "1",
            "--json",
        ]
        done = subprocess.run(sweep, capture_output=True, text=True, timeout=120)
        assert done.returncode == 0, done.stderr
        out = json.loads(done.stdout)
        assert out["complete"] and out["backend"] == "udp"
        assert [row["tau_s"] for row in out["table"]] == [0.02, 0.04, 0.06]
        runs = [out["passive"], *out["table"]]

        # Then Ctrl-C in the middle of a run.
        proc = subprocess.Popen(sweep, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        time.sleep(6.0)
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=30)
        interrupted_at = time.monotonic()
        assert proc.returncode == 130, stderr
        partial = json.loads(stdout)
        assert partial["complete"] is False and partial["stopped_by"] == "SIGINT"
        time.sleep(0.5)
    finally:
        fake.send_signal(signal.SIGTERM)
        fake.wait(timeout=10)
    events = _events(status)
    assert any(e["event"] == "applied" and e["current_a"] > 0.0 for e in events)  # it ran
    # What reached the "hardware", from the far end's own log: 0 A in every pause ...
    margin = 0.01
    for before, after in itertools.pairwise(runs):
        lo, hi = before["ended_t"] + margin, after["started_t"]
        assert hi > lo
        checks = [lo, hi] + [e["t"] for e in events if lo <= e["t"] <= hi]
        assert all(_current_at(events, t) == 0.0 for t in checks), (lo, hi)
    # ... and after Ctrl-C.
    assert _current_at(events, interrupted_at) == 0.0
    assert all(
        e["current_a"] == 0.0 for e in events if e["event"] == "applied" and e["t"] > interrupted_at
    )
    assert os.path.getsize(status) > 0
