"""How a calibration run on the daemon ended: the fields every outcome records, and
whether it left current on."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Protocol

if TYPE_CHECKING:
    # The runtime (and numba) is imported only by the code that runs the daemon.
    from seatctl.runtime.loop import RunResult


class Ending(Protocol):
    """What a safe stop is judged on."""

    @property
    def final_current_a(self) -> float: ...

    @property
    def amplifier_enabled_at_exit(self) -> bool: ...


def ending_fields(result: RunResult, started_t: float, ended_t: float) -> dict[str, Any]:
    """The outcome fields shared by every trial: how it stopped and when.

    Parameters
    ----------
    result
        What ``run_daemon`` returned.
    started_t, ended_t
        ``time.monotonic`` just before and after the run [s].

    Returns
    -------
    dict
        ``stopped_by``, ``final_current_a``, ``amplifier_enabled_at_exit``, ``started_t``,
        ``ended_t`` and ``watchdog_trips`` (a copy), as keyword arguments of an outcome.
    """
    return {
        "stopped_by": result.stopped_by,
        "final_current_a": result.final_current_a,
        "amplifier_enabled_at_exit": result.amplifier_enabled_at_exit,
        "started_t": started_t,
        "ended_t": ended_t,
        "watchdog_trips": dict(result.watchdog_trips),
    }


def left_energised(ending: Ending) -> bool:
    """True when a run did not reach its safe state (0 A written, amplifier disabled).

    Parameters
    ----------
    ending
        The run's outcome.
    """
    return ending.final_current_a != 0.0 or ending.amplifier_enabled_at_exit
