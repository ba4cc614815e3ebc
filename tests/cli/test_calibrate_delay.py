"""``seatctl calibrate-delay``: JSON contract (``delay_s`` beside ``tau_s``), the measured
delay on simulated plants, config write-back, plot, usage errors, and real-time runs with
real signals (simulator through the daemon, fake UDP target)."""

from __future__ import annotations

import itertools
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
import yaml
from seatctl_children import loopback_link_args, read_json_lines, running_fake_target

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
    "--probe",
    "4",
    "--repeats",
    "1",
]


def _run_json(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, dict[str, Any]]:
    code = main(["calibrate-delay", *args, "--json"])
    return code, json.loads(capsys.readouterr().out)


def test_json_has_tau_and_the_measured_delay_on_top_and_one_row_per_run(
    capsys: pytest.CaptureFixture[str],
) -> None:
    code, out = _run_json(capsys, *SMALL)
    assert code == 0
    assert out["complete"] is True
    # The contract: the measured actuator delay (transport + lag) beside tau_s.
    assert out["delay_s"] == pytest.approx(0.050, abs=0.005)
    assert out["delay"]["transport_delay_s"] + out["delay"]["lag_s"] == pytest.approx(
        out["delay_s"]
    )
    assert out["plant_delay_s"] == 0.04 and out["plant_lag_s"] == 0.01
    assert out["probe"]["final_current_a"] == 0.0
    assert out["probe"]["amplifier_enabled_at_exit"] is False
    assert out["sweep_tau_s"] in (0.02, 0.04, 0.06)
    assert isinstance(out["flat"], bool) and out["score_spread"] >= 0.0
    if out["flat"]:
        assert out["tau_source"] == "delay"
        assert out["tau_s"] == pytest.approx(2 * out["delay_s"], abs=6e-4)
    else:
        assert out["tau_source"] == "sweep" and out["tau_s"] == out["sweep_tau_s"]
    assert [row["tau_s"] for row in out["table"]] == [0.02, 0.04, 0.06]
    for row in out["table"]:
        for key in ("score", "fw_rms", "acc_peak", "acc_pp", "rms_rd", "rd_pp", "vdv"):
            assert isinstance(row[key], float) and row[key] > 0.0
    assert min(row["score"] for row in out["table"]) == out["best"]["score"]
    assert [row["tau_s"] for row in out["repeats"]] == [out["sweep_tau_s"]]
    assert out["passive"]["score"] == pytest.approx(1.0)
    assert out["abc"]["fw_rms"] > 0.0
    assert out["controller"] == "abcc" and out["backend"] == "sim"
    assert out["excitation"]["name"] == "harmonic"


def test_text_report_says_the_delay_and_how_tau_was_set(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["calibrate-delay", *SMALL]) == 0
    text = capsys.readouterr().out
    assert "actuator delay = " in text and "transport 40 ms" in text
    assert "tau_c = " in text
    assert ("from the measured delay" in text) or ("the sweep's optimum" in text)


def test_without_the_probe_no_delay_is_reported(capsys: pytest.CaptureFixture[str]) -> None:
    code, out = _run_json(capsys, *SMALL, "--probe", "0")  # the last --probe counts
    assert code == 0
    assert out["delay_s"] is None and out["probe"] is None


# The acceptance: the default run, simulated plants of 20, 50 and 70 ms in total
# (transport + lag) and one with another split, with the default sensor noise.
PLANTS = [(0.010, 0.010), (0.040, 0.010), (0.060, 0.010), (0.020, 0.030)]


@pytest.mark.slow
@pytest.mark.parametrize(("delay_s", "lag_s"), PLANTS)
def test_default_run_reports_the_actuator_delay_within_5_ms(
    capsys: pytest.CaptureFixture[str], delay_s: float, lag_s: float
) -> None:
    code, out = _run_json(
        capsys, "--set", f"plant.delay_s={delay_s}", "--set", f"plant.current_lag_s={lag_s}"
    )
    assert code == 0 and out["complete"]
    assert out["delay_s"] == pytest.approx(delay_s + lag_s, abs=0.005)
    # The default law's score is flat: tau_c is what the measured delay calls for.
    assert out["flat"] is True and out["tau_source"] == "delay"
    assert out["tau_s"] == pytest.approx(2 * out["delay_s"], abs=6e-4)
    print(  # the figures for the report, with -s
        f"plant {1e3 * (delay_s + lag_s):.0f} ms ({1e3 * delay_s:.0f}+{1e3 * lag_s:.0f}): "
        f"delay_s {1e3 * out['delay_s']:.2f} ms, "
        f"split {1e3 * out['delay']['transport_delay_s']:.0f}"
        f"+{1e3 * out['delay']['lag_s']:.2f}, tau_s {1e3 * out['tau_s']:.0f} ms, "
        f"flat within {100 * out['score_spread']:.2f} % over "
        f"{1e3 * out['flat_range_s'][0]:.0f}-{1e3 * out['flat_range_s'][1]:.0f} ms, "
        f"wall {out['wall_time_s']:.1f} s",
        file=sys.stderr,
    )


