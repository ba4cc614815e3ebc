"""The controller daemon: lifecycle and the 1 kHz loop (docs/design.md 8).

configure -> activate -> run -> deactivate -> close, as ros2_control's hardware
lifecycle. Each tick is read -> :func:`seatctl.kernels.tick.control_tick` -> write; the
safe stop (0 A, amplifier disabled) is done by the driver's own ``safe()`` in
:meth:`ControlDaemon.deactivate`, which runs on a normal stop, a signal and any exception.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager, nullcontext
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hal import Backend, SampleStatus
from hal.errors import HalError
from seatctl import __version__
from seatctl.config import Config, evaluation_skip_s
from seatctl.errors import ConfigError
from seatctl.io.channels import HEAD_CHANNELS, TAIL_CHANNELS, channel_offsets, daemon_channels
from seatctl.kernels.control.controller import Controller
from seatctl.kernels.control.estimator import (
    EST_QD,
    EST_X,
    EST_XD,
    EST_ZD,
    ESTIMATE_SIZE,
    estimator_calibrate,
    estimator_finish_calibration,
    estimator_params,
    new_estimator_state,
    offset_window_ticks,
)
from seatctl.kernels.control.params import RECORD_NAMES
from seatctl.kernels.jit import bound_entry
from seatctl.kernels.tick import (
    TickInputs,
    TickOutputs,
    TickParams,
    TickState,
    control_tick,
    restart_after_stall,
)
from seatctl.kernels.watchdog import (
    is_latched,
    new_watchdog_state,
    total_trips,
    trip_counts,
    watchdog_params,
)
from seatctl.runtime.backends import open_backend
from seatctl.runtime.clock import Clock, MonotonicClock, VirtualClock
from seatctl.runtime.log import get_logger
from seatctl.runtime.metrics_buffer import MetricsBuffer
from seatctl.runtime.realtime import apply_realtime, frozen_gc
from seatctl.runtime.scheduler import Scheduler
from seatctl.runtime.sdnotify import SdNotifier
from seatctl.runtime.stop_signals import StopFlag, stop_on_signals
from seatctl.runtime.timing import TimingStats

#: Columns of a daemon recording, one row per tick.
RECORD_CHANNELS: tuple[str, ...] = daemon_channels(RECORD_NAMES)
_AT = channel_offsets(RECORD_CHANNELS)
#: The row's columns the loop fills, by name; the controller's record is one slice.
_T, _SEQ, _ACC_SEAT, _ACC_BASE, _REL_DISP, _I_MEAS, _I_CMD = (_AT[n] for n in HEAD_CHANNELS)
_REC = slice(_AT[RECORD_NAMES[0]], _AT[RECORD_NAMES[-1]] + 1)
(_EST_X, _EST_XD, _EST_ZD, _EST_QD, _WAKE, _COMPUTE, _MISSED, _FRESH, _LATCHED) = (
    _AT[n] for n in TAIL_CHANNELS
)

_AMPLIFIER_FAULT_BITS = int(SampleStatus.AMPLIFIER_THERMAL | SampleStatus.AMPLIFIER_FAULT)
_SENSOR_FAULT_BIT = int(SampleStatus.SENSOR_FAULT)


@dataclass(frozen=True, slots=True)
class RunResult:
    """What a daemon run reports at the end."""

    ticks: int
    duration_s: float
    stopped_by: str
    metrics: dict[str, Any]
    timing: dict[str, Any]
    watchdog_trips: dict[str, int]
    backend_counters: dict[str, int]
    refused_privileges: list[str] = field(default_factory=list)
    record_path: str | None = None
    final_current_a: float = 0.0
    amplifier_enabled_at_exit: bool = False
    #: CLOCK_MONOTONIC [s] when activation ended and when the first control tick wrote.
    activated_monotonic_s: float = math.nan
    first_tick_monotonic_s: float = math.nan
    #: From the creation of this process to the first control tick [s].
    startup_s: float = math.nan
    #: The recording's first error (disk full, I/O error), empty when it succeeded.
    record_error: str = ""
    #: Rows on disk and blocks lost, when recording.
    record_rows_written: int = 0
    record_dropped_blocks: int = 0
    #: The law's estimate of the seated mass at the end of the run [kg] (None: no such law).
    mass_estimate_kg: float | None = None


class ControlDaemon:
    """The controller daemon around one backend.

    Parameters
    ----------
    config
        Resolved configuration.
    backend
        The HAL backend (built with :func:`open_backend` unless a test passes its own).
    clock
        Time source; defaults to the monotonic clock, or a virtual clock when
        ``runtime.clock`` is ``virtual``.
    recorder
        Optional object with ``append(row)`` and ``close()`` (see
        :mod:`seatctl.runtime.recorder`).
    telemetry
        Optional object with ``append(row, watchdog_state)`` (see
        :mod:`seatctl.runtime.telemetry`).
    """

    def __init__(
        self,
        config: Config,
        backend: Backend,
        clock: Clock | None = None,
        recorder: Any = None,
        telemetry: Any = None,
    ) -> None:
        self.config = config
        self.backend = backend
        self.log = get_logger("seatctl.daemon")
        period_s = config.runtime.period_s
        self.is_virtual = config.runtime.clock == "virtual"
        if clock is None:
            clock = VirtualClock() if self.is_virtual else MonotonicClock(config.runtime.spin_s)
        self.clock = clock
        self.scheduler = Scheduler(period_s, clock)
        self.controller = Controller(config)
        self.est_params = estimator_params(config.estimator, period_s)
        self.est_state = new_estimator_state()
        if config.watchdog.stale_age_s < 2.0 * period_s:
            # Newest-sample ages reach a period between two samples on time: a shorter
            # limit would trip on every frame a little late.
            raise ConfigError(
                "watchdog.stale_age_s",
                f"{config.watchdog.stale_age_s} s is shorter than two periods "
                f"(runtime.period_s = {period_s} s)",
                f">= {2.0 * period_s}",
            )
        self.wd_params = watchdog_params(config.watchdog)
        self.wd_state = new_watchdog_state()
        self.estimate = np.zeros(ESTIMATE_SIZE)
        # The state and outputs the tick is called with, built once around the arrays
        # above, which keep their identity for the daemon's life.
        self.tick_state = TickState(self.est_state, self.controller.state, self.wd_state)
        self.tick_outputs = TickOutputs(self.estimate, self.controller.record)
        self.timing = TimingStats(period_s)
        self.metrics_buffer = MetricsBuffer()
        self.recorder = recorder
        self.recorder_stats: Any = None
        self.telemetry = telemetry
        self.row = np.zeros(len(RECORD_CHANNELS))
        # Children (fake peers, load generators) must not speak for this service.
        self.notifier = SdNotifier(log=self.log, unset_environment=True)
        self.input_paced = config.runtime.pacing == "input"
        self._warm_up()
        self.active = False
        self.ticks = 0
        self.refused: list[str] = []
        self.last_current_a = 0.0
        self.activated_monotonic_s = math.nan
        self.first_tick_monotonic_s = math.nan
        # On self.clock [ns]: the last write and the last sample of activation, where the
        # loop's stall and sample-age accounting start.
        self._last_write_ns = 0
        self._last_sample_ns = 0

    def _warm_up(self) -> None:
        # The first call of a cached kernel loads its machine code (tens of ms); do it on
        # scratch copies now, not on the first tick of the run.
        params = self.tick_params()
        scratch = TickState(*(vector.copy() for vector in self.tick_state))
        outputs = TickOutputs(*(vector.copy() for vector in self.tick_outputs))
        inputs = TickInputs(True, 0.0, 0.0, 0.0, 0.0, False, False)
        bound_entry(control_tick, params, scratch, inputs, outputs)(
            params, scratch, inputs, outputs
        )
        bound_entry(restart_after_stall, params, scratch)(params, scratch)
        total_trips(self.wd_state)
        is_latched(self.wd_state)

    def tick_params(self) -> TickParams:
        """The parameters of the tick as they stand (a run binds them at its start)."""
        return TickParams(self.est_params, self.controller.params, self.wd_params)

    # -- lifecycle -------------------------------------------------------------------
    @contextmanager
    def realtime_section(self) -> Iterator[None]:
        """Real-time settings for the loop thread, asked for before activation.

        SCHED_FIFO, affinity, mlockall and the gc freeze are set up here, before the
        amplifier is enabled: set up later, between enable and the first tick, they could
        stall the 0 A stream past the far end's 50 ms heartbeat.
        """
        rt = self.config.runtime
        self.refused = apply_realtime(rt.rt_priority, rt.cpu, rt.lock_memory, self.log)
        # A backend's helper thread shares the GIL (the recorder has its own process):
        # hand it back within half a tick instead of CPython's default 5 ms.
        previous_switch = sys.getswitchinterval()
        sys.setswitchinterval(min(previous_switch, rt.period_s / 2))
        try:
            with frozen_gc() if rt.freeze_gc else nullcontext():
                yield
        finally:
            sys.setswitchinterval(previous_switch)

    def activate(self, stop: StopFlag | None = None) -> None:
        """Open the link, measure sensor offsets at rest with 0 A, enable the amplifier.

        A stop asked for during the offset window ends activation before anything is
        enabled.
        """
        self.backend.open()
        self.active = True
        current = self.backend.current
        current.safe()
        rest_ticks = offset_window_ticks(self.config.estimator, self.config.runtime.period_s)
        sensors = self.backend.sensors
        timeout = self._read_timeout()
        self.scheduler.start()
        seen = 0
        # Bounded: a dead link must not hang activation forever.
        for _ in range(rest_ticks * 4 + 1000):
            if seen >= rest_ticks or (stop is not None and stop):
                break
            if not self.input_paced:
                self.scheduler.wait()
            sample = sensors.read(timeout)
            if sample is not None and all(
                math.isfinite(v) for v in (sample.acc_seat, sample.acc_base, sample.rel_disp)
            ):
                estimator_calibrate(
                    self.est_state, sample.acc_seat, sample.acc_base, sample.rel_disp
                )
                seen += 1
                self._last_sample_ns = self.clock.now_ns()
            current.write(0.0)
            self._last_write_ns = self.clock.now_ns()
        if stop is not None and stop:
            return
        if seen < rest_ticks:
            raise HalError(
                f"backend '{self.config.backend.name}': only {seen} of {rest_ticks} sensor "
                "samples arrived during activation; is the far end (the target, the board, "
                "or seatctl fake-target) running and sending to this host?"
            )
        estimator_finish_calibration(self.est_state)
        current.enable()
        self.activated_monotonic_s = time.monotonic()
        self.notifier.ready(status="activated")
        self.log.info(
            "activated",
            backend=self.config.backend.name,
            controller=self.config.controller.name,
            offset_samples=seen,
        )

    def deactivate(self) -> None:
        """0 A and amplifier disabled, through the driver; safe to call twice.

        If the driver's ``safe()`` raises, the daemon stays marked active (so a second
        call tries again) and :meth:`close` makes the backend safe once more.
        """
        if not self.active:
            return
        try:
            self.backend.current.safe()
            self.active = False
            self.last_current_a = 0.0
        finally:
            self.notifier.stopping()

    def close(self) -> None:
        """Release the link and the recording (the backend's close makes safe again)."""
        try:
            self.backend.close()
        finally:
            if self.recorder is not None:
                # After the safe stop: a slow or failed recording never delays 0 A.
                self.recorder_stats = self.recorder.close()
            self.notifier.close()

    # -- the loop --------------------------------------------------------------------
    def _read_timeout(self) -> float:
        if self.is_virtual:
            return 0.0
        if self.input_paced:
            return self.config.runtime.input_timeout_s
        return 0.0

    def run(
        self, max_ticks: int | None, stop: StopFlag, tick_hook: Callable[[int], None] | None = None
    ) -> str:
        """Run ticks until ``max_ticks`` or ``stop``; returns why it stopped.

        Parameters
        ----------
        max_ticks
            Number of ticks to run; ``None`` runs until stopped.
        stop
            Checked once per tick.
        tick_hook
            Called after each tick's write (tests and fault drills inject faults here).
        """
        rt = self.config.runtime
        status_every = max(1, int(rt.status_interval_s / rt.period_s))
        ping_s = self.notifier.ping_interval_s()
        ping_every = max(1, int(ping_s / rt.period_s)) if ping_s else 0
        return self._loop(max_ticks, stop, tick_hook, status_every, ping_every)

    def _loop(
        self,
        max_ticks: int | None,
        stop: StopFlag,
        tick_hook: Callable[[int], None] | None,
        status_every: int,
        ping_every: int,
    ) -> str:
        backend = self.backend
        sensors = backend.sensors
        current_port = backend.current
        scheduler = self.scheduler
        now_ns = self.clock.now_ns
        perf = time.perf_counter
        timeout = self._read_timeout()
        params, state, outputs = self.tick_params(), self.tick_state, self.tick_outputs
        # Bound once per run to these very bundles: the dispatcher's per-call type
        # resolution of the bundles costs several times what the tick computes.
        at_rest = TickInputs(True, 0.0, 0.0, 0.0, 0.0, False, False)
        step = bound_entry(control_tick, params, state, at_rest, outputs)
        restart = bound_entry(restart_after_stall, params, state)
        wd_state = self.wd_state
        est, rec = self.estimate, self.controller.record
        row = self.row
        recorder = self.recorder
        telemetry = self.telemetry
        buffer = self.metrics_buffer
        timing = self.timing
        period_s = self.config.runtime.period_s
        period_ns = round(period_s * 1e9)
        stall_ns = self.config.watchdog.stall_periods * period_ns
        stale_ns = round(self.config.watchdog.stale_age_s * 1e9)
        input_paced = self.input_paced
        # Virtual time moves only when the scheduler sleeps: on the virtual clock every
        # tick takes its slot, whatever the pacing.
        clock_paced = not input_paced or self.is_virtual
        # How long a read may wait for its packet: up to the timeout, but never past the
        # moment the newest sample turns stale, so a missing stream trips on time.
        bounded_wait = input_paced and not self.is_virtual
        nan = math.nan
        scheduler.start()
        tick = 0
        last_seq = -1
        last_compute_s = 0.0
        end_ns = self._last_write_ns
        # When the last command was decided: a stop inside the write (or anywhere after the
        # last check) shows as lateness of the next tick, measured from here.
        decided_ns = end_ns
        fresh_ns = self._last_sample_ns
        while max_ticks is None or tick < max_ticks:
            if stop:
                return stop.reason or "stop"
            if clock_paced:
                timing_info = scheduler.wait()
                wake_latency_s, missed = timing_info.wake_latency_s, timing_info.missed
                # The sleep the loop meant to take: to its deadline, never above a period.
                planned_ns = min(max(timing_info.deadline_ns - end_ns, 0), period_ns)
            else:
                wake_latency_s, missed, planned_ns = 0.0, 0, 0
            start_ns = now_ns()
            # How far behind its own plan the loop runs: a process stopped (kill -STOP, a
            # suspended VM, a debugger) comes back here with samples of a seat long gone.
            behind_ns = start_ns - decided_ns - planned_ns
            stalled = behind_ns > stall_ns
            t_read = perf()
            if stalled:
                # Nothing read: the stall trip below covers what the loop missed, and the
                # newest sample's age starts again from here (no second, stale trip).
                sample = None
                read_ns = fresh_ns = start_ns
            else:
                wait_s = timeout
                if bounded_wait:
                    left_s = (fresh_ns + stale_ns - start_ns) * 1e-9
                    if 0.0 < left_s < wait_s:
                        wait_s = left_s
                sample = sensors.read(wait_s)
                read_ns = now_ns()
                # A read lasts as long as it may wait; beyond that the host was not running.
                over_ns = read_ns - start_ns - round(wait_s * 1e9)
                if over_ns > 0:
                    behind_ns += over_ns
                if input_paced:
                    # Paced by the target: waiting for its packet is the period, not compute.
                    t_read = perf()
            fresh = sample is not None
            amplifier_fault = False
            if sample is not None:
                acc_seat, acc_base, rel_disp = sample.acc_seat, sample.acc_base, sample.rel_disp
                if sample.status & _SENSOR_FAULT_BIT:
                    # The source says these values are bad: the watchdog trips on them as
                    # implausible, and they never reach the estimator.
                    acc_seat = acc_base = rel_disp = nan
                amplifier_fault = bool(sample.status & _AMPLIFIER_FAULT_BITS)
                if input_paced and last_seq >= 0:
                    missed = _missed_by_sequence(
                        sample.seq - last_seq, read_ns - fresh_ns, period_ns, timing
                    )
                last_seq = sample.seq
                fresh_ns = read_ns
            else:
                acc_seat = acc_base = rel_disp = nan
            sample_age_s = (read_ns - fresh_ns) * 1e-9
            status = current_port.status()
            if status.thermal_fault or status.fault:
                amplifier_fault = True
            # A loop that keeps computing for longer than a period is late every tick even
            # when the skip-ahead scheduler reports no missed slot on some of them.
            overrun = not stalled and (missed > 0 or last_compute_s > period_s)
            current = step(
                params,
                state,
                TickInputs(
                    fresh,
                    sample_age_s,
                    acc_seat,
                    acc_base,
                    rel_disp,
                    overrun,
                    amplifier_fault,
                ),
                outputs,
            )
            if not stalled:
                # Stopped between the read and here: the command is from an old sample.
                behind_ns += now_ns() - read_ns
                stalled = behind_ns > stall_ns
            if stalled:
                current = restart(params, state)
                sensors.discard_pending()
                skipped = scheduler.skip_to_now() if clock_paced else 0
                timing.record_stall(behind_ns * 1e-9)
                # Slots without a row, so that a recording's time axis stays whole.
                missed = missed + skipped if clock_paced else behind_ns // period_ns
                last_seq = -1  # the far end's numbers went on without us
                fresh_ns = now_ns()  # the stall trip already covers the data it skipped
            decided_ns = now_ns()
            latched = is_latched(wd_state)
            # After the tick: the command that carries a fresh trip already says so.
            backend.report_host_state(latched, total_trips(wd_state))
            current_port.write(current)
            compute_s = perf() - t_read
            end_ns = now_ns()
            # The overrun rule reads the loop's own clock: on the virtual clock a slow
            # machine (a loaded CI host) must not turn into overruns of a virtual run.
            compute_ns = end_ns - (read_ns if input_paced else start_ns)
            last_compute_s = 0.0 if stalled else compute_ns * 1e-9
            self.last_current_a = current
            timing.record(wake_latency_s, compute_s, 0 if stalled else missed)
            if fresh:
                buffer.append(acc_seat, acc_base, rel_disp, current)
            if recorder is not None or telemetry is not None:
                row[_T] = tick * period_s
                row[_SEQ] = sample.seq if sample is not None else -1
                row[_ACC_SEAT] = acc_seat
                row[_ACC_BASE] = acc_base
                row[_REL_DISP] = rel_disp
                row[_I_MEAS] = sample.i_meas if sample is not None else nan
                row[_I_CMD] = current
                row[_REC] = rec
                row[_EST_X] = est[EST_X]
                row[_EST_XD] = est[EST_XD]
                row[_EST_ZD] = est[EST_ZD]
                row[_EST_QD] = est[EST_QD]
                row[_WAKE] = wake_latency_s
                row[_COMPUTE] = compute_s
                row[_MISSED] = missed
                row[_FRESH] = 1.0 if fresh else 0.0
                row[_LATCHED] = 1.0 if latched else 0.0
                if recorder is not None:
                    recorder.append(row)
                if telemetry is not None:
                    telemetry.append(row, wd_state)
            tick += 1
            self.ticks = tick
            if ping_every and tick % ping_every == 0:
                self.notifier.watchdog()
            if tick % status_every == 0:
                self._report_window()
            if tick == 1 and self.first_tick_monotonic_s != self.first_tick_monotonic_s:
                self.first_tick_monotonic_s = time.monotonic()  # NaN until the first tick
            if tick_hook is not None:
                tick_hook(tick)
        return "duration"

    def _report_window(self) -> None:
        window = self.timing.snapshot_and_reset_window()
        trips = trip_counts(self.wd_state)
        if self.telemetry is not None:
            self.telemetry.publish_counters(self.backend.counters())
        self.log.info("loop", total_ticks=self.ticks, trips=sum(trips.values()), **window)
        wake = window.get("wake_p99_s", math.nan)
        compute = window.get("compute_p99_s", math.nan)
        self.notifier.status(
            f"ticks={self.ticks} wake_p99={wake * 1e6:.0f}us compute_p99={compute * 1e6:.0f}us "
            f"overruns={self.timing.overruns} trips={sum(trips.values())} "
            f"i={self.last_current_a:.2f}A"
        )


def _missed_by_sequence(step: int, elapsed_ns: int, period_ns: int, timing: TimingStats) -> int:
    """Samples the far end sent that the loop never served, from a sequence step.

    Input pacing has no slot grid of its own: falling behind shows as sequence numbers
    skipped. Only a step the time since the previous sample allows counts (one sample
    per period, plus two for jitter); a larger one, or one backwards, is a far end that
    started its count again or a forged number, and counts as a resync, never as
    billions of missed slots.
    """
    if step == 1:
        return 0
    if 1 < step <= elapsed_ns // period_ns + 2:
        return step - 1
    timing.record_resync()
    return 0


def run_daemon(
    config: Config,
    *,
    duration_s: float | None = None,
    record: str | Path | None = None,
    backend: Backend | None = None,
    clock: Clock | None = None,
    stop: StopFlag | None = None,
    tick_hook: Callable[[int], None] | None = None,
    handle_signals: bool = True,
) -> RunResult:
    """Configure, activate, run and safely stop the daemon; the library face of ``run``.

    Parameters
    ----------
    config
        Resolved configuration.
    duration_s
        Run time after activation [s]; ``None`` runs until a signal or ``stop``.
    record
        HDF5 file to record every tick into.
    backend, clock
        Overrides for tests (default: the configured backend and clock).
    stop
        External stop flag; every terminating signal also sets it when ``handle_signals``
        (:mod:`seatctl.runtime.stop_signals`).
    tick_hook
        Called after every tick (fault injection in tests).
    handle_signals
        Install the stop handlers while the daemon runs (only possible in the main
        thread); a caller that prints a summary installs them itself, around the printing
        too, and passes False.

    Returns
    -------
    RunResult
        Metrics, timing figures, watchdog trips and backend counters.
    """
    from seatctl.metrics.summary import compute_metrics
    from seatctl.runtime.startup import process_start_monotonic_s

    period_s = config.runtime.period_s
    recorder = None
    if record is not None:
        from seatctl.runtime.recorder import Recorder, config_attrs

        attrs = config_attrs(config)
        attrs.update(
            seatctl_version=__version__,
            backend=config.backend.name,
            controller=config.controller.name,
            excitation=config.excitation.name,
        )
        recorder = Recorder(
            Path(record),
            RECORD_CHANNELS,
            attrs,
            flush_interval_s=config.recorder.flush_interval_s,
            period_s=period_s,
            # On the virtual clock the loop outruns any disk: wait for it.
            drop_when_behind=config.runtime.clock != "virtual",
            log=get_logger("seatctl.recorder"),
            avoid_cpu=config.runtime.cpu,
        )
    # A caller's own clock is a drill on simulated time: nobody watches it live.
    telemetry = _open_telemetry(config) if clock is None else None
    try:
        if backend is None:
            backend = open_backend(config)
        daemon = ControlDaemon(config, backend, clock=clock, recorder=recorder, telemetry=telemetry)
        if recorder is not None:
            # The recorder process started above, in parallel with the kernels' loading;
            # its file must exist before anything is energised.
            recorder.wait_ready()
    except BaseException:
        if recorder is not None:
            recorder.close()
        if telemetry is not None:
            telemetry.close()
        raise
    stop = stop if stop is not None else StopFlag()
    max_ticks = None if duration_s is None else int(round(duration_s / period_s))
    stopped_by = "error"
    start = time.monotonic()
    guard = stop_on_signals(stop) if handle_signals else nullcontext()
    with guard:
        try:
            with daemon.realtime_section():
                daemon.activate(stop)
                if stop:
                    stopped_by = stop.reason or "stop"
                else:
                    stopped_by = daemon.run(max_ticks, stop, tick_hook)
        finally:
            try:
                daemon.deactivate()
            finally:
                daemon.close()
                if telemetry is not None:
                    telemetry.close()
    data = daemon.metrics_buffer.array()
    metrics: dict[str, Any] = {}
    skip_s = evaluation_skip_s(config)
    if len(data) > int(skip_s / period_s) + 10:
        metrics = compute_metrics(
            data[:, 0],
            1.0 / period_s,
            acc_base=data[:, 1],
            rel_disp=data[:, 2],
            current=data[:, 3],
            skip_s=skip_s,
            mtvv_window_s=config.metrics.mtvv_window_s,
        ).to_dict()
    status = backend.current.status()
    return RunResult(
        ticks=daemon.ticks,
        duration_s=time.monotonic() - start,
        stopped_by=stopped_by,
        metrics=metrics,
        timing=daemon.timing.summary(),
        watchdog_trips=trip_counts(daemon.wd_state),
        backend_counters=backend.counters(),
        refused_privileges=daemon.refused,
        record_path=str(record) if record is not None else None,
        final_current_a=daemon.last_current_a,
        amplifier_enabled_at_exit=status.enabled,
        activated_monotonic_s=daemon.activated_monotonic_s,
        first_tick_monotonic_s=daemon.first_tick_monotonic_s,
        startup_s=daemon.first_tick_monotonic_s - process_start_monotonic_s(),
        record_error=daemon.recorder_stats.writer_error if daemon.recorder_stats else "",
        record_rows_written=daemon.recorder_stats.rows_written if daemon.recorder_stats else 0,
        record_dropped_blocks=(
            daemon.recorder_stats.dropped_blocks if daemon.recorder_stats else 0
        ),
        mass_estimate_kg=daemon.controller.mass_estimate_kg(),
    )


def _open_telemetry(config: Config) -> Any:
    # Live telemetry only on the real clock: a virtual run has no live viewer.
    from seatctl.runtime.telemetry import Telemetry, resolve_socket_path

    path = resolve_socket_path(config.runtime.telemetry_socket)
    if path is None or config.runtime.clock != "real":
        return None
    rt, wd = config.runtime, config.watchdog
    header = {
        "seatctl_version": __version__,
        "period_s": rt.period_s,
        "backend": config.backend.name,
        "controller": config.controller.name,
        "excitation": config.excitation.name,
        "i_max_a": min(wd.i_max_a, 2.0),
        "rel_disp_limit_m": wd.rel_disp_limit_m,
        "mass_kg": config.plant.mass_kg,
        "skip_s": evaluation_skip_s(config),
    }
    return Telemetry(path, RECORD_CHANNELS, header)
