"""calibrate-delay (issue 15, item 4), replayed end to end with real processes.

What the review found, and what these tests hold against:

- with abcc's release limit on (the default) the tau_c score is flat (0.904 to 0.906 from
  40 to 150 ms on the default plant) and the tool still "chose" 132 ms, a value that
  meant nothing and said nothing of the actuator; on a 70 ms plant it chose the top of
  its range. The default run must report the actuator's delay and call the flat score
  flat;
- the measurement that does so plays current on its own (a 0 A / I_max pattern): a
  signal in the middle of it must still end at 0 A at the far end, as every sweep run
  does.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from seatctl_children import loopback_link_args, read_json_lines, running_fake_target

REPO = Path(__file__).resolve().parents[2]
RIG = REPO / "configs" / "rig-udp.yaml"
SEATCTL = [sys.executable, "-m", "seatctl.cli"]


@pytest.mark.slow
@pytest.mark.parametrize(("delay_s", "lag_s"), [(0.040, 0.010), (0.060, 0.010)])
def test_default_run_reports_the_delay_and_a_flat_score_not_a_choice(
    delay_s: float, lag_s: float
) -> None:
    done = subprocess.run(
        [
            *SEATCTL,
            "calibrate-delay",
            "--set",
            f"plant.delay_s={delay_s}",
            "--set",
            f"plant.current_lag_s={lag_s}",
            "--json",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout)
    assert out["delay_s"] == pytest.approx(delay_s + lag_s, abs=0.005)
    assert out["flat"] is True
    lo, hi = out["flat_range_s"]
    assert hi - lo >= 0.04 and out["score_spread"] < 0.01
    # The sweep's lowest score is still shown, but tau_c is what the delay calls for.
    assert out["sweep_tau_s"] is not None
    assert out["tau_source"] == "delay"
    assert out["tau_s"] == pytest.approx(2 * out["delay_s"], abs=6e-4)


@pytest.mark.slow
def test_sigterm_in_the_middle_of_the_identification_trial_leaves_0_a_at_the_far_end(
    tmp_path: Path,
) -> None:
    link = loopback_link_args()
    status = tmp_path / "far.jsonl"
    fake_args = ["--config", str(RIG), *link, "--set", "excitation.name=harmonic",
                 "--set", "excitation.duration_s=600"]  # fmt: skip
    with running_fake_target(fake_args, status):
        cal = subprocess.Popen(
            [*SEATCTL, "calibrate-delay", "--config", str(RIG), *link, "--probe", "30", "--json"],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        # Wait until the pattern has switched current on a few times at the far end.
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline and cal.poll() is None:
            on = [
                e for e in read_json_lines(status) if e["event"] == "applied" and e["current_a"] > 0
            ]
            if len(on) >= 5:
                break
            time.sleep(0.05)
        assert cal.poll() is None, cal.stderr.read() if cal.stderr else ""
        cal.send_signal(signal.SIGTERM)
        signalled = time.monotonic()
        stdout, stderr = cal.communicate(timeout=30)
        time.sleep(0.3)
    assert cal.returncode == 130, stderr
    out = json.loads(stdout)
    assert out["complete"] is False and out["stopped_by"] == "SIGTERM"
    assert out["probe"]["stopped_by"] == "SIGTERM"
    assert out["probe"]["final_current_a"] == 0.0
    assert out["probe"]["amplifier_enabled_at_exit"] is False
    assert out["delay_s"] is None and out["tau_s"] is None
    assert out["passive"] is None and out["table"] == []  # nothing started after it
    events = read_json_lines(status)
    applied = [e for e in events if e["event"] == "applied"]
    assert any(e["current_a"] > 0.0 for e in applied if e["t"] < signalled)
    # What reached the "hardware" after the signal, from the far end's own log: the last
    # setpoint is 0 A, within the time the stop takes (one tick, then the safe stop; a
    # few ms here, bounded 100x looser so that a descheduled daemon is no failure).
    after = [e for e in applied if e["t"] > signalled + 0.5]
    assert all(e["current_a"] == 0.0 for e in after)
    assert applied and applied[-1]["current_a"] == 0.0
    assert os.path.getsize(status) > 0