def test_write_config_changes_only_tau_in_a_copy_of_the_packaged_config(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    target = tmp_path / "calibrated.yaml"
    code, out = _run_json(capsys, *SMALL, "--write-config", str(target), "--plot", str(tmp_path))
    assert code == 0 and out["config_written"] == str(target)
    before = default_config_path().read_text(encoding="utf-8").splitlines()
    after = target.read_text(encoding="utf-8").splitlines()
    diff = [(a, b) for a, b in zip(before, after, strict=True) if a != b]
    # Only the line it owns (tau_c_s), whichever way tau_c was set.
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
        ["--probe", "-1"],
        ["--probe", "1"],
        ["--probe", "nan"],
        ["--repeats", "-1"],
        ["--flat-tol", "-0.1"],
    ],
)
def test_bad_usage_exits_2_with_a_message(
    capsys: pytest.CaptureFixture[str], args: list[str]
) -> None:
    assert main(["calibrate-delay", *args]) == 2
    assert "error" in capsys.readouterr().err


# -- real time, real signals -----------------------------------------------------------


def _current_at(events: list[dict[str, Any]], t: float) -> float:
    current = 0.0
    for event in events:
        if event["event"] == "applied" and event["t"] <= t:
            current = event["current_a"]
    return current


def _enables(log: Path) -> int:
    if not log.exists():
        return 0
    return sum(1 for line in log.read_text(encoding="utf-8").splitlines() if " enable " in line)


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
        "--probe",
        "2",
        "--json",
    ]
    # The simulated amplifier logs each enable: wait for the fifth (identification
    # trial, passive, abc and the first tau_c run are over) instead of guessing a time.
    applied = tmp_path / "applied.log"
    env = {**os.environ, "SEATCTL_SIM_APPLIED_LOG": str(applied)}
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    deadline = time.monotonic() + 120.0
    while _enables(applied) < 5 and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert _enables(applied) >= 5, "the sweep never reached its second tau_c run"
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=30)
    assert proc.returncode == 130, stderr
    out = json.loads(stdout)
    assert out["complete"] is False and out["stopped_by"] == "SIGINT"
    assert out["delay_s"] == pytest.approx(0.050, abs=0.005)  # measured before the stop
    assert 1 <= len(out["table"]) < 6
    assert out["probe"]["final_current_a"] == 0.0
    assert out["probe"]["amplifier_enabled_at_exit"] is False
    for row in [out["passive"], *out["table"]]:
        assert row["final_current_a"] == 0.0 and row["amplifier_enabled_at_exit"] is False


def _fake_target_available() -> bool:
    probe = subprocess.run([*SEATCTL, "fake-target", "--help"], capture_output=True, text=True)
    return probe.returncode == 0


@pytest.mark.slow
def test_short_sweep_on_the_fake_udp_target_keeps_0_a_between_runs_and_after_ctrl_c(
    tmp_path: Path,
) -> None:
    if not _fake_target_available():
        pytest.skip("`seatctl fake-target` is not available in this checkout yet")
    link = loopback_link_args()
    rig = str(Path(__file__).resolve().parents[2] / "configs" / "rig-udp.yaml")
    status = tmp_path / "fake.jsonl"
    fake_args = ["--config", rig, *link, "--set", "excitation.name=harmonic",
                 "--set", "excitation.duration_s=600"]  # fmt: skip
    with running_fake_target(fake_args, status):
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
            "--probe",
            "4",
            "--repeats",
            "1",
            "--json",
        ]
        done = subprocess.run(sweep, capture_output=True, text=True, timeout=180)
        assert done.returncode == 0, done.stderr
        out = json.loads(done.stdout)
        assert out["complete"] and out["backend"] == "udp"
        # Measured through the link: the fake target's plant is the config's 40 + 10 ms.
        assert out["delay_s"] == pytest.approx(0.050, abs=0.005)
        assert [row["tau_s"] for row in out["table"]] == [0.02, 0.04, 0.06]
        runs = [out["probe"], out["passive"], *out["table"], *out["repeats"]]

        # Then Ctrl-C in the middle of a run.
        proc = subprocess.Popen(sweep, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        time.sleep(12.0)
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=30)
        interrupted_at = time.monotonic()
        assert proc.returncode == 130, stderr
        partial = json.loads(stdout)
        assert partial["complete"] is False and partial["stopped_by"] == "SIGINT"
        time.sleep(0.5)
    events = read_json_lines(status)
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
