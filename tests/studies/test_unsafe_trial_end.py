"""The delay calibration refuses to go on after a run that left current on.

``run_daemon`` and ``run_probe`` are replaced by stand-ins that report such an ending (a
real safe stop never does), so the refusal itself is what is tested: the error names the
run and the current, the runner's stop is set, and no later trial starts.
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import pytest

import seatctl.runtime.loop as loop
import seatctl.studies.calibrate_delay as calibration
from seatctl.config import load_config
from seatctl.errors import SeatctlError
from seatctl.studies.calibrate_delay import DaemonRunner, TrialSpec


def _ending(final_current_a: float, enabled: bool) -> SimpleNamespace:
    return SimpleNamespace(
        metrics={},
        stopped_by="duration",
        final_current_a=final_current_a,
        amplifier_enabled_at_exit=enabled,
        watchdog_trips={},
    )


def test_a_trial_ending_at_half_an_amp_aborts_the_sweep(monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[Any] = []

    def fake_run_daemon(config: Any, **kwargs: Any) -> SimpleNamespace:
        calls.append(config)
        return _ending(0.5, False)

    monkeypatch.setattr(loop, "run_daemon", fake_run_daemon)
    config = load_config(None, [])
    specs = [TrialSpec("coarse", 0.04, config), TrialSpec("coarse", 0.06, config)]
    runner = DaemonRunner(pause_s=0.0, handle_signals=False)
    done: list[int] = []
    with pytest.raises(SeatctlError, match=r"trial coarse tau=0.04 ended with 0.5 A, "
                       r"amplifier enabled=False; sweep aborted"):  # fmt: skip
        runner.run(specs, lambda i, outcome: done.append(i))
    assert len(calls) == 1 and done == [0]  # the second trial never started
    assert runner.stop and runner.stop.reason == "unsafe stop"


def test_a_probe_leaving_the_amplifier_enabled_aborts_the_calibration(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(calibration, "run_probe", lambda *args, **kwargs: _ending(0.0, True))
    runner = DaemonRunner(pause_s=0.0, handle_signals=False)
    spec = TrialSpec("probe", None, load_config(None, []))
    with pytest.raises(SeatctlError, match=r"the identification trial ended with 0.0 A, "
                       r"amplifier enabled=True; calibration aborted"):  # fmt: skip
        runner.probe(spec, 1.0, 1.0)
    assert runner.stopped_by == "unsafe stop"
