"""Stalls, sample age and sequence jumps in the daemon's loop (issue 12, items 2, 3, 12).

Drills on :func:`run_daemon` with the sim backend and the virtual clock: a stall is a jump
of virtual time (as a ``kill -STOP`` looks to the loop), a forged sequence number is a
sensor port that rewrites ``seq``. The passive law at a constant 1 A makes "armed" and
"latched" visible as 1 A and 0 A. The real ``kill -STOP`` replays against real processes
are in ``tests/adversarial/test_stall_and_signals.py``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np
import pytest
from loop_drill_support import FAULT_AT, PASSIVE_A, LoopWrites, passive_config

from drivers.sim import SimBackend
from hal import AmplifierStatus, Sample, SensorPort
from seatctl.config import Config, load_config
from seatctl.errors import ConfigError
from seatctl.kernels.control.controller import Controller
from seatctl.kernels.control.estimator import (
    estimator_finish_calibration,
    estimator_params,
    new_estimator_state,
)
from seatctl.kernels.tick import TickParams, TickState, restart_after_stall
from seatctl.kernels.watchdog import is_latched, new_watchdog_state, trip_counts, watchdog_params
from seatctl.runtime.backends import context_for
from seatctl.runtime.clock import VirtualClock
from seatctl.runtime.loop import RunResult, run_daemon
from seatctl.runtime.scheduler import Scheduler
from seatctl.runtime.timing import TimingStats

STALL_NS = 2_000_000_000
REARM = 20


def _run(
    config: Config,
    ticks: int,
    hook: Callable[[SimBackend, VirtualClock, int], None],
    backend: SimBackend | None = None,
) -> tuple[RunResult, list[float]]:
    backend = backend or SimBackend.from_context(context_for(SimBackend, config))
    clock = VirtualClock()
    writes = LoopWrites(backend)
    result = run_daemon(
        config,
        duration_s=ticks * config.runtime.period_s,
        backend=backend,
        clock=clock,
        tick_hook=lambda tick: hook(backend, clock, tick),
        handle_signals=False,
    )
    return result, writes.loop


def _assert_stall_then_rearm(result: RunResult, loop: list[float]) -> None:
    # loop[k] is the write of tick k + 1: tick FAULT_AT + 1 is the one that notices.
    assert loop[FAULT_AT - 1] == PASSIVE_A
    assert loop[FAULT_AT : FAULT_AT + REARM] == [0.0] * REARM, "0 A at once, then the clean run"
    assert loop[FAULT_AT + REARM] == PASSIVE_A, "re-armed after 20 fresh ticks"
    assert result.watchdog_trips["stall"] == 1
    assert result.watchdog_trips["stale"] == 0, "one trip per stall, not a second one"
    assert result.watchdog_trips["overrun"] == 0
    t = result.timing
    assert t["stalls"] == 1
    assert t["longest_stall_s"] == pytest.approx(STALL_NS * 1e-9, abs=0.002)
    assert t["overruns"] == 0 and t["missed_slots"] == 0


def test_time_jump_while_asleep_is_a_stall_with_zero_amps_at_once() -> None:
    def hook(backend: SimBackend, clock: VirtualClock, tick: int) -> None:
        if tick == FAULT_AT:
            clock.advance(STALL_NS)  # stopped after the write, before the next deadline

    result, loop = _run(passive_config(), FAULT_AT + 100, hook)
    _assert_stall_then_rearm(result, loop)


def test_time_jump_between_read_and_write_never_writes_the_old_command() -> None:
    # Stopped after the sample was read: the command computed from it is now 2 s old.
    config = passive_config()
    backend = SimBackend.from_context(context_for(SimBackend, config))
    armed: list[VirtualClock] = []
    status = backend.current.status

    def stopped_here() -> AmplifierStatus:
        if armed:
            armed.pop().advance(STALL_NS)  # once, in the tick after FAULT_AT
        return status()

    backend.current.status = stopped_here  # type: ignore[method-assign]

    def hook(backend: SimBackend, clock: VirtualClock, tick: int) -> None:
        if tick == FAULT_AT:
            armed.append(clock)

    result, loop = _run(config, FAULT_AT + 100, hook, backend=backend)
    _assert_stall_then_rearm(result, loop)


def test_a_late_tick_short_of_the_stall_limit_is_not_a_stall() -> None:
    def hook(backend: SimBackend, clock: VirtualClock, tick: int) -> None:
        if tick == FAULT_AT:
            clock.advance(8 * 1_000_000)  # 8 ms: late, but within stall_periods = 10

    result, loop = _run(passive_config(), FAULT_AT + 50, hook)
    assert result.watchdog_trips["stall"] == 0
    assert min(loop) == PASSIVE_A
    assert result.timing["stalls"] == 0
    # Woken 7 ms after its deadline: an ordinary overrun of 7 slots.
    assert result.timing["overruns"] == 1 and result.timing["missed_slots"] == 7


def test_stall_limit_is_configurable() -> None:
    def hook(backend: SimBackend, clock: VirtualClock, tick: int) -> None:
        if tick == FAULT_AT:
            clock.advance(8 * 1_000_000)

    result, loop = _run(passive_config("watchdog.stall_periods=5"), FAULT_AT + 50, hook)
    assert result.watchdog_trips["stall"] == 1
    assert loop[FAULT_AT] == 0.0


def test_stale_is_judged_by_the_age_of_the_newest_sample() -> None:
    # Sensors silent from tick FAULT_AT: with a 12 ms limit the 12th silent tick is the
    # first at 0 A (the count of timed-out reads no longer matters).
    def hook(backend: SimBackend, clock: VirtualClock, tick: int) -> None:
        if tick == FAULT_AT:
            backend.stop_sensors()

    result, loop = _run(passive_config("watchdog.stale_age_s=0.012"), FAULT_AT + 40, hook)
    assert loop[FAULT_AT : FAULT_AT + 11] == [PASSIVE_A] * 11
    assert loop[FAULT_AT + 11 :] == [0.0] * (len(loop) - FAULT_AT - 11)
    assert result.watchdog_trips["stale"] == 1


def test_stale_age_shorter_than_two_periods_is_refused() -> None:
    config = passive_config("watchdog.stale_age_s=0.0015")
    with pytest.raises(ConfigError, match=r"watchdog\.stale_age_s"):
        run_daemon(config, duration_s=0.01, handle_signals=False)


class _SequenceRewriter(SensorPort):
    """The sim's samples with ``seq`` rewritten by ``rewrite(seq)``."""

    def __init__(self, inner: SensorPort, rewrite: Callable[[int], int]) -> None:
        self.inner = inner
        self.rewrite = rewrite

    def read(self, timeout_s: float) -> Sample | None:
        sample = self.inner.read(timeout_s)
        if sample is None:
            return None
        return dataclasses.replace(sample, seq=self.rewrite(sample.seq))


