"""Closed-loop simulation on the virtual clock, as fast as the machine allows.

The whole run is one compiled loop, but every tick inside it is the daemon's tick: the
sim backend's sensor model, :func:`seatctl.kernels.tick.control_tick` (estimator,
controller, watchdog) and the plant step, in the daemon's order. ``seatctl run --clock
virtual`` drives the same kernels one tick at a time from Python and gets the same
numbers.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from seatctl.config import Config, evaluation_skip_s
from seatctl.errors import UsageError
from seatctl.excitation import BaseMotion, make_excitation
from seatctl.kernels.control.controller import controller_reset, law_mass_estimate_kg
from seatctl.kernels.control.estimator import (
    EST_QD,
    EST_X,
    EST_XD,
    EST_ZD,
    ESTIMATE_SIZE,
    estimator_calibrate,
    estimator_finish_calibration,
    estimator_params,
    ideal_estimate,
    new_estimator_state,
    offset_window_ticks,
)
from seatctl.kernels.control.params import (
    RECORD_NAMES,
    RECORD_SIZE,
    controller_params,
    controller_state_size,
)
from seatctl.kernels.jit import inlined_kernel, kernel
from seatctl.kernels.layout import declare_layout
from seatctl.kernels.model.plant import (
    IA,
    QD,
    PlantParams,
    Q,
    command_history_size,
    plant_params,
    plant_step,
    seat_acceleration,
)
from seatctl.kernels.model.sensors import (
    NoiseStream,
    SensorParams,
    measure,
    noise_seed,
    sensor_params,
)
from seatctl.kernels.tick import (
    TickInputs,
    TickOutputs,
    TickParams,
    TickState,
    control_tick,
    control_tick_ideal,
)
from seatctl.kernels.watchdog import (
    new_watchdog_state,
    trip_counts,
    watchdog_params,
)
from seatctl.metrics.summary import Metrics, base_metrics, compute_metrics

#: Columns of a simulation trace, one per channel, in column order.
TRACE = declare_layout(
    "simulation trace",
    *(
        (name, 1)
        for name in (
            "acc_seat",
            "acc_base",
            "rel_disp",
            "rel_vel",
            "z",
            "zd",
            "acc_seat_meas",
            "acc_base_meas",
            "rel_disp_meas",
            "i_cmd",
            "i_actual",
            *RECORD_NAMES,
            "est_x",
            "est_xd",
            "est_zd",
            "est_qd",
        )
    ),
)
#: Channels of a simulation trace, in column order.
CHANNELS: tuple[str, ...] = TRACE.names()
# Column numbers as constants the compiled loop can fold in.
_COL_ACC_SEAT = TRACE["acc_seat"]
_COL_ACC_BASE = TRACE["acc_base"]
_COL_REL_DISP = TRACE["rel_disp"]
_COL_REL_VEL = TRACE["rel_vel"]
_COL_Z = TRACE["z"]
_COL_ZD = TRACE["zd"]
_COL_ACC_SEAT_MEAS = TRACE["acc_seat_meas"]
_COL_ACC_BASE_MEAS = TRACE["acc_base_meas"]
_COL_REL_DISP_MEAS = TRACE["rel_disp_meas"]
_COL_I_CMD = TRACE["i_cmd"]
_COL_I_ACTUAL = TRACE["i_actual"]
_COL_RECORD = TRACE[RECORD_NAMES[0]]
_COL_EST_X = TRACE["est_x"]
_COL_EST_XD = TRACE["est_xd"]
_COL_EST_ZD = TRACE["est_zd"]
_COL_EST_QD = TRACE["est_qd"]


class ClosedLoopParams(NamedTuple):
    """Parameters of a whole simulated run: plant, sensors, the daemon's tick, activation."""

    plant: PlantParams
    sensors: SensorParams
    tick: TickParams
    #: Ticks of the at-rest activation window (sensor offsets measured).
    rest_ticks: int


class ClosedLoopState(NamedTuple):
    """State of a simulated run: the plant, its command history and the tick's vectors."""

    plant: NDArray[np.float64]
    history: NDArray[np.float64]
    tick: TickState


class BaseInputs(NamedTuple):
    """What drives a run: base displacement, velocity, acceleration per tick (one sample
    more than ticks), and the sensor noise (activation window first)."""

    z: NDArray[np.float64]
    zd: NDArray[np.float64]
    zdd: NDArray[np.float64]
    noise: NDArray[np.float64]


# The entries unpack their bundles once and hand the helpers only the fields they use:
# a bundle passed on whole costs a copy of every field at each call the compiler keeps;
# the per-tick helper is inlined (the loop measurably slowed as a call).


@kernel
def _activate(
    sp: SensorParams,
    rest_ticks: int,
    est_state: NDArray[np.float64],
    noise: NDArray[np.float64],
    meas: NDArray[np.float64],
) -> None:
    # The seat is at rest and the platform still; offsets are measured.
    for j in range(rest_ticks):
        measure(0.0, 0.0, 0.0, noise[j], sp, meas)
        estimator_calibrate(est_state, meas[0], meas[1], meas[2])
    estimator_finish_calibration(est_state)


