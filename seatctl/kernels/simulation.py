"""Closed-loop simulation on the virtual clock, as fast as the machine allows.

The whole run is one compiled loop, but every tick inside it is the daemon's tick: the
sim backend's sensor model, :func:`seatctl.kernels.tick.control_tick` (estimator,
controller, watchdog) and the plant step, in the daemon's order. ``seatctl run --clock
virtual`` drives the same kernels one tick at a time from Python and gets the same
numbers.
"""

from __future__ import annotations

from dataclasses import dataclass, field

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
    EstimatorParams,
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
    ControllerParams,
    controller_params,
    controller_state_size,
)
from seatctl.kernels.jit import kernel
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
from seatctl.kernels.tick import control_tick
from seatctl.kernels.watchdog import (
    WatchdogParams,
    new_watchdog_state,
    trip_counts,
    watchdog_params,
)
from seatctl.metrics.summary import Metrics, base_metrics, compute_metrics

#: Channels of a simulation trace, in column order.
CHANNELS: tuple[str, ...] = (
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
_C = {name: i for i, name in enumerate(CHANNELS)}
_REC0 = _C[RECORD_NAMES[0]]


@kernel
def _run(
    pp: PlantParams,
    sp: SensorParams,
    ep: EstimatorParams,
    cp: ControllerParams,
    wp: WatchdogParams,
    z: NDArray[np.float64],
    zd: NDArray[np.float64],
    zdd: NDArray[np.float64],
    noise: NDArray[np.float64],
    n_rest: int,
    ideal: bool,
    plant: NDArray[np.float64],
    history: NDArray[np.float64],
    est_state: NDArray[np.float64],
    ctrl_state: NDArray[np.float64],
    wd_state: NDArray[np.float64],
    out: NDArray[np.float64],
) -> None:
    meas = np.zeros(3)
    est = np.zeros(ESTIMATE_SIZE)
    rec = np.zeros(RECORD_SIZE)
    # Activation: the seat is at rest and the platform still; offsets are measured.
    for j in range(n_rest):
        measure(0.0, 0.0, 0.0, noise[j], sp, meas)
        estimator_calibrate(est_state, meas[0], meas[1], meas[2])
    estimator_finish_calibration(est_state)
    n = out.shape[0]
    for k in range(n):
        acc_seat = seat_acceleration(plant, history, k, pp)
        measure(acc_seat, zdd[k], plant[Q], noise[n_rest + k], sp, meas)
        if ideal:
            ideal_estimate(plant[Q], plant[QD], z[k], zd[k], acc_seat, zdd[k], est)
        i_actual = plant[IA]
        current = control_tick(
            ep,
            est_state,
            cp,
            ctrl_state,
            wp,
            wd_state,
            True,
            0.0,
            ideal,
            meas[0],
            meas[1],
            meas[2],
            False,
            False,
            est,
            rec,
        )
        row = out[k]
        row[0] = acc_seat
        row[1] = zdd[k]
        row[2] = plant[Q]
        row[3] = plant[QD]
        row[4] = z[k]
        row[5] = zd[k]
        row[6] = meas[0]
        row[7] = meas[1]
        row[8] = meas[2]
        row[9] = current
        row[10] = i_actual
        for r in range(rec.shape[0]):
            row[11 + r] = rec[r]
        row[11 + RECORD_SIZE] = est[EST_X]
        row[12 + RECORD_SIZE] = est[EST_XD]
        row[13 + RECORD_SIZE] = est[EST_ZD]
        row[14 + RECORD_SIZE] = est[EST_QD]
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
        return np.asarray(self.data[:, _C[name]], dtype=np.float64)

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
    plant = np.zeros(3)
    history = np.zeros(command_history_size(pp))
    est_state = new_estimator_state()
    ctrl_state = np.zeros(controller_state_size(cp))
    controller_reset(cp, ctrl_state)
    wd_state = new_watchdog_state()
    out = np.zeros((n, len(CHANNELS)))
    _run(
        pp,
        sensor_params(config.sensors),
        estimator_params(config.estimator, period_s),
        cp,
        watchdog_params(config.watchdog),
        np.ascontiguousarray(motion.z),
        np.ascontiguousarray(motion.zd),
        np.ascontiguousarray(motion.zdd),
        noise,
        n_rest,
        ideal_sensors,
        plant,
        history,
        est_state,
        ctrl_state,
        wd_state,
        out,
    )
    return SimulationTrace(
        period_s=period_s,
        data=out,
        controller=config.controller.name,
        excitation=motion.name,
        watchdog_trips=trip_counts(wd_state),
        mass_estimate_kg=law_mass_estimate_kg(cp, ctrl_state),
    )


@dataclass(frozen=True, slots=True)
class SimulationResult:
    """A simulated run: its trace, the seat metrics and the excitation's own metrics.

    Metrics are computed on the channels as the sensors measured them, as on a rig and as
    ``seatctl run`` computes them; the trace also keeps the true values for plots.
    """

    trace: SimulationTrace
    metrics: Metrics
    base: Metrics


def trace_metrics(trace: SimulationTrace, config: Config) -> tuple[Metrics, Metrics]:
    """docs/design.md 11 metrics of a trace (seat vs. base) and of its base motion alone."""
    fs = 1.0 / trace.period_s
    seat = compute_metrics(
        trace.channel("acc_seat_meas"),
        fs,
        acc_base=trace.channel("acc_base_meas"),
        rel_disp=trace.channel("rel_disp_meas"),
        current=trace.channel("i_cmd"),
        skip_s=evaluation_skip_s(config),
        mtvv_window_s=config.metrics.mtvv_window_s,
    )
    base = base_metrics(
        trace.channel("acc_base_meas"),
        fs,
        skip_s=evaluation_skip_s(config),
        mtvv_window_s=config.metrics.mtvv_window_s,
    )
    return seat, base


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
        seat, base = trace_metrics(trace, config)
    except ValueError as exc:
        raise UsageError(
            f"{exc}: run longer (--duration, excitation.duration_s) or skip less (metrics.skip_s)"
        ) from exc
    return SimulationResult(trace=trace, metrics=seat, base=base)
