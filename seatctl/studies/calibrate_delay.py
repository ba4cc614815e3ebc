"""Delay calibration: measure the actuator's delay, sweep ABC-C's tau_c (paper 4.2).

Two measurements, both on any backend:

1. **The actuator's delay** (transport delay + coil lag), by an identification trial
   (:mod:`seatctl.studies.delay_probe`): under the sweep's excitation the daemon plays a random
   telegraph current between 0 A and I_max under its watchdog, and
   :func:`seatctl.studies.delay_fit.fit_actuator_delay` fits the delay and the lag to the seat's
   acceleration. This is what the loop really has, whatever the law's settings.
2. **The paper's sweep** (paper 4.2, Fig. 18): ABC-C under a 2 Hz harmonic base
   excitation for a range of tau_c, scored against the passive seat:

   a. a passive run (the normaliser of the score) and an ABC run (what compensation buys),
   b. ABC-C on a coarse grid of tau_c,
   c. ABC-C on a finer grid around the coarse optimum,
   d. repeats of the best tau_c with other noise seeds (the score's noise).

   A score that stays within its noise band of the best over a wide range of tau_c is
   *flat*: the sweep has no choice to offer. That is what abcc's release limit does
   (it hides a mistimed release, and the timing with it). tau_c is then set from the
   measured delay, by the rule the law needs (:func:`tau_for_delay`); otherwise the
   sweep's optimum stands.

Every sweep run settles for ``settle_s`` and is measured over the following
``measure_s`` (``metrics.skip_s`` is the settle time). Each run is scored by

    score = (w_a a / a_passive + w_d d / d_passive) / (w_a + w_d)

with ``a`` an acceleration metric (default FW-RMS) and ``d`` a relative-displacement
metric (default RMS_rd), so the passive seat scores 1 and lower is better. The default
weights are 1 and 0: displacement is measured and reported for every run but does not
steer the choice. Measured on the simulated plant (harmonic 8 mm, 2 Hz), RMS_rd of the
predictive ``abcc`` rises with tau_c whatever the plant delay, so a displacement weight
comparable to the acceleration's pulls the optimum to 0-20 ms and stops it following the
plant's delay, while the FW-RMS optimum follows it. ``--weights 1,1`` gives the paper's
equal weighting. 30 s of measurement (60 cycles) is what makes the flat FW-RMS minimum
repeatable; 8 s of settling lets the slow estimator and adaptation transients pass.

Where the trials run is a :class:`TrialRunner`: :class:`SimulatorRunner` runs the sweep
on the simulated plant through :func:`seatctl.kernels.simulation.simulate` in a process pool
(and the identification trial through the daemon on the virtual clock);
:class:`DaemonRunner` runs everything one after another through
:func:`seatctl.runtime.loop.run_daemon` in real time (a rig), each trial ending in the
daemon's safe stop, with a pause at 0 A between them and SIGINT/SIGTERM ending the
calibration safely with the finished trials kept.

:func:`format_tau` is how the chosen tau_c is written into a config file (by
:mod:`seatctl.yaml_edit`, which keeps every other line and its comments).
"""

from __future__ import annotations

import contextlib
import itertools
import math
import multiprocessing
import time
from collections.abc import Callable, Generator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from hal.resource import Resource
from seatctl.config import Config, with_overrides
from seatctl.config.controllers import CALIBRATABLE
from seatctl.errors import ConfigError, SeatctlError, UsageError
from seatctl.metrics.keys import METRIC_KEYS
from seatctl.studies.delay_fit import DelayFit, fit_actuator_delay
from seatctl.studies.delay_probe import ProbeOutcome, probe_config, run_probe
from seatctl.studies.executors import LocalExecutor
from seatctl.studies.trial_ending import Ending, ending_fields, left_energised

#: Acceleration metrics the score may use (docs/design.md 11 names).
ACC_METRICS: tuple[str, ...] = ("fw_rms", "acc_peak", "acc_pp", "vdv")

#: Relative-displacement metrics the score may use.
DISP_METRICS: tuple[str, ...] = ("rms_rd", "rd_pp")

#: The metrics every trial reports, docs/design.md 11 names, SI units.
TRIAL_METRICS: tuple[str, ...] = METRIC_KEYS


# -- what is measured and how it is scored --------------------------------------------


@dataclass(frozen=True, slots=True)
class Score:
    """How a run is scored against the passive run.

    Attributes
    ----------
    acc_weight, disp_weight
        Weights of the acceleration and displacement terms (>= 0, not both 0).
    acc_metric
        Acceleration metric, one of :data:`ACC_METRICS`.
    disp_metric
        Relative-displacement metric, one of :data:`DISP_METRICS`.
    """

    acc_weight: float = 1.0
    disp_weight: float = 0.0
    acc_metric: str = "fw_rms"
    disp_metric: str = "rms_rd"

    def __post_init__(self) -> None:
        for name, w in (("acceleration", self.acc_weight), ("displacement", self.disp_weight)):
            if not (math.isfinite(w) and w >= 0.0):
                raise UsageError(f"the {name} weight must be a finite number >= 0, got {w}")
        if self.acc_weight + self.disp_weight <= 0.0:
            raise UsageError("at least one of the two weights must be positive")
        if self.acc_metric not in ACC_METRICS:
            raise UsageError(
                f"acceleration metric '{self.acc_metric}' is not one of {', '.join(ACC_METRICS)}"
            )
        if self.disp_metric not in DISP_METRICS:
            raise UsageError(
                f"displacement metric '{self.disp_metric}' is not one of {', '.join(DISP_METRICS)}"
            )

    def of(self, metrics: Mapping[str, float], passive: Mapping[str, float]) -> float:
        """Score of ``metrics`` relative to ``passive`` (1 = as passive, lower is better)."""
        acc = metrics[self.acc_metric] / passive[self.acc_metric]
        disp = metrics[self.disp_metric] / passive[self.disp_metric]
        total = self.acc_weight + self.disp_weight
        value = (self.acc_weight * acc + self.disp_weight * disp) / total
        # A run that went unstable or tripped the watchdog must never look best.
        return value if math.isfinite(value) else math.inf