@inlined_kernel
def _write_row(
    row: NDArray[np.float64],
    acc_seat: float,
    acc_base: float,
    plant: NDArray[np.float64],
    z: float,
    zd: float,
    sample: TickInputs,
    current: float,
    i_actual: float,
    est: NDArray[np.float64],
    rec: NDArray[np.float64],
) -> None:
    # One row of the trace, in the column order of TRACE.
    row[_COL_ACC_SEAT] = acc_seat
    row[_COL_ACC_BASE] = acc_base
    row[_COL_REL_DISP] = plant[Q]
    row[_COL_REL_VEL] = plant[QD]
    row[_COL_Z] = z
    row[_COL_ZD] = zd
    row[_COL_ACC_SEAT_MEAS] = sample.acc_seat
    row[_COL_ACC_BASE_MEAS] = sample.acc_base
    row[_COL_REL_DISP_MEAS] = sample.rel_disp
    row[_COL_I_CMD] = current
    row[_COL_I_ACTUAL] = i_actual
    for r in range(rec.shape[0]):
        row[_COL_RECORD + r] = rec[r]
    row[_COL_EST_X] = est[EST_X]
    row[_COL_EST_XD] = est[EST_XD]
    row[_COL_EST_ZD] = est[EST_ZD]
    row[_COL_EST_QD] = est[EST_QD]


@kernel
def _run(
    params: ClosedLoopParams, state: ClosedLoopState, inputs: BaseInputs, out: NDArray[np.float64]
) -> None:
    # The daemon's order every tick: the sim backend's sample (fresh, no age, no overrun),
    # control_tick, the write, and the plant moves on.
    pp, sp, tp, rest_ticks = params
    plant, history, ts = state
    z, zd, zdd, noise = inputs
    meas = np.zeros(3)
    est, rec = np.zeros(ESTIMATE_SIZE), np.zeros(RECORD_SIZE)
    outputs = TickOutputs(est, rec)
    _activate(sp, rest_ticks, ts.estimator, noise, meas)
    for k in range(out.shape[0]):
        acc_seat = seat_acceleration(plant, history, k, pp)
        measure(acc_seat, zdd[k], plant[Q], noise[rest_ticks + k], sp, meas)
        sample = TickInputs(True, 0.0, meas[0], meas[1], meas[2], False, False)
        i_actual = plant[IA]
        current = control_tick(tp, ts, sample, outputs)
        row = out[k]
        _write_row(row, acc_seat, zdd[k], plant, z[k], zd[k], sample, current, i_actual, est, rec)
        plant_step(plant, history, k, current, zdd[k], zdd[k + 1], pp)


@kernel
def _run_ideal(
    params: ClosedLoopParams, state: ClosedLoopState, inputs: BaseInputs, out: NDArray[np.float64]
) -> None:
    # As _run, with the controller handed the true state instead of the estimate.
    pp, sp, tp, rest_ticks = params
    plant, history, ts = state
    z, zd, zdd, noise = inputs
    meas = np.zeros(3)
    est, rec = np.zeros(ESTIMATE_SIZE), np.zeros(RECORD_SIZE)
    outputs = TickOutputs(est, rec)
    _activate(sp, rest_ticks, ts.estimator, noise, meas)
    for k in range(out.shape[0]):
        acc_seat = seat_acceleration(plant, history, k, pp)
        measure(acc_seat, zdd[k], plant[Q], noise[rest_ticks + k], sp, meas)
        sample = TickInputs(True, 0.0, meas[0], meas[1], meas[2], False, False)
        ideal_estimate(plant[Q], plant[QD], z[k], zd[k], acc_seat, zdd[k], est)
        i_actual = plant[IA]
        current = control_tick_ideal(tp, ts, sample, outputs)
        row = out[k]
        _write_row(row, acc_seat, zdd[k], plant, z[k], zd[k], sample, current, i_actual, est, rec)
        plant_step(plant, history, k, current, zdd[k], zdd[k + 1], pp)


@dataclass(frozen=True, slots=True)
class SimulationTrace:
    """Per-tick channels of one run (see :data:`CHANNELS`) and what produced them."""

    period_s: float
    data: NDArray[np.float64]
    controller: str
    excitation: str
    watchdog_trips: dict[str, int] = field(default_factory=dict)
    #: The law's estimate of the seated mass at the end of the run [kg] (None: no such law).
    mass_estimate_kg: float | None = None

    def channel(self, name: str) -> NDArray[np.float64]:
        """One channel as a 1-D array view."""
        return np.asarray(self.data[:, TRACE[name]], dtype=np.float64)

    @property
    def t(self) -> NDArray[np.float64]:
        """Tick times [s] from the start of the excitation."""
        return np.arange(self.data.shape[0], dtype=np.float64) * self.period_s


