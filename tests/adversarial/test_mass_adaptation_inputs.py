"""The mass identification against bad settings and a seat it was not set up for.

Real ``seatctl run`` processes on the sim backend (virtual clock): a setting that would
make the identification or the passive gate meaningless is refused before anything
runs, naming the key, with exit code 2; a seat outside the configured mass range, an
actuator model that is wrong by the whole transport delay and a biased accelerometer
leave the estimate inside its bounds, the current inside 0-2 A and the amplifier off at
the end.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from seatctl.io.recording import read_recording


def _seatctl() -> list[str]:
    script = Path(sys.executable).with_name("seatctl")
    return [str(script)] if script.is_file() else [sys.executable, "-m", "seatctl.cli"]


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [*_seatctl(), "run", "--backend", "sim", "--clock", "virtual", *args],
        capture_output=True,
        text=True,
        timeout=600,
    )


@pytest.mark.parametrize(
    ("setting", "key"),
    [
        ("controller.mass_band_high_hz=0.3", "controller.mass_band_high_hz"),
        ("controller.mass_band_low_hz=0", "controller.mass_band_low_hz"),
        # A denormal corner once passed the bounds and overflowed the settle time.
        ("controller.mass_band_low_hz=2.2250738585e-313", "controller.mass_band_low_hz"),
        ("controller.mass_forget_s=0.01", "controller.mass_forget_s"),
        ("controller.mass_min_excitation_m_s2=-1", "controller.mass_min_excitation_m_s2"),
        ("controller.model_delay_s=-0.5", "controller.model_delay_s"),
        ("controller.model_lag_s=2", "controller.model_lag_s"),
        ("controller.passive_gate_end=0.99", "controller.passive_gate_end"),
        ("controller.passive_gate_window_s=0", "controller.passive_gate_window_s"),
        ("controller.abcc_theta=guess", "controller.abcc_theta"),
        ("controller.passive_gate=maybe", "controller.passive_gate"),
    ],
)
def test_bad_identification_settings_are_refused_naming_the_key(setting: str, key: str) -> None:
    done = _run("--duration", "1", "--set", setting)
    assert done.returncode == 2, done.stderr
    assert key in done.stderr
    assert "Traceback" not in done.stderr


def test_a_seat_the_identification_was_not_set_up_for_keeps_current_in_bounds(
    tmp_path: Path,
) -> None:
    record = tmp_path / "run.h5"
    done = _run(
        "--duration",
        "12",
        "--json",
        "--record",
        str(record),
        "--set",
        "excitation.name=em7",
        "--set",
        "plant.mass_kg=160",  # above controller.mass_max_kg (110)
        "--set",
        "controller.model_delay_s=0",  # the law believes in no transport delay at all
        "--set",
        "sensors.bias_acc_seat_m_s2=0.3",
    )
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    assert summary["mass_estimate_kg"] == pytest.approx(110.0)
    assert summary["final_current_a"] == 0.0
    assert summary["amplifier_enabled_at_exit"] is False
    assert sum(summary["watchdog_trips"].values()) == 0
    channels = read_recording(record).channels
    current, mass = channels["i_cmd"], channels["mass_estimate"]
    assert np.all(np.isfinite(current)) and current.min() >= 0.0 and current.max() <= 2.0
    assert mass.min() >= 50.0 and mass.max() <= 110.0
