"""The daemon on the virtual clock is the simulator (docs/design.md 2 and 8).

``run_daemon`` with ``runtime.clock=virtual`` drives the sim backend one tick at a time
from Python; ``simulate`` runs the whole excitation in one compiled loop. Both call the
same kernels, so the metrics of the two are the same numbers.
"""

from __future__ import annotations

import math

import pytest

from seatctl.config import load_config
from seatctl.kernels.simulation import simulate
from seatctl.runtime.loop import run_daemon

DURATION_S = 5.0


@pytest.mark.parametrize("excitation", ["em3", "harmonic"])
@pytest.mark.parametrize("controller", ["passive", "skyhook", "abc", "abcc", "mpc"])
def test_virtual_clock_run_gives_simulate_metrics(controller: str, excitation: str) -> None:
    config = load_config(
        None,
        [
            f"controller.name={controller}",
            "controller.passive_current_a=0.7",
            f"excitation.name={excitation}",
            f"excitation.duration_s={DURATION_S}",
            "excitation.seed=11",
            "runtime.clock=virtual",
        ],
    )
    daemon = run_daemon(config, duration_s=DURATION_S, handle_signals=False)
    offline = simulate(config).metrics.to_dict()

    assert daemon.ticks == round(DURATION_S / config.runtime.period_s)
    assert set(daemon.metrics) == set(offline)
    # A run that never moved would match trivially; this one shook the seat.
    assert offline["fw_rms"] > 0.05
    for key, expected in offline.items():
        got = daemon.metrics[key]
        if math.isnan(expected):
            assert math.isnan(got), key
            continue
        scale = max(abs(expected), 1e-300)
        assert abs(got - expected) / scale < 1e-9, (key, got, expected)
