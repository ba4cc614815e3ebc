"""The current limit holds at the amplifier for every configuration the driver accepts.

Random ``backend.amplifier`` sections and ``watchdog.i_max_a`` values go through the real
config loader. Whatever it accepts must map every command the driver can be handed (NaN,
inf, negative, huge) to a voltage whose current is in [0, ``i_max_a``], and 0 A to 0 A;
whatever it refuses must be what an independent statement of the rule refuses.
"""

from __future__ import annotations

import math
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drivers.opa549 import OPA549
from seatctl.config import Config, build_section
from seatctl.errors import ConfigError

ZERO_TOLERANCE_A = 1e-3
#: CAN and serial carry the voltage in 1 mV steps.
LINK_STEP_V = 1e-3

volts = st.floats(-40.0, 40.0, allow_nan=False)
stage = st.fixed_dictionaries(
    {
        "transconductance_a_v": st.floats(0.001, 3.0),
        "offset_v": st.one_of(volts, st.floats(-1.0, 1.0)),
        "v_min": st.one_of(volts, st.just(-10.0), st.just(0.0)),
        "v_max": st.one_of(volts, st.just(10.0), st.just(5.0)),
    }
)
limits = st.one_of(st.floats(0.0, 2.5), st.just(2.0))
commands = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(-3.0, 3.0),
    st.sampled_from([0.0, -0.0, 1e-300, 2.0, 2.0000001, 1e300]),
)


def _load(amp: dict[str, float], i_max_a: float) -> Config:
    raw: dict[str, Any] = {"backend": {"amplifier": amp}, "watchdog": {"i_max_a": i_max_a}}
    return build_section(Config, raw, "")


def _should_accept(amp: dict[str, float], i_max_a: float) -> bool:
    """The rule, stated without the driver: physical bounds, 0 A inside the DAC range, and
    the DAC's top reaching the limit (within 1 mA)."""
    g, off, lo, hi = (amp[k] for k in ("transconductance_a_v", "offset_v", "v_min", "v_max"))
    in_bounds = (
        0.01 <= g <= 2.0
        and all(-30.0 <= v <= 30.0 for v in (off, lo, hi))
        and 0.0 <= i_max_a <= 2.0
    )
    return in_bounds and lo < hi and lo <= off <= hi and g * (hi - off) >= i_max_a - 1e-3


@settings(max_examples=400, deadline=None)
@given(amp=stage, i_max_a=limits, cmds=st.lists(commands, min_size=1, max_size=20))
def test_every_accepted_stage_maps_every_command_into_zero_to_i_max(
    amp: dict[str, float], i_max_a: float, cmds: list[float]
) -> None:
    try:
        config = _load(amp, i_max_a)
    except ConfigError:
        assert not _should_accept(amp, i_max_a)
        return
    assert _should_accept(amp, i_max_a)
    driver = OPA549(config.backend.amplifier, config.watchdog.i_max_a)
    zero_v = driver.input_volts(0.0)
    assert abs(driver.output_current(zero_v)) <= ZERO_TOLERANCE_A
    for command in cmds:
        v = driver.input_volts(command)
        assert amp["v_min"] <= v <= amp["v_max"]  # the DAC can put it out
        current = driver.output_current(v)
        assert 0.0 <= current <= i_max_a, (command, v, current)
        # The fakes' DAC passes it unchanged; the links' 1 mV step moves it by <= 1 mA.
        assert driver.coil_current(v) == current
        stepped = driver.output_current(round(v / LINK_STEP_V) * LINK_STEP_V)
        assert -ZERO_TOLERANCE_A <= stepped <= i_max_a + ZERO_TOLERANCE_A
        if math.isfinite(command) and 0.0 <= command <= i_max_a:
            # What was asked is what flows (the DAC's top may fall 1 mA short of i_max).
            assert current == pytest.approx(command, abs=ZERO_TOLERANCE_A)
