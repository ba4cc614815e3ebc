"""Watchdog between controller and amplifier, in every mode (docs/design.md 8).

LinuxCNC estop-latch semantics: any fault latches the output at 0 A, and only a clean run
of ``rearm_ticks`` ticks (fresh, in-range, finite, no overrun, amplifier healthy) re-arms
it. Whatever happens, what leaves here is finite and in [0, I_max] with I_max <= 2.0 A,
whatever the config asked for.

Staleness is judged by the age of the newest sample on the host's clock
(``watchdog.stale_age_s``), not by counting ticks or timed-out reads: a frame a fraction
of a period late is not a missing sample, and a sample older than the limit is stale
however the ticks around it went. A stall of the loop itself (``watchdog.stall_periods``,
detected by the daemon's loop, which owns the clock) trips with its own reason through
:func:`watchdog_trip`.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from seatctl.config import I_MAX_HARD_LIMIT_A, WatchdogConfig
from seatctl.kernels.jit import kernel
from seatctl.kernels.layout import declare_layout

#: Trip reasons (indices into the counters).
REASON_NONE, REASON_NONFINITE, REASON_STALE, REASON_OUT_OF_RANGE, REASON_OVERRUN = range(5)
REASON_AMPLIFIER = 5
REASON_STALL = 6
REASON_NAMES = ("none", "nonfinite", "stale", "out_of_range", "overrun", "amplifier", "stall")
_N_REASONS = len(REASON_NAMES)

# State vector layout (age: the newest sample's age at the last tick [s]; counts: trips
# so far, one slot per reason).
_STATE = declare_layout(
    "watchdog state",
    ("age", 1),
    ("clean", 1),
    ("overruns", 1),
    ("latched", 1),
    ("last_command", 1),
    ("reset", 1),
    ("active", 1),
    ("counts", _N_REASONS),
)
_AGE = _STATE["age"]
_CLEAN = _STATE["clean"]
_OVERRUNS = _STATE["overruns"]
_LATCHED = _STATE["latched"]
LAST_COMMAND = _STATE["last_command"]
_RESET = _STATE["reset"]
_ACTIVE = _STATE["active"]
_COUNTS = _STATE["counts"]
STATE_SIZE = _STATE.size


class TickInputs(NamedTuple):
    """What one control tick is given: the newest sample and the facts around it.

    Every field is something the watchdog judges; the estimator reads the channels.
    """

    #: A new sample arrived this tick (the channels below are its values).
    fresh: bool
    #: Age of the newest sample on the host's clock [s] (0 for one that just arrived).
    sample_age_s: float
    acc_seat: float
    acc_base: float
    rel_disp: float
    #: The scheduler missed at least one slot before this tick.
    overrun: bool
    #: The amplifier reported a thermal shutdown or another fault.
    amplifier_fault: bool


class WatchdogParams(NamedTuple):
    """Limits, already capped at the hard current limit."""

    i_max_a: float
    stale_age_s: float
    rearm_ticks: int
    acc_limit: float
    rel_disp_limit: float
    overrun_limit: int


def watchdog_params(config: WatchdogConfig) -> WatchdogParams:
    """Kernel parameters; I_max is capped at 2.0 A here as well as in config validation.

    The stale limit is kept half a nanosecond below the configured age: the daemon
    measures ages in whole nanoseconds, and an age of exactly the limit (5 periods of a
    virtual clock against 5 ms) must trip whatever the rounding of either to seconds.
    """
    return WatchdogParams(
        i_max_a=min(config.i_max_a, I_MAX_HARD_LIMIT_A),
        stale_age_s=config.stale_age_s - 0.5e-9,
        rearm_ticks=config.rearm_ticks,
        acc_limit=config.acc_limit_m_s2,
        rel_disp_limit=config.rel_disp_limit_m,
        overrun_limit=config.overrun_limit,
    )


def new_watchdog_state() -> NDArray[np.float64]:
    """An armed watchdog with every counter at zero."""
    return np.zeros(STATE_SIZE)


@kernel
def clamp_current(command_a: float, i_max_a: float) -> float:
    """Finite and in [0, min(i_max_a, 2.0)]; NaN and inf give 0 A."""
    if not i_max_a > 0.0:
        # A zero, negative, -inf or NaN limit allows no current: without this a negative
        # limit came back as the output itself (-1 A, or -inf).
        return 0.0
    limit = i_max_a if i_max_a < I_MAX_HARD_LIMIT_A else I_MAX_HARD_LIMIT_A
    if not math.isfinite(command_a) or not command_a > 0.0:
        return 0.0
    if command_a > limit:
        return limit
    return command_a


@kernel
def sample_in_range(p: WatchdogParams, acc_seat: float, acc_base: float, rel_disp: float) -> bool:
    """Finite and within the plausible limits (|a| <= acc_limit, |q| <= the stroke)."""
    return (
        abs(acc_seat) <= p.acc_limit
        and abs(acc_base) <= p.acc_limit
        and abs(rel_disp) <= p.rel_disp_limit
    )  # comparisons with NaN are False


@kernel
def watchdog_trip(state: NDArray[np.float64], reason: int) -> None:
    """Latch 0 A for ``reason`` (a ``REASON_*``), counting the onset of the fault once.

    ``watchdog_step`` trips through this; the daemon calls it for a fault only it can see
    (``REASON_STALL``). The clean run that re-arms starts again from zero.
    """
    # Count the onset of a fault, not every tick it lasts.
    if state[_ACTIVE] != reason:
        state[_COUNTS + reason] += 1.0
    state[_ACTIVE] = reason
    state[_LATCHED] = 1.0
    state[_CLEAN] = 0.0


@kernel
def watchdog_step(
    p: WatchdogParams, state: NDArray[np.float64], inputs: TickInputs, command_a: float
) -> float:
    """The current that may reach the amplifier this tick [A].

    Parameters
    ----------
    p
        Limits.
    state
        Watchdog state, updated in place.
    inputs
        This tick's sample and facts; at ``p.stale_age_s`` or older the data is stale,
        whatever ``inputs.fresh`` says.
    command_a
        The controller's output (or, without a fresh sample, its last output).

    Returns
    -------
    float
        Safe current: 0 while latched, else ``command_a`` clamped to [0, I_max].
    """
    fresh, sample_age_s, overrun = inputs.fresh, inputs.sample_age_s, inputs.overrun
    state[_RESET] = 0.0
    fault = REASON_NONE
    state[_AGE] = sample_age_s
    if overrun:
        state[_OVERRUNS] += 1.0
    else:
        state[_OVERRUNS] = 0.0

    if inputs.amplifier_fault:
        fault = REASON_AMPLIFIER
    elif not sample_age_s < p.stale_age_s:
        fault = REASON_STALE  # a NaN age is stale too
    elif state[_OVERRUNS] >= p.overrun_limit:
        fault = REASON_OVERRUN
    elif fresh and not sample_in_range(p, inputs.acc_seat, inputs.acc_base, inputs.rel_disp):
        fault = REASON_OUT_OF_RANGE  # also catches NaN samples
    elif not math.isfinite(command_a):
        fault = REASON_NONFINITE
        state[_RESET] = 1.0

    if fault != REASON_NONE:
        watchdog_trip(state, fault)
        return 0.0
    state[_ACTIVE] = REASON_NONE
    if state[_LATCHED] != 0.0:
        # Re-arming needs fresh data: a stale stretch does not count as clean.
        if fresh and not overrun:
            state[_CLEAN] += 1.0
        else:
            state[_CLEAN] = 0.0
        if state[_CLEAN] < p.rearm_ticks:
            return 0.0
        state[_LATCHED] = 0.0
    return clamp_current(command_a, p.i_max_a)


@kernel
def watchdog_wants_reset(state: NDArray[np.float64]) -> bool:
    """The last tick saw a non-finite command: the controller must be reset."""
    return state[_RESET] != 0.0


@kernel
def total_trips(state: NDArray[np.float64]) -> int:
    """Trips of every reason so far (the UDP command packet carries this)."""
    total = 0.0
    for i in range(1, _N_REASONS):
        total += state[_COUNTS + i]
    return int(total)


def trip_counts(state: NDArray[np.float64]) -> dict[str, int]:
    """Trips so far by reason name."""
    return {name: int(state[_COUNTS + i]) for i, name in enumerate(REASON_NAMES) if i > 0}


@kernel
def is_latched(state: NDArray[np.float64]) -> bool:
    """The watchdog is holding 0 A until a clean run re-arms it."""
    return state[_LATCHED] != 0.0
