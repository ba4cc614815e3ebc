"""The identification trial: its current pattern, the gate under the watchdog, the daemon run."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drivers.sim import SimBackend
from hal import AmplifierStatus, Backend, CurrentPort, SensorPort
from seatctl.config import Config, load_config, with_overrides
from seatctl.runtime.backends import context_for
from seatctl.studies.delay_probe import (
    MAX_HOLD_S,
    MIN_HOLD_S,
    ProbeBackend,
    probe_config,
    probe_pattern,
    run_probe,
)

PERIOD_S = 0.001


def _holds(pattern: np.ndarray) -> list[int]:
    edges = np.flatnonzero(np.diff(pattern) != 0.0) + 1
    return list(np.diff(edges))


def test_pattern_alternates_between_zero_and_i_max_after_a_lead_at_zero() -> None:
    pattern = probe_pattern(20000, PERIOD_S, 1.5, seed=4, lead_s=2.0)
    assert set(np.unique(pattern)) == {0.0, 1.5}
    assert not pattern[:2000].any() and pattern[2000] == 1.5
    holds = _holds(pattern)
    assert len(holds) > 100  # many switches to time
    assert min(holds) >= round(MIN_HOLD_S / PERIOD_S)
    assert max(holds) <= round(MAX_HOLD_S / PERIOD_S)
    # Holds of every length in the range, not a period the 2 Hz motion could alias with.
    assert np.std(holds) > 0.2 * np.mean(holds)


def test_pattern_is_reproducible_by_its_seed() -> None:
    a = probe_pattern(5000, PERIOD_S, 2.0, seed=1)
    assert np.array_equal(a, probe_pattern(5000, PERIOD_S, 2.0, seed=1))
    assert not np.array_equal(a, probe_pattern(5000, PERIOD_S, 2.0, seed=2))


class _Port(CurrentPort):
    def __init__(self) -> None:
        self.written: list[float] = []
        self.enabled = False

    def write(self, current_a: float) -> None:
        self.written.append(current_a)

    def enable(self) -> None:
        self.enabled = True

    def safe(self) -> None:
        self.enabled = False
        self.written.append(0.0)

    def status(self) -> AmplifierStatus:
        return AmplifierStatus(enabled=self.enabled)


class _Sensors(SensorPort):
    def read(self, timeout_s: float) -> None:
        return None


class _Backend(Backend):
    """A far end that only keeps what it was told, for the gate alone."""

    def __init__(self) -> None:
        self.port = _Port()
        self._sensors = _Sensors()

    @classmethod
    def from_context(cls, context: Any, **options: Any) -> _Backend:
        return cls()

    @property
    def sensors(self) -> _Sensors:
        return self._sensors

    @property
    def current(self) -> _Port:
        return self.port

    def open(self) -> None:
        pass

    def close(self) -> None:
        self.port.safe()


@settings(max_examples=200, deadline=None)
@given(
    allowed=st.lists(
        st.one_of(st.floats(0.0, 2.0), st.just(0.0), st.just(float("nan"))),
        min_size=1,
        max_size=60,
    ),
    seed=st.integers(0, 1000),
)
def test_gate_never_writes_more_than_the_watchdog_allowed(allowed: list[float], seed: int) -> None:
    pattern = probe_pattern(len(allowed), PERIOD_S, 2.0, seed, min_hold_s=0.001, max_hold_s=0.005)
    inner = _Backend()
    gated = ProbeBackend(inner, pattern, PERIOD_S)
    gated.current.write(0.0)  # activation: passed through
    gated.current.enable()
    for a in allowed:
        gated.current.write(a)
    gated.current.safe()
    loop = inner.port.written[1:-1]
    for k, (a, out) in enumerate(zip(allowed, loop, strict=True)):
        assert 0.0 <= out <= 2.0
        assert out <= pattern[k]
        # What the watchdog allowed, or less; NaN (never sent by the watchdog) gives 0 A.
        assert out <= a if a == a else out == 0.0
    assert inner.port.written[-1] == 0.0 and not inner.port.enabled


def _sim_config(**overrides: object) -> Config:
    base = with_overrides(load_config(), {"runtime.clock": "virtual", **overrides})
    return probe_config(base, 1.0, 4.0, "harmonic")


def test_probe_runs_through_the_daemon_and_ends_safe() -> None:
    config = _sim_config()
    backend = SimBackend.from_context(context_for(SimBackend, config))
    out = run_probe(config, 1.0, 4.0, seed=3, backend=backend)
    assert out.is_complete
    rec = out.record
    assert rec.ticks == 5000
    assert set(np.unique(rec.command_a)) == {0.0, 2.0}
    assert np.all(rec.command_a <= rec.allowed_a)
    assert np.isfinite(rec.acc_seat).all() and np.isfinite(rec.rel_disp).all()
    assert out.final_current_a == 0.0 and not out.amplifier_enabled_at_exit
    assert backend.current.last_written_a == 0.0 and not backend.current.enabled


def test_stale_sensors_during_the_probe_hold_zero_amps_whatever_the_pattern() -> None:
    config = _sim_config()
    backend = SimBackend.from_context(context_for(SimBackend, config))
    stale_from, stale_to = 2000, 2400

    def hook(tick: int) -> None:
        if tick == stale_from:
            backend.stop_sensors()
        elif tick == stale_to:
            backend.resume_sensors()

    out = run_probe(config, 1.0, 4.0, seed=3, backend=backend, tick_hook=hook)
    rec = out.record
    pattern = probe_pattern(5000, PERIOD_S, 2.0, 3, lead_s=1.0)
    held = rec.allowed_a == 0.0
    assert held[stale_from + 10 : stale_to].all()  # the watchdog tripped on stale data
    assert (pattern[held] > 0.0).any()  # ... while the pattern asked for current
    assert not rec.command_a[held].any()  # and the gate wrote 0 A all the same
    assert out.watchdog_trips.get("stale", 0) >= 1


@pytest.mark.parametrize(("delay_s", "lag_s"), [(0.010, 0.010), (0.060, 0.010), (0.020, 0.030)])
def test_probe_and_fit_measure_the_simulated_actuator(delay_s: float, lag_s: float) -> None:
    from seatctl.studies.calibrate_delay import _fit_probe

    config = _sim_config(**{"plant.delay_s": delay_s, "plant.current_lag_s": lag_s})
    out = run_probe(config, 1.0, 4.0, seed=5)
    fit, error = _fit_probe(config, out, 1.0)
    assert error is None and fit is not None
    assert fit.delay_s == pytest.approx(delay_s + lag_s, abs=0.002)
