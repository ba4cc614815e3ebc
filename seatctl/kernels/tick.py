"""The per-tick pipeline: sample -> estimator -> controller -> watchdog (docs/design.md 8).

The daemon calls :func:`control_tick` once per tick from its loop; the simulator's
whole-run kernel calls the very same function inside its loop. There is no second copy.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from seatctl.kernels.control.controller import (
    controller_output_cut,
    controller_reset,
    controller_step,
)
from seatctl.kernels.control.estimator import EstimatorParams, estimator_reset, estimator_step
from seatctl.kernels.control.params import ControllerParams
from seatctl.kernels.jit import kernel
from seatctl.kernels.watchdog import (
    LAST_COMMAND,
    REASON_STALL,
    WatchdogParams,
    is_latched,
    sample_in_range,
    watchdog_step,
    watchdog_trip,
    watchdog_wants_reset,
)


@kernel
def control_tick(
    ep: EstimatorParams,
    est_state: NDArray[np.float64],
    cp: ControllerParams,
    ctrl_state: NDArray[np.float64],
    wp: WatchdogParams,
    wd_state: NDArray[np.float64],
    fresh: bool,
    sample_age_s: float,
    ideal: bool,
    acc_seat: float,
    acc_base: float,
    rel_disp: float,
    overrun: bool,
    amplifier_fault: bool,
    est: NDArray[np.float64],
    rec: NDArray[np.float64],
) -> float:
    """One control tick; returns the current to write to the amplifier [A].

    Parameters
    ----------
    ep, est_state
        Estimator parameters and state.
    cp, ctrl_state
        Controller parameters and state.
    wp, wd_state
        Watchdog parameters and state.
    fresh
        A new sample arrived (its channels are ``acc_seat``, ``acc_base``, ``rel_disp``).
    sample_age_s
        Age of the newest sample [s] on the host's clock, for the watchdog's stale limit
        (0 in the simulator, where every tick has its sample).
    ideal
        ``est`` already holds the true state (simulator analysis only): skip the estimator.
    acc_seat, acc_base, rel_disp
        The sample's channels: seat and base acceleration [m/s²], relative
        displacement [m].
    overrun, amplifier_fault
        Passed to the watchdog.
    est, rec
        Estimate and controller record, written in place.
    """
    if fresh and sample_in_range(wp, acc_seat, acc_base, rel_disp):
        if not ideal:
            estimator_step(est_state, acc_seat, acc_base, rel_disp, ep, est)
        command = controller_step(cp, ctrl_state, est, rec)
    else:
        # No usable data: hold the last command until the watchdog declares the data stale
        # (or, for a NaN or implausible sample, trips at once). Such a sample never reaches
        # the estimator: one NaN there would poison every filter state for good.
        command = wd_state[LAST_COMMAND]
    wd_state[LAST_COMMAND] = command if command == command else 0.0
    current = watchdog_step(
        wd_state,
        wp,
        fresh,
        sample_age_s,
        acc_seat,
        acc_base,
        rel_disp,
        command,
        overrun,
        amplifier_fault,
    )
    if is_latched(wd_state):
        controller_output_cut(cp, ctrl_state)
    if watchdog_wants_reset(wd_state):
        # A non-finite command means a state went bad: start the filters and the law over
        # (the sensor offsets measured at activation are kept).
        controller_reset(cp, ctrl_state)
        if not ideal:
            estimator_reset(est_state)
    return current


@kernel
def restart_after_stall(
    cp: ControllerParams,
    ctrl_state: NDArray[np.float64],
    est_state: NDArray[np.float64],
    wd_state: NDArray[np.float64],
) -> float:
    """The loop stalled: latch 0 A (reason ``stall``) and start the law and the filters over.

    Whatever the estimator integrated and the law remembered describes a seat of before
    the stall; both restart from rest (the sensor offsets measured at activation are
    kept), and settle on fresh samples while the watchdog waits for its clean run.

    Returns
    -------
    float
        0.0, the current to write on this tick [A].
    """
    watchdog_trip(wd_state, REASON_STALL)
    wd_state[LAST_COMMAND] = 0.0
    controller_reset(cp, ctrl_state)
    controller_output_cut(cp, ctrl_state)
    estimator_reset(est_state)
    return 0.0
