"""The simulated amplifier tells the truth about E/S while the host's watchdog is latched.

The daemon runs the passive controller at a constant 1 A on the sim backend (virtual
clock); its sensors stop for 50 ticks, which latches the watchdog. While latched the
simulated amplifier must say E/S is low (its status, and the line it logs to
``SEATCTL_SIM_APPLIED_LOG``), as the hardware ports send E/S low; after the re-arm it is
high again.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from drivers.sim import APPLIED_LOG_ENV, SimBackend
from seatctl.config import load_config
from seatctl.runtime.loop import run_daemon

FAULT_AT, RESUME_AT, TICKS = 300, 350, 500


def test_sim_amplifier_reports_and_logs_es_low_while_the_watchdog_is_latched(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    log_path = tmp_path / "amplifier.log"
    monkeypatch.setenv(APPLIED_LOG_ENV, str(log_path))
    config = load_config(None, ["controller.name=passive", "controller.passive_current_a=1.0",
                                "excitation.name=harmonic", "runtime.clock=virtual"])  # fmt: skip
    backend = SimBackend.from_config(config)
    enabled: list[bool] = []

    def hook(tick: int) -> None:
        enabled.append(backend.current.status().enabled)
        if tick == FAULT_AT:
            backend.stop_sensors()
        elif tick == RESUME_AT:
            backend.resume_sensors()

    result = run_daemon(config, duration_s=TICKS * config.runtime.period_s, backend=backend,
                        tick_hook=hook, handle_signals=False)  # fmt: skip
    assert result.watchdog_trips["stale"] == 1
    # enabled[k] is after tick k + 1's write: armed before the fault, latched from the
    # fifth stale tick until the 20th fresh one, armed again after.
    assert all(enabled[:FAULT_AT])
    latched = enabled[FAULT_AT + 4 : RESUME_AT + 19]
    assert latched and not any(latched)
    assert all(enabled[RESUME_AT + 19 :])
    lines = log_path.read_text().splitlines()
    writes = [line.split() for line in lines if " write " in line]
    # "<t> write <commanded> applied <applied> enabled <E/S>": 1 A with E/S high, then 0 A
    # with E/S low while latched, then 1 A with E/S high again; the stop is the last word.
    states = [(float(w[2]), w[6]) for w in writes]
    assert (1.0, "1") in states and (0.0, "0") in states
    first_low = states.index((0.0, "0"))
    assert (1.0, "1") in states[first_low:]
    assert lines[-1].split()[1:] == ["safe", "enabled", "0"]