def simulate_trace(
    config: Config, *, ideal_sensors: bool = False, motion: BaseMotion | None = None
) -> SimulationTrace:
    """Run the closed loop over the whole excitation on the virtual clock.

    Parameters
    ----------
    config
        Resolved configuration (plant, sensors, estimator, controller, excitation, ...).
    ideal_sensors
        Hand the controller the true state instead of the estimate (analysis only).
    motion
        Base motion to use instead of generating ``config.excitation``.

    Returns
    -------
    SimulationTrace
        Every channel per tick.
    """
    period_s = config.runtime.period_s
    if motion is None:
        motion = make_excitation(config.excitation, period_s)
    n = len(motion.t) - 1
    pp = plant_params(config.plant, period_s)
    cp = controller_params(config)
    n_rest = offset_window_ticks(config.estimator, period_s)
    noise = NoiseStream(noise_seed(config)).draw(n_rest + n)
    ctrl_state = np.zeros(controller_state_size(cp))
    controller_reset(cp, ctrl_state)
    wd_state = new_watchdog_state()
    tick_params = TickParams(
        estimator_params(config.estimator, period_s), cp, watchdog_params(config.watchdog)
    )
    params = ClosedLoopParams(pp, sensor_params(config.sensors), tick_params, n_rest)
    state = ClosedLoopState(
        np.zeros(3),
        np.zeros(command_history_size(pp)),
        TickState(new_estimator_state(), ctrl_state, wd_state),
    )
    inputs = BaseInputs(
        np.ascontiguousarray(motion.z),
        np.ascontiguousarray(motion.zd),
        np.ascontiguousarray(motion.zdd),
        noise,
    )
    out = np.zeros((n, TRACE.size))
    (_run_ideal if ideal_sensors else _run)(params, state, inputs, out)
    return SimulationTrace(
        period_s=period_s,
        data=out,
        controller=config.controller.name,
        excitation=motion.name,
        watchdog_trips=trip_counts(wd_state),
        mass_estimate_kg=law_mass_estimate_kg(cp, ctrl_state),
    )


class SimulationResult:
    """A simulated run: its trace, the seat metrics and the excitation's own metrics.

    Metrics are computed on the channels as the sensors measured them, as on a rig and as
    ``seatctl run`` computes them; the trace also keeps the true values for plots. The
    base's metrics are computed when first asked for: compare, campaigns and tuning never
    read them, and they cost a fifth of a simulation's metrics.

    Parameters
    ----------
    trace
        The run's channels.
    metrics
        The seat's metrics.
    config
        The configuration that ran (the metrics window of the base's metrics).
    """

    __slots__ = ("_base", "_config", "metrics", "trace")

    def __init__(self, trace: SimulationTrace, metrics: Metrics, config: Config) -> None:
        self.trace = trace
        self.metrics = metrics
        self._config = config
        self._base: Metrics | None = None

    @property
    def base(self) -> Metrics:
        """The base (excitation) acceleration's own metrics."""
        if self._base is None:
            self._base = base_trace_metrics(self.trace, self._config)
        return self._base


def trace_metrics(trace: SimulationTrace, config: Config) -> tuple[Metrics, Metrics]:
    """docs/design.md 11 metrics of a trace (seat vs. base) and of its base motion alone."""
    return seat_trace_metrics(trace, config), base_trace_metrics(trace, config)


def seat_trace_metrics(trace: SimulationTrace, config: Config) -> Metrics:
    """docs/design.md 11 metrics of a trace's seat, against its base."""
    return compute_metrics(
        trace.channel("acc_seat_meas"),
        1.0 / trace.period_s,
        acc_base=trace.channel("acc_base_meas"),
        rel_disp=trace.channel("rel_disp_meas"),
        current=trace.channel("i_cmd"),
        skip_s=evaluation_skip_s(config),
        mtvv_window_s=config.metrics.mtvv_window_s,
    )


def base_trace_metrics(trace: SimulationTrace, config: Config) -> Metrics:
    """The metrics of a trace's base (excitation) acceleration on its own."""
    return base_metrics(
        trace.channel("acc_base_meas"),
        1.0 / trace.period_s,
        skip_s=evaluation_skip_s(config),
        mtvv_window_s=config.metrics.mtvv_window_s,
    )


def simulate(
    config: Config, *, ideal_sensors: bool = False, motion: BaseMotion | None = None
) -> SimulationResult:
    """Simulate the configured case and compute its metrics (``seatctl simulate``).

    Parameters
    ----------
    config
        Resolved configuration.
    ideal_sensors
        Bypass the estimator with the true state (analysis only).
    motion
        Base motion instead of ``config.excitation``.
    """
    trace = simulate_trace(config, ideal_sensors=ideal_sensors, motion=motion)
    try:
        seat = seat_trace_metrics(trace, config)
    except ValueError as exc:
        raise UsageError(
            f"{exc}: run longer (--duration, excitation.duration_s) or skip less (metrics.skip_s)"
        ) from exc
    # The base's window is the seat's, so what could refuse it has refused already.
    return SimulationResult(trace, seat, config)
