"""The per-tick pipeline: sample -> estimator -> controller -> watchdog (docs/design.md 8).

The daemon calls :func:`control_tick` once per tick from its loop; the simulator's
whole-run kernel calls the very same function inside its loop. There is no second copy.
The simulator's ideal-sensor analysis enters through :func:`control_tick_ideal`, which
runs the same law and watchdog on the true state instead of the estimate.

Every kernel here takes its arguments in one order: parameters, state, inputs, outputs,
each a bundle (:class:`TickParams`, :class:`TickState`, :class:`TickInputs`,
:class:`TickOutputs`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from seatctl.kernels.control.controller import (
    controller_output_cut,
    controller_reset,
    controller_step,
)
from seatctl.kernels.control.estimator import EstimatorParams, estimator_reset, estimator_step
from seatctl.kernels.control.params import ControllerParams
from seatctl.kernels.jit import inlined_kernel, kernel
from seatctl.kernels.watchdog import (
    LAST_COMMAND,
    REASON_STALL,
    TickInputs,
    WatchdogParams,
    is_latched,
    sample_in_range,
    watchdog_step,
    watchdog_trip,
    watchdog_wants_reset,
)


class TickParams(NamedTuple):
    """Parameters of the per-tick pipeline, one bundle per stage."""

    estimator: EstimatorParams
    controller: ControllerParams
    watchdog: WatchdogParams


class TickState(NamedTuple):
    """State vectors of the per-tick pipeline, updated in place."""

    estimator: NDArray[np.float64]
    controller: NDArray[np.float64]
    watchdog: NDArray[np.float64]


class TickOutputs(NamedTuple):
    """What a tick writes besides the current: the estimate and the controller record."""

    estimate: NDArray[np.float64]
    record: NDArray[np.float64]


# The entries unpack their bundles once and hand the helpers only the fields they use: a
# bundle passed on whole costs a copy of every field at each call the compiler keeps. The
# shared helpers are inlined; as calls they slowed the simulator's loop by about 5 %.


@inlined_kernel
def _law_and_watchdog(
    cp: ControllerParams,
    wp: WatchdogParams,
    ctrl_state: NDArray[np.float64],
    wd_state: NDArray[np.float64],
    inputs: TickInputs,
    usable: bool,
    est: NDArray[np.float64],
    rec: NDArray[np.float64],
) -> float:
    # The part both entries share: the law on the estimate, the watchdog after it.
    # No usable data: hold the last command until the watchdog declares the data stale (or,
    # for a NaN or implausible sample, trips at once). Such a sample never reaches the
    # estimator: one NaN there would poison every filter state for good.
    command = controller_step(cp, ctrl_state, est, rec) if usable else wd_state[LAST_COMMAND]
    wd_state[LAST_COMMAND] = command if command == command else 0.0
    current = watchdog_step(wp, wd_state, inputs, command)
    if is_latched(wd_state):
        controller_output_cut(cp, ctrl_state)
    if watchdog_wants_reset(wd_state):
        # A non-finite command means a state went bad: start the law over.
        controller_reset(cp, ctrl_state)
    return current


@inlined_kernel
def _usable(wp: WatchdogParams, inputs: TickInputs) -> bool:
    return inputs.fresh and sample_in_range(wp, inputs.acc_seat, inputs.acc_base, inputs.rel_disp)


@kernel
def control_tick(
    params: TickParams, state: TickState, inputs: TickInputs, outputs: TickOutputs
) -> float:
    """One control tick: estimator, controller, watchdog; the current to write [A].

    Parameters
    ----------
    params
        Estimator, controller and watchdog parameters.
    state
        Their state vectors, updated in place.
    inputs
        This tick's sample (channels, freshness, age) and the overrun and amplifier facts
        (the simulator gives every tick a fresh sample of age 0).
    outputs
        The estimate and the controller record, written in place.

    Returns
    -------
    float
        The current that may reach the amplifier [A].
    """
    ep, cp, wp = params
    est_state, ctrl_state, wd_state = state
    est, rec = outputs
    usable = _usable(wp, inputs)
    if usable:
        estimator_step(ep, est_state, inputs.acc_seat, inputs.acc_base, inputs.rel_disp, est)
    current = _law_and_watchdog(cp, wp, ctrl_state, wd_state, inputs, usable, est, rec)
    if watchdog_wants_reset(wd_state):
        # The filters start over with the law (the offsets measured at activation are kept).
        estimator_reset(est_state)
    return current


@kernel
def control_tick_ideal(
    params: TickParams, state: TickState, inputs: TickInputs, outputs: TickOutputs
) -> float:
    """One tick on the true state (the simulator's ``--ideal-sensors`` analysis only).

    As :func:`control_tick`, but ``outputs.estimate`` already holds the true state
    (:func:`seatctl.kernels.control.estimator.ideal_estimate`) and the estimator is skipped.

    Parameters
    ----------
    params
        Estimator, controller and watchdog parameters.
    state
        Their state vectors, updated in place (the estimator's is left alone).
    inputs
        This tick's measured sample and facts, judged by the watchdog as in the daemon.
    outputs
        The true state as the estimate (read), and the controller record (written).

    Returns
    -------
    float
        The current that may reach the amplifier [A].
    """
    _, cp, wp = params
    _, ctrl_state, wd_state = state
    est, rec = outputs
    usable = _usable(wp, inputs)
    return _law_and_watchdog(cp, wp, ctrl_state, wd_state, inputs, usable, est, rec)


@kernel
def restart_after_stall(params: TickParams, state: TickState) -> float:
    """The loop stalled: latch 0 A (reason ``stall``) and start the law and the filters over.

    Whatever the estimator integrated and the law remembered describes a seat of before
    the stall; both restart from rest (the sensor offsets measured at activation are
    kept), and settle on fresh samples while the watchdog waits for its clean run.

    Parameters
    ----------
    params
        The pipeline's parameters.
    state
        Its state vectors, updated in place.

    Returns
    -------
    float
        0.0, the current to write on this tick [A].
    """
    wd_state = state.watchdog
    watchdog_trip(wd_state, REASON_STALL)
    wd_state[LAST_COMMAND] = 0.0
    controller_reset(params.controller, state.controller)
    controller_output_cut(params.controller, state.controller)
    estimator_reset(state.estimator)
    return 0.0
