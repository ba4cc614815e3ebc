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
from seatctl.runtime.backends import context_for
from seatctl.runtime.loop import run_daemon

FAULT_AT, RESUME_AT, TICKS = 300, 350, 600


def test_sim_amplifier_reports_and_logs_es_low_while_the_watchdog_is_latched(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    log_path = tmp_path / "amplifier.log"
    monkeypatch.setenv(APPLIED_LOG_ENV, str(log_path))
    config = load_config(None, ["controller.name=passive", "controller.passive_current_a=1.0",
                                "excitation.name=harmonic", "runtime.clock=virtual"])  # fmt: skip
    backend = SimBackend.from_context(context_for(SimBackend, config))
    port = backend.current
    written: list[float] = []
    enabled: list[bool] = []
    write = port.write

    def keep(current_a: float) -> None:
        written.append(current_a)
        write(current_a)

    port.write = keep  # type: ignore[method-assign]

    def hook(tick: int) -> None:
        enabled.append(port.status().enabled)
        if tick == FAULT_AT:
            backend.stop_sensors()
        elif tick == RESUME_AT:
            backend.resume_sensors()

    result = run_daemon(config, duration_s=TICKS * config.runtime.period_s, backend=backend,
                        tick_hook=hook, handle_signals=False)  # fmt: skip
    assert result.watchdog_trips["stale"] >= 1
    loop = written[-len(enabled) :]  # the loop's writes, after the activation window's
    # Armed, the watchdog passes 1 A and E/S is high; latched, it holds 0 A and E/S is low.
    # (Which ticks are latched depends on overruns too, which a loaded machine can add.)
    assert [current > 0.0 for current in loop] == enabled
    assert enabled[FAULT_AT - 1] and not enabled[RESUME_AT - 1] and enabled[-1]
    lines = log_path.read_text().splitlines()
    writes = [line.split() for line in lines if " write " in line]
    # "<t> write <commanded> applied <applied> enabled <E/S>": 1 A with E/S high, then 0 A
    # with E/S low while latched, then 1 A with E/S high again; the stop is the last word.
    states = [(float(w[2]), w[6]) for w in writes]
    assert (1.0, "1") in states and (0.0, "0") in states
    first_low = states.index((0.0, "0"))
    assert (1.0, "1") in states[first_low:]
    assert lines[-1].split()[1:] == ["safe", "enabled", "0"]
