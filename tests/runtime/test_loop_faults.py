"""Fault drills on the whole daemon: stale sensors, overruns, thermal shutdown (docs/design.md 8).

Each drill runs :func:`run_daemon` on the sim backend with the virtual clock, injects the
fault from ``tick_hook`` (which runs after a tick's write), and reads what the daemon
wrote to the amplifier port. The passive controller at a constant 1 A makes "armed" and
"latched" visible as 1 A and 0 A.
"""

from __future__ import annotations

from collections.abc import Callable

import pytest
from loop_drill_support import FAULT_AT, PASSIVE_A, LoopWrites, passive_config

from drivers.sim import SimBackend
from seatctl.config import Config
from seatctl.runtime.backends import context_for
from seatctl.runtime.clock import VirtualClock
from seatctl.runtime.loop import RunResult, run_daemon


def _drill(
    config: Config,
    ticks: int,
    hook: Callable[[SimBackend, int], None],
    clock: VirtualClock | None = None,
) -> tuple[RunResult, list[float]]:
    backend = SimBackend.from_context(context_for(SimBackend, config))
    writes = LoopWrites(backend)

    def tick_hook(tick: int) -> None:
        hook(backend, tick)

    result = run_daemon(
        config,
        duration_s=ticks * config.runtime.period_s,
        backend=backend,
        clock=clock,
        tick_hook=tick_hook,
        handle_signals=False,
    )
    return result, writes.loop


def test_stale_sensors_force_zero_current_within_five_ticks_and_rearm_after_twenty() -> None:
    resume_at = FAULT_AT + 50

    def hook(backend: SimBackend, tick: int) -> None:
        if tick == FAULT_AT:
            backend.stop_sensors()
        elif tick == resume_at:
            backend.resume_sensors()

    result, loop = _drill(passive_config(), resume_at + 100, hook)
    # loop[k] is tick k + 1; ticks FAULT_AT + 1 ... have no fresh sample.
    stale = loop[FAULT_AT:resume_at]
    assert stale[:4] == [PASSIVE_A] * 4, "last command held while only late"
    assert stale[4:] == [0.0] * (len(stale) - 4), "0 A by the fifth stale tick"
    fresh = loop[resume_at:]
    assert fresh[:19] == [0.0] * 19, "still latched for 19 fresh ticks"
    assert fresh[19:] == [PASSIVE_A] * (len(fresh) - 19), "re-armed on the 20th fresh tick"
    assert result.watchdog_trips["stale"] == 1
    assert result.amplifier_enabled_at_exit is False


def test_stale_stretch_restarts_the_rearm_count() -> None:
    # Fresh for 10 ticks, stale again, then fresh: the clean count starts from zero.
    def hook(backend: SimBackend, tick: int) -> None:
        if tick in (FAULT_AT, FAULT_AT + 20):
            backend.stop_sensors()
        elif tick in (FAULT_AT + 10, FAULT_AT + 30):
            backend.resume_sensors()

    result, loop = _drill(passive_config(), FAULT_AT + 100, hook)
    after = loop[FAULT_AT + 30 :]
    assert after[:19] == [0.0] * 19
    assert after[19] == PASSIVE_A
    assert loop[FAULT_AT + 10 : FAULT_AT + 30] == [0.0] * 20
    assert result.watchdog_trips["stale"] == 2


class OvershootingClock(VirtualClock):
    """A virtual clock whose sleeps wake ``overshoot_ns`` late while ``late`` is set."""

    def __init__(self, overshoot_ns: int) -> None:
        super().__init__()
        self.overshoot_ns = overshoot_ns
        self.late = False

    def sleep_until_ns(self, deadline_ns: int) -> None:
        super().sleep_until_ns(deadline_ns)
        if self.late:
            self.advance(self.overshoot_ns)


@pytest.mark.parametrize("limit", [10, 3])
def test_consecutive_overruns_reach_safe_state(limit: int) -> None:
    config = passive_config(f"watchdog.overrun_limit={limit}")
    period_ns = round(config.runtime.period_s * 1e9)
    clock = OvershootingClock(overshoot_ns=period_ns * 3 // 2)
    recover_at = FAULT_AT + 40

    def hook(backend: SimBackend, tick: int) -> None:
        if tick == FAULT_AT:
            clock.late = True
        elif tick == recover_at:
            clock.late = False

    result, loop = _drill(config, recover_at + 60, hook, clock=clock)
    late = loop[FAULT_AT:recover_at]
    assert late[: limit - 1] == [PASSIVE_A] * (limit - 1), "a few overruns are tolerated"
    assert late[limit - 1 :] == [0.0] * (len(late) - limit + 1), "the K-th one trips"
    on_time = loop[recover_at:]
    assert on_time[:19] == [0.0] * 19
    assert on_time[19:] == [PASSIVE_A] * (len(on_time) - 19)
    assert result.watchdog_trips["overrun"] == 1
    assert result.timing["overruns"] >= len(late)


def test_thermal_flag_gives_zero_amps_on_the_next_tick() -> None:
    clear_at = FAULT_AT + 30

    def hook(backend: SimBackend, tick: int) -> None:
        if tick == FAULT_AT:
            backend.set_thermal_fault(True)
        elif tick == clear_at:
            backend.set_thermal_fault(False)

    result, loop = _drill(passive_config(), clear_at + 60, hook)
    assert loop[FAULT_AT - 1] == PASSIVE_A
    assert loop[FAULT_AT:clear_at] == [0.0] * (clear_at - FAULT_AT), "0 A from the next tick"
    healthy = loop[clear_at:]
    assert healthy[:19] == [0.0] * 19
    assert healthy[19:] == [PASSIVE_A] * (len(healthy) - 19)
    assert result.watchdog_trips["amplifier"] == 1


def test_each_fault_is_counted_by_reason() -> None:
    def hook(backend: SimBackend, tick: int) -> None:
        if tick in (100, 300):
            backend.stop_sensors()
        elif tick in (120, 320):
            backend.resume_sensors()
        elif tick == 500:
            backend.set_thermal_fault(True)
        elif tick == 510:
            backend.set_thermal_fault(False)

    result, _ = _drill(passive_config(), 700, hook)
    assert result.watchdog_trips == {
        "nonfinite": 0,
        "stale": 2,
        "out_of_range": 0,
        "overrun": 0,
        "amplifier": 1,
        "stall": 0,
    }
