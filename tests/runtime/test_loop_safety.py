"""Safety paths found in review: bad samples, slow compute, a stop during activation."""

from __future__ import annotations

import math

import numpy as np

from drivers.sim import SimBackend
from hal import Sample, SampleStatus
from seatctl.config import load_config
from seatctl.kernels.control.controller import Controller
from seatctl.kernels.control.estimator import (
    ESTIMATE_SIZE,
    estimator_finish_calibration,
    estimator_params,
    new_estimator_state,
)
from seatctl.kernels.tick import TickInputs, TickOutputs, TickParams, TickState, control_tick
from seatctl.kernels.watchdog import is_latched, new_watchdog_state, trip_counts, watchdog_params
from seatctl.runtime.backends import context_for
from seatctl.runtime.clock import VirtualClock
from seatctl.runtime.loop import StopFlag, run_daemon


def _pipeline(controller: str = "abcc"):  # type: ignore[no-untyped-def]
    config = load_config(None, [f"controller.name={controller}"])
    ctrl = Controller(config)
    ep = estimator_params(config.estimator, config.runtime.period_s)
    est_state = new_estimator_state()
    estimator_finish_calibration(est_state)
    wp, wd_state = watchdog_params(config.watchdog), new_watchdog_state()
    est = np.zeros(ESTIMATE_SIZE)

    def tick(acc_seat: float, acc_base: float, rel_disp: float) -> float:
        return float(
            control_tick(
                TickParams(ep, ctrl.params, wp),
                TickState(est_state, ctrl.state, wd_state),
                TickInputs(True, 0.0, acc_seat, acc_base, rel_disp, False, False),
                TickOutputs(est, ctrl.record),
            )
        )

    return tick, est_state, ctrl, wd_state


def test_a_nan_sample_trips_and_never_reaches_the_estimator() -> None:
    tick, est_state, ctrl, wd_state = _pipeline()
    w = 2 * math.pi * 2.0
    for k in range(500):
        t = k * 0.001
        tick(-w * w * 0.008 * math.sin(w * t), 0.0, 0.001 * math.sin(w * t))
    assert tick(math.nan, 0.0, 0.0) == 0.0
    assert trip_counts(wd_state)["out_of_range"] == 1
    assert np.all(np.isfinite(est_state))
    assert np.all(np.isfinite(ctrl.state))
    outputs = [tick(-w * w * 0.008 * math.sin(w * k * 0.001), 0.0,
                    0.001 * math.sin(w * k * 0.001)) for k in range(500, 1500)]  # fmt: skip
    assert not is_latched(wd_state)
    assert np.all(np.isfinite(est_state))
    # Still controlling (current varies), not stuck at a constant bias.
    assert np.ptp(outputs[100:]) > 0.5


def test_an_implausible_sample_trips_and_is_kept_out_of_the_estimator() -> None:
    tick, est_state, _, wd_state = _pipeline()
    before = est_state.copy()
    assert tick(500.0, 0.0, 0.0) == 0.0  # |a| beyond 50 m/s^2
    assert trip_counts(wd_state)["out_of_range"] == 1
    assert np.array_equal(est_state, before)


class _SlowWrite:
    """Makes every amplifier write take longer than a control period (of virtual time)."""

    def __init__(self, backend: SimBackend, clock: VirtualClock, seconds: float) -> None:
        port = backend.current
        original = port.write
        self.values: list[float] = []

        def write(current_a: float) -> None:
            self.values.append(current_a)
            clock.advance(round(seconds * 1e9))
            original(current_a)

        port.write = write  # type: ignore[method-assign]


def test_compute_longer_than_a_period_every_tick_reaches_the_overrun_trip() -> None:
    overrides = ["controller.name=passive", "controller.passive_current_a=1.0",
                 "runtime.clock=virtual", "estimator.offset_window_s=0.01"]  # fmt: skip
    config = load_config(None, overrides)
    backend = SimBackend.from_context(context_for(SimBackend, config))
    clock = VirtualClock()
    slow = _SlowWrite(backend, clock, 1.5 * config.runtime.period_s)
    result = run_daemon(config, duration_s=0.05, backend=backend, clock=clock,
                        handle_signals=False)  # fmt: skip
    assert result.watchdog_trips["overrun"] >= 1
    # After the 10th consecutive slow tick nothing but 0 A goes out.
    loop_writes = slow.values[-40:]
    assert loop_writes[-1] == 0.0
    assert max(loop_writes[15:]) == 0.0


def test_a_stop_during_activation_never_enables_the_amplifier() -> None:
    config = load_config(None, ["runtime.clock=virtual", "controller.name=passive",
                                "controller.passive_current_a=1.0"])  # fmt: skip
    backend = SimBackend.from_context(context_for(SimBackend, config))
    enabled: list[bool] = []
    original = backend.current.enable

    def enable() -> None:
        enabled.append(True)
        original()

    backend.current.enable = enable  # type: ignore[method-assign]
    stop = StopFlag()
    stop.set("SIGTERM")
    result = run_daemon(config, duration_s=1.0, backend=backend, stop=stop, handle_signals=False)
    assert result.stopped_by == "SIGTERM"
    assert enabled == []
    assert not backend.current.enabled
    assert backend.current.last_written_a == 0.0


def test_sample_dataclass_is_what_the_sim_backend_hands_out() -> None:
    config = load_config(None, [])
    backend = SimBackend.from_context(context_for(SimBackend, config))
    sample = backend.sensors.read(0.0)
    assert isinstance(sample, Sample)
    assert backend.sensors.read(0.0) is None  # never the same sample twice


def test_samples_flagged_faulty_by_their_source_force_zero_current() -> None:
    overrides = ["controller.name=passive", "controller.passive_current_a=1.0",
                 "runtime.clock=virtual"]  # fmt: skip
    config = load_config(None, overrides)
    backend = SimBackend.from_context(context_for(SimBackend, config))
    writes: list[float] = []
    original = backend.current.write

    def write(current_a: float) -> None:
        writes.append(current_a)
        original(current_a)

    backend.current.write = write  # type: ignore[method-assign]

    def hook(tick: int) -> None:
        if tick == 300:
            backend.sensors.status_bits = int(SampleStatus.SENSOR_FAULT)

    result = run_daemon(config, duration_s=0.4, backend=backend, tick_hook=hook,
                        handle_signals=False)  # fmt: skip
    assert result.watchdog_trips["out_of_range"] == 1
    loop = writes[-400:]
    assert loop[250] == 1.0
    assert max(loop[301:]) == 0.0
