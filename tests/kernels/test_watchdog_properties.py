"""Laws of the watchdog kernel that must hold for every input (docs/design.md 8).

Whatever the controller outputs (NaN, +-inf, 1e308, negative), whatever the sensors say,
and whatever limit the parameters carry, the current leaving the watchdog is finite and
in [0, min(I_max, 2.0 A)].
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from seatctl.config import I_MAX_HARD_LIMIT_A, Config, load_config
from seatctl.kernels.control.controller import controller_reset
from seatctl.kernels.control.estimator import (
    ESTIMATE_SIZE,
    estimator_finish_calibration,
    estimator_params,
    new_estimator_state,
)
from seatctl.kernels.control.params import RECORD_SIZE, controller_params, controller_state_size
from seatctl.kernels.tick import TickInputs, TickOutputs, TickParams, TickState, control_tick
from seatctl.kernels.watchdog import (
    WatchdogParams,
    clamp_current,
    is_latched,
    new_watchdog_state,
    trip_counts,
    watchdog_params,
    watchdog_step,
)

#: Any float at all, with the dangerous ones drawn often.
ANY_FLOAT = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from(
        [math.nan, math.inf, -math.inf, 1e308, -1e308, 2.0, 2.0000001, 0.0, -0.0, 5e-324, 1.0]
    ),
)
#: Limits a caller might hand the kernel without going through config validation.
ANY_LIMIT = st.one_of(
    st.floats(min_value=0.0, max_value=I_MAX_HARD_LIMIT_A),
    ANY_FLOAT,
)

TICK = st.tuples(
    ANY_FLOAT,  # command_a
    st.booleans(),  # fresh
    st.one_of(st.floats(0.0, 0.01), ANY_FLOAT),  # sample_age_s
    st.one_of(st.floats(-60.0, 60.0), ANY_FLOAT),  # acc_seat
    st.one_of(st.floats(-60.0, 60.0), ANY_FLOAT),  # acc_base
    st.one_of(st.floats(-0.1, 0.1), ANY_FLOAT),  # rel_disp
    st.booleans(),  # overrun
    st.booleans(),  # amplifier_fault
)


def _bound(i_max_a: float) -> float:
    """The largest current the law allows for a requested limit."""
    if not i_max_a > 0.0:
        return 0.0
    return min(i_max_a, I_MAX_HARD_LIMIT_A)


@settings(max_examples=2000, deadline=None)
@given(command=ANY_FLOAT, i_max_a=ANY_LIMIT)
def test_clamp_current_is_finite_and_within_limit(command: float, i_max_a: float) -> None:
    current = clamp_current(command, i_max_a)
    assert math.isfinite(current)
    assert 0.0 <= current <= _bound(i_max_a)


@settings(max_examples=300, deadline=None)
@given(ticks=st.lists(TICK, min_size=1, max_size=200), i_max_a=ANY_LIMIT)
def test_watchdog_output_is_finite_and_within_limit(
    ticks: list[tuple[float, bool, float, float, float, float, bool, bool]], i_max_a: float
) -> None:
    # Parameters built by hand, not from a validated config: the kernel's own guard is
    # what is under test.
    params = WatchdogParams(
        i_max_a=i_max_a,
        stale_age_s=0.005,
        rearm_ticks=20,
        acc_limit=50.0,
        rel_disp_limit=0.075,
        overrun_limit=10,
    )
    state = new_watchdog_state()
    for command, fresh, age_s, acc_seat, acc_base, rel_disp, overrun, fault in ticks:
        current = watchdog_step(
            params,
            state,
            TickInputs(fresh, age_s, acc_seat, acc_base, rel_disp, overrun, fault),
            command,
        )
        assert math.isfinite(current)
        assert 0.0 <= current <= _bound(i_max_a)
        if not math.isfinite(command) or fault or not age_s < params.stale_age_s:
            assert current == 0.0


@settings(max_examples=200, deadline=None)
@given(requested=st.floats(min_value=0.0, max_value=1e6))
def test_watchdog_params_cap_any_limit_at_two_amps(requested: float) -> None:
    # A WatchdogConfig that skipped validation (replace() on a frozen dataclass does not
    # re-validate on every implementation): the kernel parameters still say <= 2 A.
    config = load_config(None, []).watchdog
    forced = object.__new__(type(config))
    for f in dataclasses.fields(config):  # type: ignore[arg-type]
        object.__setattr__(forced, f.name, getattr(config, f.name))
    object.__setattr__(forced, "i_max_a", requested)
    assert watchdog_params(forced).i_max_a <= I_MAX_HARD_LIMIT_A


@settings(max_examples=100, deadline=None)
@given(
    samples=st.lists(
        st.tuples(st.booleans(), ANY_FLOAT, ANY_FLOAT, ANY_FLOAT), min_size=1, max_size=150
    ),
    controller=st.sampled_from(["passive", "skyhook", "abc", "abcc"]),
)
def test_control_tick_writes_bounded_current_for_any_samples(
    samples: list[tuple[bool, float, float, float]], controller: str
) -> None:
    # The whole per-tick pipeline (estimator, controller, watchdog) with arbitrary sensor
    # values: the backstepping law fed 1e308 or inf produces anything, the tick must not.
    config = _config(controller)
    ep = estimator_params(config.estimator, config.runtime.period_s)
    est_state = new_estimator_state()
    estimator_finish_calibration(est_state)
    cp = controller_params(config)
    ctrl_state = np.zeros(controller_state_size(cp))
    controller_reset(cp, ctrl_state)
    wp = watchdog_params(config.watchdog)
    wd_state = new_watchdog_state()
    est = np.zeros(ESTIMATE_SIZE)
    rec = np.zeros(RECORD_SIZE)
    for fresh, acc_seat, acc_base, rel_disp in samples:
        current = control_tick(
            TickParams(ep, cp, wp),
            TickState(est_state, ctrl_state, wd_state),
            TickInputs(fresh, 0.0 if fresh else 0.002, acc_seat, acc_base, rel_disp, False, False),
            TickOutputs(est, rec),
        )
        assert math.isfinite(current)
        assert 0.0 <= current <= wp.i_max_a


_CONFIGS: dict[str, Config] = {}


def _config(controller: str) -> Config:
    if controller not in _CONFIGS:
        _CONFIGS[controller] = load_config(
            None, [f"controller.name={controller}", "controller.passive_current_a=1.0"]
        )
    return _CONFIGS[controller]


def test_nonfinite_command_trips_once_and_rearms_after_clean_run() -> None:
    params = watchdog_params(load_config(None, []).watchdog)
    state = new_watchdog_state()
    clean = TickInputs(True, 0.0, 0.0, 0.0, 0.0, False, False)
    assert watchdog_step(params, state, clean, math.nan) == 0.0
    assert is_latched(state)
    outputs = [watchdog_step(params, state, clean, 1.5) for _ in range(params.rearm_ticks)]
    # Clean ticks 1..19 hold 0 A; the 20th re-arms and lets the command through.
    assert outputs[:-1] == [0.0] * (params.rearm_ticks - 1)
    assert outputs[-1] == 1.5
    assert trip_counts(state)["nonfinite"] == 1