@dataclass(frozen=True, slots=True)
class TrialSpec:
    """One run to make: what it is and the fully resolved config it runs with."""

    label: str
    tau_s: float | None
    config: Config


@dataclass(frozen=True, slots=True)
class TrialOutcome:
    """What one run measured and how it ended.

    Attributes
    ----------
    metrics
        docs/design.md 11 metrics over the measurement window (empty if the run ended before
        the settle time was over).
    stopped_by
        ``duration`` for a complete run, else the stop reason (``SIGINT``, ...).
    final_current_a
        Current written last (run_daemon's safe stop leaves 0 A).
    amplifier_enabled_at_exit
        Whether the amplifier was still enabled after the run (must be False on a rig).
    started_t, ended_t
        ``time.monotonic`` at the start and end of the run (0 for simulated runs).
    watchdog_trips
        Watchdog trips by reason.
    """

    metrics: dict[str, float]
    stopped_by: str = "duration"
    final_current_a: float = 0.0
    amplifier_enabled_at_exit: bool = False
    started_t: float = 0.0
    ended_t: float = 0.0
    watchdog_trips: dict[str, int] = field(default_factory=dict)

    @property
    def is_complete(self) -> bool:
        """The run lasted its full settle + measure time."""
        return self.stopped_by == "duration" and bool(self.metrics)


@dataclass(frozen=True, slots=True)
class Trial:
    """One ABC-C run of the sweep (or a reference run), scored.

    Attributes
    ----------
    label
        ``passive``, ``abc``, ``coarse`` or ``refine``.
    tau_s
        Compensator window tau_c [s] (None for the reference runs).
    score
        See :class:`Score`; inf if the run is incomplete or not finite.
    metrics
        docs/design.md 11 metrics of the measurement window.
    outcome
        How the run ended (safety evidence on a rig).
    """

    label: str
    tau_s: float | None
    score: float
    metrics: dict[str, float]
    outcome: TrialOutcome

    def row(self) -> dict[str, Any]:
        """The trial as a flat table row: ``tau_s``, ``score``, ``stage`` and the metrics."""
        out: dict[str, Any] = {"tau_s": self.tau_s, "score": self.score, "stage": self.label}
        out.update({k: self.metrics.get(k, math.nan) for k in TRIAL_METRICS})
        o = self.outcome
        out.update(
            stopped_by=o.stopped_by,
            final_current_a=o.final_current_a,
            amplifier_enabled_at_exit=o.amplifier_enabled_at_exit,
            # time.monotonic of the run (0 on the simulator): lets a test or a log
            # reader check what the hardware did between runs.
            started_t=o.started_t,
            ended_t=o.ended_t,
        )
        return out


def compensated_delay_s(tau_c_s: float, frequency_hz: float) -> float:
    """The loop delay that abcc's prediction over ``tau_c_s`` makes up for at a harmonic.

    abcc carries velocities ahead as v + tau_c a (seatctl.kernels.control.backstepping). For
    motion at w = 2 pi f that advances the phase by atan(w tau_c), which is what a pure
    delay d takes away (w d): d = atan(w tau_c) / w. The calibration finds the tau_c
    that works best; this turns it into the delay the rig's loop really has.

    Parameters
    ----------
    tau_c_s
        Compensator window [s].
    frequency_hz
        Frequency of the harmonic the sweep ran [Hz].

    Returns
    -------
    float
        Loop delay [s] (transport delay plus the coil's lag, as the 2 Hz motion sees it).
    """
    w = 2.0 * math.pi * frequency_hz
    return math.atan(w * tau_c_s) / w


#: abcc with its release limit on: tau_c per second of measured actuator delay. The
#: shipped tau_c (100 ms) was tuned on EM3 for the default 40 ms + 10 ms actuator: the
#: limit lags every release, and a window twice the delay wins that lag back. Measured
#: on EM3 (60 s, seeds 2 and 3), 2 x the delay is within 0.4 % of the best multiple
#: tried (1 to 3 x) on 20, 50 and 70 ms actuators; 3 x fails the 20 ms one by 3 %.
TAU_PER_DELAY_RELEASE_LIMITED = 2.0


def tau_for_delay(
    delay_s: float, controller: str, release_rate_a_s: float, frequency_hz: float
) -> float:
    """The tau_c a law needs for an actuator delay (transport delay + lag).

    - ``abcc-paper``: its integral window is the delay itself (the force commanded over
      the last tau_c has not landed yet; paper eq. 25).
    - ``abcc`` without the release limit: the prediction v + tau_c a must advance the
      test motion by the delay, atan(w tau_c) = w d (the inverse of
      :func:`compensated_delay_s`).
    - ``abcc`` with the release limit: :data:`TAU_PER_DELAY_RELEASE_LIMITED` x the delay.

    Parameters
    ----------
    delay_s
        Measured actuator delay [s].
    controller
        ``abcc`` or ``abcc-paper``.
    release_rate_a_s
        abcc's ``controller.release_rate_a_s`` (0 = no limit).
    frequency_hz
        Frequency of the test harmonic [Hz].

    Returns
    -------
    float
        tau_c [s], at most 0.5 s (the config's bound).
    """
    if controller == "abcc-paper":
        tau = delay_s
    elif release_rate_a_s > 0.0:
        tau = TAU_PER_DELAY_RELEASE_LIMITED * delay_s
    else:
        w = 2.0 * math.pi * frequency_hz
        tau = math.tan(min(w * delay_s, 1.4)) / w  # 1.4 rad: beyond, no window helps
    return min(max(tau, 0.0), 0.5)


