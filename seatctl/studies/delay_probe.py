"""The delay-identification trial: a known current pattern played through the real daemon.

The seat runs under the same excitation as the tau_c sweep (the rig's shaker on its 2 Hz
harmonic, or the simulated plant's). The daemon runs the ``passive`` law at I_max with
the watchdog active; between the watchdog and the driver sits :class:`ProbeBackend`,
which writes ``min(watchdog output, pattern[k])``. The pattern switches between 0 A and
I_max at random instants (:func:`probe_pattern`), so the seat's acceleration shows when
each switch reached the damper's force. The gate can only lower what the watchdog
allowed: a trip, stale sensors or the safe stop still mean 0 A, and the safe stop
(``safe()``) and everything else go to the real driver unchanged.

The gate records, per loop tick, the sample read and the current written after it;
:func:`seatctl.studies.delay_fit.fit_actuator_delay` fits the delay from that record.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Self

import numpy as np
from numpy.typing import NDArray

from hal import AmplifierStatus, Backend, CurrentPort, Sample, SensorPort
from seatctl.config import Config, with_overrides
from seatctl.errors import UsageError
from seatctl.studies.trial_ending import ending_fields

#: Shortest and longest hold of one level of the pattern [s]. The shortest is several
#: coil time constants, so that each switch shows its lag; the spread makes the switch
#: instants unrelated to the 2 Hz motion, so no delay can pass for another one.
MIN_HOLD_S = 0.04
MAX_HOLD_S = 0.20


def probe_pattern(
    n_ticks: int,
    period_s: float,
    i_max_a: float,
    seed: int,
    *,
    lead_s: float = 0.0,
    min_hold_s: float = MIN_HOLD_S,
    max_hold_s: float = MAX_HOLD_S,
) -> NDArray[np.float64]:
    """The current pattern of the identification trial, one value per tick [A].

    ``lead_s`` of 0 A (the seat settles under the excitation), then levels alternating
    between I_max and 0 A, each held for a uniformly random time in
    ``[min_hold_s, max_hold_s]`` (a random telegraph signal).

    Parameters
    ----------
    n_ticks
        Length of the pattern [ticks].
    period_s
        Control period [s].
    i_max_a
        The high level [A] (the watchdog's I_max).
    seed
        Seed of the hold times (the same seed gives the same pattern).
    lead_s
        Time at 0 A before the first switch [s].
    min_hold_s, max_hold_s
        Range of the hold times [s].

    Returns
    -------
    numpy.ndarray
        Currents in ``{0, i_max_a}``, length ``n_ticks``.
    """
    if not (0.0 < min_hold_s <= max_hold_s):
        raise UsageError(
            f"pattern holds must satisfy 0 < min <= max, got {min_hold_s}, {max_hold_s}"
        )
    rng = np.random.default_rng(seed)
    out = np.zeros(n_ticks)
    k = min(n_ticks, max(0, round(lead_s / period_s)))
    level = i_max_a
    while k < n_ticks:
        hold = max(1, round(rng.uniform(min_hold_s, max_hold_s) / period_s))
        out[k : k + hold] = level
        k += hold
        level = 0.0 if level > 0.0 else i_max_a
    return out


@dataclass(slots=True)
class ProbeRecord:
    """What the gate saw, one row per loop tick after the amplifier was enabled.

    Attributes
    ----------
    acc_seat, acc_base, rel_disp, i_meas
        The sample read in that tick (NaN when none arrived) [m/s^2, m/s^2, m, A].
    command_a
        The current written in that tick, after the gate [A].
    allowed_a
        What the watchdog allowed in that tick (before the gate) [A].
    period_s
        Control period [s].
    """

    acc_seat: NDArray[np.float64]
    acc_base: NDArray[np.float64]
    rel_disp: NDArray[np.float64]
    i_meas: NDArray[np.float64]
    command_a: NDArray[np.float64]
    allowed_a: NDArray[np.float64]
    period_s: float
    ticks: int = 0

    def trimmed(self) -> ProbeRecord:
        """The rows actually recorded."""
        n = self.ticks
        return ProbeRecord(
            self.acc_seat[:n].copy(),
            self.acc_base[:n].copy(),
            self.rel_disp[:n].copy(),
            self.i_meas[:n].copy(),
            self.command_a[:n].copy(),
            self.allowed_a[:n].copy(),
            self.period_s,
            n,
        )


def _empty_record(n: int, period_s: float) -> ProbeRecord:
    def nan() -> NDArray[np.float64]:
        return np.full(n, math.nan)

    return ProbeRecord(nan(), nan(), nan(), nan(), nan(), nan(), period_s=period_s)


class _TapSensorPort(SensorPort):
    """Hands the driver's samples through, keeping the last one for the record."""

    def __init__(self, inner: SensorPort) -> None:
        self.inner = inner
        self.last: Sample | None = None

    def read(self, timeout_s: float) -> Sample | None:
        sample = self.inner.read(timeout_s)
        self.last = sample
        return sample


class _GateCurrentPort(CurrentPort):
    """Writes ``min(command, pattern[k])`` once enabled; everything else unchanged."""

    def __init__(
        self,
        inner: CurrentPort,
        pattern: NDArray[np.float64],
        tap: _TapSensorPort,
        rec: ProbeRecord,
    ) -> None:
        self.inner = inner
        self.pattern = pattern
        self.tap = tap
        self.rec = rec
        self.enabled = False

    def write(self, current_a: float) -> None:
        if not self.enabled:
            # Activation (offsets at rest): the daemon writes 0 A, and so do we.
            self.inner.write(current_a)
            return
        rec = self.rec
        k = rec.ticks
        level = self.pattern[k] if k < len(self.pattern) else 0.0
        # Never above what the watchdog allowed (NaN never reaches here: the watchdog
        # has already turned it into 0 A, and min keeps 0 A).
        out = level if level < current_a else current_a
        if not out > 0.0:
            out = 0.0
        self.inner.write(out)
        if k < len(rec.command_a):
            sample = self.tap.last
            if sample is not None:
                rec.acc_seat[k] = sample.acc_seat
                rec.acc_base[k] = sample.acc_base
                rec.rel_disp[k] = sample.rel_disp
                rec.i_meas[k] = sample.i_meas
            rec.command_a[k] = out
            rec.allowed_a[k] = current_a
            rec.ticks = k + 1
        self.tap.last = None

    def enable(self) -> None:
        self.inner.enable()
        self.enabled = True

    def safe(self) -> None:
        self.enabled = False
        self.inner.safe()

    def status(self) -> AmplifierStatus:
        return self.inner.status()


class ProbeBackend(Backend):
    """A backend wrapped so that its current port plays a pattern under the watchdog.

    Parameters
    ----------
    inner
        The configured backend (built through the registry).
    pattern
        Current per loop tick [A]; after its end the gate writes 0 A.
    period_s
        Control period [s].
    """

    name = "probe"

    def __init__(self, inner: Backend, pattern: NDArray[np.float64], period_s: float) -> None:
        self.inner = inner
        self.record = _empty_record(len(pattern), period_s)
        self._sensors = _TapSensorPort(inner.sensors)
        self._current = _GateCurrentPort(inner.current, pattern, self._sensors, self.record)

    @classmethod
    def from_context(cls, context: Any, **options: Any) -> Self:  # pragma: no cover - unregistered
        raise NotImplementedError("ProbeBackend wraps a built backend; it is not in the registry")

    @property
    def sensors(self) -> SensorPort:
        return self._sensors

    @property
    def current(self) -> CurrentPort:
        return self._current

    def open(self) -> None:
        self.inner.open()

    def close(self) -> None:
        self._current.enabled = False
        self.inner.close()

    def counters(self) -> dict[str, int]:
        return self.inner.counters()

    def report_host_state(self, safe: bool, trips: int) -> None:
        self.inner.report_host_state(safe, trips)


@dataclass(frozen=True, slots=True)
class ProbeOutcome:
    """How the identification trial ended and what it recorded."""

    record: ProbeRecord
    stopped_by: str
    final_current_a: float
    amplifier_enabled_at_exit: bool
    started_t: float
    ended_t: float
    watchdog_trips: dict[str, int] = field(default_factory=dict)

    @property
    def is_complete(self) -> bool:
        """The trial ran its whole length."""
        return self.stopped_by == "duration"


def probe_config(
    config: Config, settle_s: float, measure_s: float, excitation: str | None
) -> Config:
    """The config of the identification trial: the passive law at I_max, no bias."""
    overrides: dict[str, Any] = {
        "controller.name": "passive",
        "controller.passive_current_a": config.watchdog.i_max_a,
        "excitation.duration_s": settle_s + measure_s,
        "metrics.skip_s": settle_s,
    }
    if excitation is not None:
        overrides["excitation.name"] = excitation
    return with_overrides(config, overrides)


def run_probe(
    config: Config,
    settle_s: float,
    measure_s: float,
    *,
    seed: int = 1,
    stop: Any = None,
    tick_hook: Callable[[int], None] | None = None,
    backend: Backend | None = None,
) -> ProbeOutcome:
    """Run the identification trial through :func:`seatctl.runtime.loop.run_daemon`.

    Parameters
    ----------
    config
        The trial's config (:func:`probe_config`).
    settle_s, measure_s
        0 A for ``settle_s``, then the pattern for ``measure_s`` [s].
    seed
        Seed of the pattern.
    stop
        The runner's :class:`~seatctl.runtime.loop.StopFlag` (None: a fresh one).
    tick_hook
        Passed to run_daemon.
    backend
        The backend to wrap (default: the configured one, through the registry; tests
        pass their own to inject faults).

    Returns
    -------
    ProbeOutcome
        The record and how the daemon stopped (its safe stop leaves 0 A).
    """
    import time

    from seatctl.runtime.loop import open_backend, run_daemon

    period_s = config.runtime.period_s
    n_ticks = round((settle_s + measure_s) / period_s)
    pattern = probe_pattern(n_ticks, period_s, config.watchdog.i_max_a, seed, lead_s=settle_s)
    inner = backend if backend is not None else open_backend(config)
    gated = ProbeBackend(inner, pattern, period_s)
    started = time.monotonic()
    result = run_daemon(
        config,
        duration_s=n_ticks * period_s,
        backend=gated,
        stop=stop,
        tick_hook=tick_hook,
        handle_signals=False,
    )
    ended = time.monotonic()
    return ProbeOutcome(record=gated.record.trimmed(), **ending_fields(result, started, ended))