def _input_paced_run(rewrite: Callable[[int], int]) -> RunResult:
    config = passive_config("runtime.pacing=input")
    backend = SimBackend.from_context(context_for(SimBackend, config))
    port = _SequenceRewriter(backend.sensors, rewrite)
    backend._sensors = port  # type: ignore[assignment]
    return run_daemon(config, duration_s=0.6, backend=backend, handle_signals=False)


def test_forged_sequence_jump_is_a_resync_not_billions_of_missed_slots() -> None:
    forged_at = 600  # one sample 5 905 377 587 ahead, then the real stream again
    result = _input_paced_run(lambda seq: seq + 5_905_377_587 if seq == forged_at else seq)
    t = result.timing
    assert t["missed_slots"] == 0 and t["overruns"] == 0
    assert t["seq_resyncs"] == 2  # the jump ahead, and the way back
    assert sum(result.watchdog_trips.values()) == 0


def test_a_far_end_that_restarts_its_count_is_a_resync() -> None:
    result = _input_paced_run(lambda seq: seq if seq < 600 else seq - 600)
    assert result.timing["seq_resyncs"] == 1
    assert result.timing["missed_slots"] == 0


def test_samples_really_skipped_are_counted_as_missed() -> None:
    # The far end's numbers skip one (a sample the host never saw): a step of 2 in one
    # period is within what a real stream can do (one per period, two for jitter).
    result = _input_paced_run(lambda seq: seq if seq < 600 else seq + 1)
    assert result.timing["missed_slots"] == 1
    assert result.timing["seq_resyncs"] == 0


def test_scheduler_skip_to_now_aims_past_a_stall_without_an_overrun() -> None:
    clock = VirtualClock()
    sched = Scheduler(0.001, clock)
    sched.start()
    assert sched.wait().tick == 0
    clock.advance(2_000_500_000)  # stopped 2 s mid-tick, 1 ms before the next deadline
    assert sched.skip_to_now() == 2000
    timing = sched.wait()
    assert timing.missed == 0 and sched.overruns == 0
    assert timing.deadline_ns > 2_000_500_000
    assert sched.skip_to_now() == 0


def test_timing_counts_a_stall_as_one_event_with_its_duration() -> None:
    timing = TimingStats(0.001)
    timing.record(1e-6, 5e-5, 0)
    timing.record_stall(1.75)
    timing.record_stall(0.02)
    timing.record_resync()
    s = timing.summary()
    assert s["stalls"] == 2 and s["longest_stall_s"] == 1.75
    assert s["stalled_s"] == pytest.approx(1.77)
    assert s["seq_resyncs"] == 1
    assert s["missed_slots"] == 0 and s["overruns"] == 0
    assert timing.snapshot_and_reset_window()["stalls"] == 2
    assert timing.snapshot_and_reset_window()["stalls"] == 0


def test_restart_after_stall_latches_and_restarts_law_and_filters() -> None:
    config = load_config(None, ["controller.name=abcc"])
    ctrl = Controller(config)
    ctrl.state[:] = 3.0
    est_state = new_estimator_state()
    est_state[:] = 0.5
    estimator_finish_calibration(est_state)
    offsets = est_state.copy()
    wd = new_watchdog_state()
    params = TickParams(
        estimator_params(config.estimator, config.runtime.period_s),
        ctrl.params,
        watchdog_params(config.watchdog),
    )
    assert restart_after_stall(params, TickState(est_state, ctrl.state, wd)) == 0.0
    assert is_latched(wd) and trip_counts(wd)["stall"] == 1
    fresh_ctrl = Controller(config).state
    assert np.array_equal(ctrl.state, fresh_ctrl)
    # Offsets measured at activation survive; every filter state is back at rest.
    nonzero = np.nonzero(est_state)[0]
    assert len(nonzero) > 0 and np.all(est_state[nonzero] == offsets[nonzero])
    assert np.count_nonzero(est_state) < np.count_nonzero(offsets)


def test_discard_pending_reads_until_nothing_is_left() -> None:
    backend = SimBackend.from_context(context_for(SimBackend, passive_config()))
    assert backend.sensors.discard_pending() == 1  # the sample of this tick
    assert backend.sensors.read(0.0) is None
    backend.current.write(0.0)
    assert backend.sensors.discard_pending(limit=0) == 0
    assert backend.sensors.read(0.0) is not None