@dataclass(frozen=True, slots=True)
class Flatness:
    """How far the sweep's score can tell tau_c values apart.

    Attributes
    ----------
    noise
        Standard deviation of the score between repeats of one tau_c (NaN without
        repeats) [-].
    band
        Scores within this of the best are not told apart: max(3 sqrt(2) noise,
        resolution) [-].
    lo_s, hi_s
        The contiguous range of tau_c around the best whose scores are within the band [s].
    spread
        (highest - lowest) / lowest score over that range [-].
    is_flat
        The range is at least ``min_width_s`` wide: the sweep cannot place tau_c.
    """

    noise: float
    band: float
    lo_s: float
    hi_s: float
    spread: float
    is_flat: bool

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready fields."""
        return {
            "score_noise": self.noise,
            "score_band": self.band,
            "flat_range_s": [self.lo_s, self.hi_s],
            "score_spread": self.spread,
            "flat": self.is_flat,
        }


def flatness(
    trials: Sequence[Trial],
    best_tau_s: float,
    repeat_scores: Sequence[float],
    *,
    resolution: float = 0.002,
    min_width_s: float = 0.04,
) -> Flatness:
    """Decide whether the score is flat around its best (within noise or resolution).

    Parameters
    ----------
    trials
        The sweep's complete trials (any order).
    best_tau_s
        The tau_c with the lowest score.
    repeat_scores
        Scores of repeated runs at ``best_tau_s`` (the best's own run included).
    resolution
        Smallest score difference that counts, whatever the noise [-]: 0.002 is 0.2 % of
        the passive seat's FW-RMS, below what a rig's run-to-run repeatability can show.
    min_width_s
        A band of tau_c at least this wide counts as flat [s]: the sweep then places
        tau_c no better than +-min_width_s / 2.

    Returns
    -------
    Flatness
    """
    finite = [x for x in repeat_scores if math.isfinite(x)]
    noise = float(np.std(finite, ddof=1)) if len(finite) >= 2 else math.nan
    # Two scores each with this noise differ by more than 3 sqrt(2) noise 1 time in 300.
    band = max(resolution, 3.0 * math.sqrt(2.0) * noise if math.isfinite(noise) else 0.0)
    ordered = sorted(
        (
            t
            for t in trials
            if t.tau_s is not None and t.outcome.is_complete and math.isfinite(t.score)
        ),
        key=lambda t: t.tau_s or 0.0,
    )
    taus = [t.tau_s or 0.0 for t in ordered]
    if best_tau_s not in taus:
        return Flatness(noise, band, best_tau_s, best_tau_s, 0.0, False)
    i0 = taus.index(best_tau_s)
    best = ordered[i0].score
    lo = hi = i0
    while lo > 0 and ordered[lo - 1].score <= best + band:
        lo -= 1
    while hi < len(ordered) - 1 and ordered[hi + 1].score <= best + band:
        hi += 1
    scores = [t.score for t in ordered[lo : hi + 1]]
    spread = (max(scores) - min(scores)) / min(scores) if min(scores) > 0.0 else math.inf
    width = taus[hi] - taus[lo]
    return Flatness(noise, band, taus[lo], taus[hi], spread, width >= min_width_s - 1e-9)


@dataclass(frozen=True, slots=True)
class CalibrationResult:
    """The outcome of a delay calibration.

    Attributes
    ----------
    tau_s
        The tau_c to use [s]: the sweep's optimum, or, when the score is flat, the one
        the measured delay calls for (:func:`tau_for_delay`); None when neither is known
        (no complete ABC-C run, or a flat score and no delay measured).
    tau_source
        ``sweep``, ``delay`` or None (how ``tau_s`` was set).
    sweep_tau_s
        The lowest-scoring tau_c among the complete ABC-C runs [s] (None if none).
    trials
        The ABC-C runs, sorted by tau_c.
    passive, abc
        The reference runs (``abc`` None when it was not asked for or not reached).
    repeats
        Further runs at ``sweep_tau_s`` with other noise seeds (the score's noise).
    flat
        Whether the score can place tau_c (None before a complete sweep).
    delay
        The fitted actuator (None when not measured or the fit failed).
    delay_error
        Why the delay was not measured, if it was asked for.
    probe
        How the identification trial ended (None if it did not run).
    score
        How the runs were scored.
    controller, backend
        What ran where.
    settle_s, measure_s
        Settling time and measurement window of each sweep run [s].
    complete
        Every planned run finished (False after a stop request).
    stopped_by
        The stop reason when not complete.
    at_edge
        The sweep's optimum is at an end of the searched range: it may lie beyond.
    wall_time_s
        Wall-clock time of the whole calibration on this machine [s].
    """

    tau_s: float | None
    trials: tuple[Trial, ...]
    passive: Trial | None
    abc: Trial | None
    score: Score
    controller: str
    backend: str
    settle_s: float
    measure_s: float
    complete: bool
    stopped_by: str | None = None
    at_edge: bool = False
    wall_time_s: float = 0.0
    tau_source: str | None = None
    sweep_tau_s: float | None = None
    repeats: tuple[Trial, ...] = ()
    flat: Flatness | None = None
    delay: DelayFit | None = None
    delay_error: str | None = None
    probe: ProbeOutcome | None = None

    @property
    def best(self) -> Trial | None:
        """The lowest-scoring trial of the sweep (at ``sweep_tau_s``)."""
        for trial in self.trials:
            if trial.tau_s == self.sweep_tau_s and trial.outcome.is_complete:
                return trial
        return None

    @property
    def delay_s(self) -> float | None:
        """The measured actuator delay (transport + lag) [s], or None."""
        return None if self.delay is None else self.delay.delay_s

    def to_dict(self) -> dict[str, Any]:
        """The result as JSON-ready data: ``tau_s`` and ``delay_s`` at the top, one
        ``table`` row per sweep run."""
        probe: dict[str, Any] | None = None
        if self.probe is not None:
            p = self.probe
            probe = {
                "stopped_by": p.stopped_by,
                "final_current_a": p.final_current_a,
                "amplifier_enabled_at_exit": p.amplifier_enabled_at_exit,
                "started_t": p.started_t,
                "ended_t": p.ended_t,
                "ticks": p.record.ticks,
                "watchdog_trips": dict(p.watchdog_trips),
            }
        flat = (
            self.flat.to_dict()
            if self.flat is not None
            else {
                "score_noise": None,
                "score_band": None,
                "flat_range_s": None,
                "score_spread": None,
                "flat": None,
            }
        )
        return {
            "tau_s": self.tau_s,
            "tau_ms": None if self.tau_s is None else round(self.tau_s * 1e3, 6),
            "delay_s": self.delay_s,
            "delay_ms": None if self.delay_s is None else round(self.delay_s * 1e3, 6),
            "tau_source": self.tau_source,
            "sweep_tau_s": self.sweep_tau_s,
            **flat,
            "delay": None if self.delay is None else self.delay.to_dict(),
            "delay_error": self.delay_error,
            "probe": probe,
            "controller": self.controller,
            "backend": self.backend,
            "complete": self.complete,
            "stopped_by": self.stopped_by,
            "at_edge": self.at_edge,
            "settle_s": self.settle_s,
            "measure_s": self.measure_s,
            "score_definition": {
                "acc_metric": self.score.acc_metric,
                "disp_metric": self.score.disp_metric,
                "weights": [self.score.acc_weight, self.score.disp_weight],
            },
            "best": None if self.best is None else self.best.row(),
            "passive": None if self.passive is None else self.passive.row(),
            "abc": None if self.abc is None else self.abc.row(),
            "table": [t.row() for t in self.trials],
            "repeats": [t.row() for t in self.repeats],
            "wall_time_s": self.wall_time_s,
        }


# -- the grid ------------------------------------------------------------------------


#: Most tau_c values one sweep may ask for (500 s of tau at 1 ms ticks; each is a run).
MAX_TAU_POINTS = 500_000


def tau_grid(tau_min_s: float, tau_max_s: float, step_s: float, period_s: float) -> list[float]:
    """The tau_c values from ``tau_min_s`` to ``tau_max_s`` every ``step_s``, in whole ticks.

    The compensator realises tau_c as a whole number of control ticks (rounded), so the
    grid is snapped to ticks and values that land on the same tick are run once.

    Raises
    ------
    UsageError
        For an empty or reversed range or a step that is not positive.
    """
    if not (math.isfinite(tau_min_s) and math.isfinite(tau_max_s) and tau_min_s >= 0.0):
        raise UsageError(f"the tau range must be finite and >= 0, got {tau_min_s}..{tau_max_s}")
    if tau_max_s < tau_min_s:
        raise UsageError(f"--tau-max {tau_max_s} is below --tau-min {tau_min_s}")
    if not (math.isfinite(step_s) and step_s > 0.0):
        raise UsageError(f"--tau-step must be positive, got {step_s}")
    n = math.floor((tau_max_s - tau_min_s) / step_s + 1e-9) + 1
    if n > MAX_TAU_POINTS:
        raise UsageError(
            f"--tau-step {step_s:g} s gives {n} values from {tau_min_s:g} to {tau_max_s:g} s "
            f"(at most {MAX_TAU_POINTS}); the compensator only has whole ticks of "
            f"{period_s:g} s"
        )
    ticks = sorted({_ticks(tau_min_s + i * step_s, period_s) for i in range(n)})
    return [_tau_of(k, period_s) for k in ticks]


def _ticks(tau_s: float, period_s: float) -> int:
    # The same rounding as the controller's tau_c_ticks.
    return math.floor(tau_s / period_s + 0.5)


def _tau_of(ticks: int, period_s: float) -> float:
    # Rounded so that 0.001 * 43 prints as 0.043, not 0.043000000000000003.
    return round(ticks * period_s, 9)


def refine_grid(
    best_s: float,
    coarse_step_s: float,
    fine_step_s: float,
    lo_s: float,
    hi_s: float,
    period_s: float,
) -> list[float]:
    """tau_c values within one coarse step either side of ``best_s``, every ``fine_step_s``.

    Clipped to ``[lo_s, hi_s]`` (the user's range) and snapped to ticks.
    """
    fine = max(fine_step_s, period_s)
    start = max(lo_s, best_s - coarse_step_s)
    stop = min(hi_s, best_s + coarse_step_s)
    return tau_grid(start, stop, fine, period_s)


# -- trial configs -------------------------------------------------------------------


def trial_config(
    config: Config,
    controller: str,
    tau_s: float | None,
    settle_s: float,
    measure_s: float,
    excitation: str | None,
) -> Config:
    """The config of one run: controller (and tau_c), excitation length and settle window.

    On a rig the shaker makes the excitation; the excitation keys then only matter to a
    simulated plant (the sim backend, a fake target started with the same config).
    """
    overrides: dict[str, Any] = {
        "controller.name": controller,
        "excitation.duration_s": settle_s + measure_s,
        "metrics.skip_s": settle_s,
    }
    if excitation is not None:
        overrides["excitation.name"] = excitation
    if tau_s is not None:
        overrides["controller.tau_c_s"] = tau_s
    return with_overrides(config, overrides)


# -- runners -------------------------------------------------------------------------


class TrialRunner(Protocol):
    """Runs trials somewhere (simulator, rig) and reports each as it finishes."""

    #: Why the runner stopped early, or None.
    stopped_by: str | None

    def run(
        self, specs: Sequence[TrialSpec], on_done: Callable[[int, TrialOutcome], None]
    ) -> dict[int, TrialOutcome]:
        """Run ``specs``; returns the outcome of each finished one by its index.

        Stops early (leaving out the unfinished ones) when asked to stop; then
        :attr:`stopped_by` says why.
        """
        ...  # pragma: no cover - protocol

    def probe(self, spec: TrialSpec, settle_s: float, measure_s: float) -> ProbeOutcome | None:
        """Run the delay-identification trial (:mod:`seatctl.studies.delay_probe`) of ``spec``.

        Returns None when stopped before it started; then :attr:`stopped_by` says why.
        """
        ...  # pragma: no cover - protocol


def _simulate_outcome(config: Config) -> TrialOutcome:
    from seatctl.kernels.simulation import simulate

    result = simulate(config)
    metrics = result.metrics.to_dict()
    return TrialOutcome(
        metrics={k: float(metrics[k]) for k in TRIAL_METRICS},
        watchdog_trips=dict(result.trace.watchdog_trips),
    )


def _simulate_indexed(item: tuple[int, Config]) -> tuple[int, TrialOutcome]:
    i, config = item
    return i, _simulate_outcome(config)


def warm_simulator() -> None:
    """Load (or compile, the first time on a machine) the simulator's numba kernels.

    numba caches machine code on disk; running a tiny case once per process moves that
    load out of the first measured trial.
    """
    from seatctl.config import load_config

    config = with_overrides(
        load_config(),
        {
            "excitation.name": "harmonic",
            "excitation.duration_s": 0.05,
            "metrics.skip_s": 0.0,
            "estimator.offset_window_s": 0.01,
        },
    )
    # The two laws every calibration runs: the passive reference and the default law.
    _simulate_outcome(with_overrides(config, {"controller.name": "passive"}))
    _simulate_outcome(with_overrides(config, {"controller.name": "abcc"}))


class SimulatorRunner(Resource):
    """Trials on the simulated plant, in parallel over the machine's cores.

    Each trial is :func:`seatctl.kernels.simulation.simulate` (the shared compiled closed loop) in
    a worker of a :class:`seatctl.studies.executors.LocalExecutor` (whose workers ignore
    Ctrl-C: the parent decides what a stop means); configs travel pickled (frozen
    dataclasses). Use as a context manager so the pool, and the workers' loaded kernels,
    serve every stage of a sweep.

    Parameters
    ----------
    workers
        Worker processes (default: the machine's CPU count). 1 runs in this process.
    """

    def __init__(self, workers: int | None = None) -> None:
        self.workers = max(1, workers if workers is not None else (multiprocessing.cpu_count()))
        self.stopped_by: str | None = None
        self._pool: LocalExecutor | None = None

    def open(self) -> None:
        """Compile the kernels once and start the worker pool."""
        # Compile into the on-disk cache once here, so the workers only load it instead of
        # all compiling at the same time.
        warm_simulator()
        if self.workers > 1:
            # fork where there is one: the workers inherit the loaded kernels and the
            # caller needs no `if __name__ == "__main__"` guard. Nothing here has started
            # threads yet (no parallel numba, no plotting before the sweep ends).
            methods = multiprocessing.get_all_start_methods()
            self._pool = LocalExecutor(
                self.workers,
                start_method="fork" if "fork" in methods else "spawn",
                warm_up=warm_simulator,
            )

    def close(self) -> None:
        """Stop the worker pool."""
        if self._pool is not None:
            self._pool.close()
            self._pool = None

    def run(
        self, specs: Sequence[TrialSpec], on_done: Callable[[int, TrialOutcome], None]
    ) -> dict[int, TrialOutcome]:
        """Run ``specs`` in the pool; Ctrl-C keeps what has finished."""
        done: dict[int, TrialOutcome] = {}
        if self.stopped_by is not None:
            return done
        items = enumerate(spec.config for spec in specs)
        outcomes: Generator[tuple[int, TrialOutcome], None, None] = (
            (_simulate_indexed(item) for item in items)
            if self._pool is None
            else self._pool.imap_unordered(_simulate_indexed, items)
        )
        try:
            # Closing the results cancels the trials not yet started, whatever stopped us.
            with contextlib.closing(outcomes):
                for i, outcome in outcomes:
                    done[i] = outcome
                    on_done(i, outcome)
        except KeyboardInterrupt:
            self.stopped_by = "SIGINT"
        return done

    def probe(self, spec: TrialSpec, settle_s: float, measure_s: float) -> ProbeOutcome | None:
        """The identification trial through the daemon on the sim backend, virtual clock.

        The compiled whole-run simulator has no way to play a pattern; the daemon steps
        the same plant tick by tick (a test shows both give the same runs), as fast as
        it can.
        """
        if self.stopped_by is not None:
            return None
        config = with_overrides(spec.config, {"runtime.clock": "virtual"})
        try:
            outcome = run_probe(config, settle_s, measure_s, seed=config.excitation.seed)
        except KeyboardInterrupt:
            self.stopped_by = "SIGINT"
            return None
        if not outcome.is_complete:
            self.stopped_by = outcome.stopped_by
        return outcome


class DaemonRunner(Resource):
    """Trials through the real daemon (:func:`~seatctl.runtime.loop.run_daemon`), one by one.

    Each trial opens the backend, activates (offsets at 0 A), runs the controller with the
    watchdog for settle + measure seconds and ends in the daemon's safe stop (0 A and the
    amplifier disabled, through the driver). Between trials the backend is closed and the
    runner waits ``pause_s`` with the amplifier off, so the seat and the damper coil come
    to the same starting point every time. Use as a context manager: SIGINT and SIGTERM
    then stop the sweep at the next tick, safely, keeping the finished trials.

    Parameters
    ----------
    pause_s
        Pause between trials [s].
    handle_signals
        Turn SIGINT/SIGTERM into a stop (main thread only).
    tick_hook
        Passed to run_daemon (tests inject faults and stops through it).
    """

    def __init__(
        self,
        pause_s: float = 2.0,
        *,
        handle_signals: bool = True,
        tick_hook: Callable[[int], None] | None = None,
    ) -> None:
        from seatctl.runtime.loop import StopFlag

        if not (math.isfinite(pause_s) and pause_s >= 0.0):
            raise UsageError(f"--pause must be >= 0, got {pause_s}")
        self.pause_s = pause_s
        self.handle_signals = handle_signals
        self.tick_hook = tick_hook
        self.stop = StopFlag()
        self.stopped_by: str | None = None
        self._trials_run = 0
        self._guard: Any = None

    def open(self) -> None:
        """Turn SIGINT/SIGTERM into a stop request for the trials (``handle_signals``)."""
        if self.handle_signals:
            from seatctl.runtime.loop import stop_on_signals

            self._guard = stop_on_signals(self.stop)
            self._guard.__enter__()

    def close(self) -> None:
        """Give the signal handlers back."""
        if self._guard is not None:
            self._guard.__exit__(None, None, None)
            self._guard = None

    def _pause(self) -> None:
        # Sleep in short slices so a stop request ends the pause at once.
        end = time.monotonic() + self.pause_s
        while not self.stop:
            left = end - time.monotonic()
            if left <= 0.0:
                return
            time.sleep(min(left, 0.05))

    def run(
        self, specs: Sequence[TrialSpec], on_done: Callable[[int, TrialOutcome], None]
    ) -> dict[int, TrialOutcome]:
        """Run ``specs`` in order in real time; stops on a signal or a failed safe stop."""
        from seatctl.runtime.loop import run_daemon

        done: dict[int, TrialOutcome] = {}
        for i, spec in enumerate(specs):
            if self._trials_run and self.pause_s > 0.0:
                self._pause()
            if self.stop:
                break
            self._trials_run += 1
            started = time.monotonic()
            result = run_daemon(
                spec.config,
                duration_s=spec.config.excitation.duration_s,
                stop=self.stop,
                tick_hook=self.tick_hook,
                handle_signals=False,
            )
            ended = time.monotonic()
            outcome = TrialOutcome(
                metrics={k: float(result.metrics[k]) for k in TRIAL_METRICS if k in result.metrics},
                **ending_fields(result, started, ended),
            )
            done[i] = outcome
            on_done(i, outcome)
            self._refuse_unsafe(outcome, f"trial {spec.label} tau={spec.tau_s}", "sweep aborted")
        if self.stop:
            self.stopped_by = self.stop.reason
        return done

    def probe(self, spec: TrialSpec, settle_s: float, measure_s: float) -> ProbeOutcome | None:
        """The identification trial in real time, then the same safety check as a trial."""
        if self._trials_run and self.pause_s > 0.0:
            self._pause()
        if self.stop:
            self.stopped_by = self.stop.reason
            return None
        self._trials_run += 1
        outcome = run_probe(
            spec.config,
            settle_s,
            measure_s,
            seed=spec.config.excitation.seed,
            stop=self.stop,
            tick_hook=self.tick_hook,
        )
        self._refuse_unsafe(outcome, "the identification trial", "calibration aborted")
        if self.stop:
            self.stopped_by = self.stop.reason
        return outcome

    def _refuse_unsafe(self, ending: Ending, what: str, aborted: str) -> None:
        if left_energised(ending):
            # Never start another run on hardware that did not reach its safe state.
            self.stop.set("unsafe stop")
            self.stopped_by = self.stop.reason
            raise SeatctlError(
                f"{what} ended with {ending.final_current_a} A, amplifier enabled="
                f"{ending.amplifier_enabled_at_exit}; {aborted}"
            )


# -- the calibration -----------------------------------------------------------------


def calibrate_delay(
    config: Config,
    grid: Sequence[float],
    *,
    runner: TrialRunner,
    controller: str = "abcc",
    settle_s: float = 8.0,
    measure_s: float = 30.0,
    excitation: str | None = "harmonic",
    score: Score | None = None,
    refine_step_s: float = 0.002,
    include_abc: bool = True,
    on_trial: Callable[[Trial], None] | None = None,
    probe_s: float = 10.0,
    probe_settle_s: float = 2.0,
    repeats: int = 3,
    resolution: float = 0.002,
    flat_width_s: float = 0.04,
    on_probe: Callable[[ProbeOutcome | None], None] | None = None,
) -> CalibrationResult:
    """Measure the actuator's delay and sweep ABC-C's tau_c (paper 4.2, Fig. 18).

    Parameters
    ----------
    config
        Resolved configuration (plant, sensors, backend, excitation amplitude/frequency).
    grid
        Coarse tau_c values [s] (see :func:`tau_grid`); evenly spaced for the refinement.
    runner
        Where the trials run (:class:`SimulatorRunner`, :class:`DaemonRunner`).
    controller
        ``abcc`` or ``abcc-paper``.
    settle_s, measure_s
        Each sweep run settles, then is measured over the next ``measure_s`` [s].
    excitation
        Excitation of each run (``harmonic``: the paper's 2 Hz test); None keeps the
        config's.
    score
        Score definition; default FW-RMS alone (see the module docstring for why).
    refine_step_s
        Step of the finer grid around the coarse optimum, within one coarse step either
        side [s]; 0 turns the refinement off.
    include_abc
        Also run ABC (no compensation) as a reference.
    on_trial
        Called with each trial as it is scored (progress bars).
    probe_s
        Length of the identification trial's current pattern [s]; 0 measures no delay.
    probe_settle_s
        0 A before the pattern starts, left out of the fit [s].
    repeats
        Further runs at the best tau_c with other noise seeds, for the score's noise.
    resolution, flat_width_s
        See :func:`flatness`.
    on_probe
        Called when the identification trial has ended (progress bars).

    Returns
    -------
    CalibrationResult
        The delay, the tau_c to use and every trial, sorted by tau_c; partial after a
        stop.

    Raises
    ------
    UsageError
        Bad controller, times or grid.
    SeatctlError
        When the passive reference run does not give usable metrics.
    """
    t_start = time.monotonic()
    if controller not in CALIBRATABLE:
        raise ConfigError("controller.name", f"'{controller}' has no delay parameter", CALIBRATABLE)
    if not (math.isfinite(settle_s) and settle_s >= 0.0):
        raise UsageError(f"--settle must be >= 0, got {settle_s}")
    if not (math.isfinite(measure_s) and measure_s > 0.0):
        raise UsageError(f"--measure must be positive, got {measure_s}")
    if not (math.isfinite(probe_s) and probe_s >= 0.0):
        raise UsageError(f"--probe must be >= 0, got {probe_s}")
    if 0.0 < probe_s < 2.0:
        raise UsageError(f"--probe {probe_s}: at least 2 s of pattern are needed for a fit")
    if not (math.isfinite(probe_settle_s) and probe_settle_s >= 0.0):
        raise UsageError(f"the probe's settle time must be >= 0, got {probe_settle_s}")
    if repeats < 0:
        raise UsageError(f"--repeats must be >= 0, got {repeats}")
    if not (math.isfinite(resolution) and resolution >= 0.0):
        raise UsageError(f"--flat-tol must be >= 0, got {resolution}")
    coarse = sorted(set(grid))
    if not coarse:
        raise UsageError("the tau grid is empty")
    score = score if score is not None else Score()
    period_s = config.runtime.period_s

    def spec(label: str, name: str, tau: float | None, seed_offset: int = 0) -> TrialSpec:
        cfg = trial_config(config, name, tau, settle_s, measure_s, excitation)
        if seed_offset:
            # Another draw of the sensor noise (and of a random excitation); on a rig the
            # repeat differs by itself.
            cfg = with_overrides(cfg, {"excitation.seed": config.excitation.seed + seed_offset})
        return TrialSpec(label, tau, cfg)

    passive_trial: Trial | None = None
    abc_trial: Trial | None = None
    sweep: dict[float, Trial] = {}
    repeat_trials: list[Trial] = []
    unscored: list[tuple[TrialSpec, TrialOutcome]] = []

    def make_trial(
        s: TrialSpec, outcome: TrialOutcome, passive: Mapping[str, float] | None
    ) -> Trial:
        if passive is None:
            value = math.nan  # no passive run to normalise by (the sweep was stopped)
        elif outcome.is_complete:
            value = score.of(outcome.metrics, passive)
        else:
            value = math.inf
        return Trial(s.label, s.tau_s, value, dict(outcome.metrics), outcome)

    def store(trial: Trial) -> None:
        nonlocal abc_trial
        if trial.label == "abc":
            abc_trial = trial
        elif trial.label == "repeat":
            repeat_trials.append(trial)
        elif trial.tau_s is not None:
            sweep[trial.tau_s] = trial
        if on_trial is not None:
            on_trial(trial)

    def collector(specs: Sequence[TrialSpec]) -> Callable[[int, TrialOutcome], None]:
        def on_done(i: int, outcome: TrialOutcome) -> None:
            nonlocal passive_trial
            s = specs[i]
            if s.label != "passive":
                if passive_trial is None:
                    unscored.append((s, outcome))  # parallel runs may beat the passive one
                else:
                    store(make_trial(s, outcome, passive_trial.metrics))
                return
            if not outcome.is_complete:
                return
            passive_trial = make_trial(s, outcome, outcome.metrics)
            if on_trial is not None:
                on_trial(passive_trial)
            for s2, o2 in unscored:
                store(make_trial(s2, o2, passive_trial.metrics))
            unscored.clear()

        return on_done

    # The delay first: it is the measurement that does not depend on the law, and on a
    # rig the engineer sees at once whether the excitation and the amplifier work.
    probe: ProbeOutcome | None = None
    delay: DelayFit | None = None
    delay_error: str | None = None
    if probe_s > 0.0:
        probe_spec = TrialSpec(
            "probe", None, probe_config(config, probe_settle_s, probe_s, excitation)
        )
        probe = runner.probe(probe_spec, probe_settle_s, probe_s)
        if on_probe is not None:
            on_probe(probe)
        if probe is None or not probe.is_complete:
            delay_error = "the identification trial was stopped"
        else:
            delay, delay_error = _fit_probe(config, probe, probe_settle_s)

    # References next: every score needs the passive run, and on a rig the engineer sees
    # at once whether the excitation is on.
    if runner.stopped_by is None:
        first = [spec("passive", "passive", None)]
        if include_abc:
            first.append(spec("abc", "abc", None))
        first += [spec("coarse", controller, tau) for tau in coarse]
        runner.run(first, collector(first))
        if passive_trial is None:
            if runner.stopped_by is None:
                raise SeatctlError(
                    "the passive reference run gave no metrics; check the "
                    "excitation and --settle/--measure"
                )
            for s2, o2 in unscored:  # keep what was measured, unscored
                store(make_trial(s2, o2, None))

    if runner.stopped_by is None and refine_step_s > 0.0 and len(coarse) > 1:
        best_coarse = _choose(sweep)
        if best_coarse is not None:
            step = min(b - a for a, b in itertools.pairwise(coarse))
            fine = [
                tau
                for tau in refine_grid(
                    best_coarse, step, refine_step_s, coarse[0], coarse[-1], period_s
                )
                if tau not in sweep
            ]
            if fine:
                second = [spec("refine", controller, tau) for tau in fine]
                runner.run(second, collector(second))

    chosen = _choose(sweep)
    if runner.stopped_by is None and repeats > 0 and chosen is not None:
        third = [spec("repeat", controller, chosen, k + 1) for k in range(repeats)]
        runner.run(third, collector(third))

    trials = tuple(sorted(sweep.values(), key=lambda t: t.tau_s or 0.0))
    at_edge = chosen is not None and len(coarse) > 1 and chosen in (coarse[0], coarse[-1])
    flat: Flatness | None = None
    tau_s: float | None = chosen
    tau_source: str | None = None if chosen is None else "sweep"
    if chosen is not None:
        own = [sweep[chosen].score]
        own += [t.score for t in repeat_trials if t.outcome.is_complete]
        flat = flatness(trials, chosen, own, resolution=resolution, min_width_s=flat_width_s)
        if flat.is_flat:
            # No choice to offer: the law gets the tau_c the measured delay calls for.
            if delay is not None:
                tau_s = _tau_of(
                    _ticks(
                        tau_for_delay(
                            delay.delay_s,
                            controller,
                            config.controller.release_rate_a_s,
                            config.excitation.frequency_hz,
                        ),
                        period_s,
                    ),
                    period_s,
                )
                tau_source = "delay"
            else:
                tau_s, tau_source = None, None
    return CalibrationResult(
        tau_s=tau_s,
        trials=trials,
        passive=passive_trial,
        abc=abc_trial,
        score=score,
        controller=controller,
        backend=config.backend.name,
        settle_s=settle_s,
        measure_s=measure_s,
        complete=runner.stopped_by is None,
        stopped_by=runner.stopped_by,
        at_edge=at_edge,
        wall_time_s=time.monotonic() - t_start,
        tau_source=tau_source,
        sweep_tau_s=chosen,
        repeats=tuple(repeat_trials),
        flat=flat,
        delay=delay,
        delay_error=delay_error,
        probe=probe,
    )


def _fit_probe(
    config: Config, probe: ProbeOutcome, settle_s: float
) -> tuple[DelayFit | None, str | None]:
    from seatctl.kernels.model.plant import plant_params

    # The damper's shape and the lever ratio are the config's model of the seat (on a rig
    # from `seatctl identify`); mass and force gains are fitted.
    model = plant_params(config.plant, config.runtime.period_s)
    rec = probe.record
    try:
        fit = fit_actuator_delay(
            rec.acc_seat,
            rec.acc_base,
            rec.rel_disp,
            rec.command_a,
            rec.period_s,
            r_d=model.r_d,
            alpha3_s_m=model.damper.alpha3,
            k_1_s=model.damper.k,
            skip_s=settle_s,
        )
    except SeatctlError as exc:
        return None, str(exc)
    return fit, None


def _choose(sweep: Mapping[float, Trial]) -> float | None:
    scored = [
        (t.score, tau)
        for tau, t in sweep.items()
        if t.outcome.is_complete and math.isfinite(t.score)
    ]
    if not scored:
        return None
    # On a tie the smaller tau_c wins: less prediction for the same result.
    return min(scored)[1]


def default_runner(
    config: Config, *, pause_s: float = 2.0, workers: int | None = None
) -> SimulatorRunner | DaemonRunner:
    """The runner for the configured backend: the parallel simulator for ``sim`` on the
    virtual clock's fast path, the real-time daemon for everything else."""
    if config.backend.name == "sim":
        return SimulatorRunner(workers)
    return DaemonRunner(pause_s)


# -- the result as written into a config file -----------------------------------------


def format_tau(tau_s: float) -> str:
    """tau_c as written into a config: at least 3 decimals, no float noise."""
    text = f"{tau_s:.6f}".rstrip("0")
    whole, _, frac = text.partition(".")
    return f"{whole}.{frac.ljust(3, '0')}"
