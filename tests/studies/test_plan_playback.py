"""A plan played open loop is measured exactly as the simulator measures a law."""

from __future__ import annotations

import numpy as np
import pytest

from seatctl.config import load_config
from seatctl.excitation import make_excitation
from seatctl.kernels.simulation import simulate, trace_metrics
from seatctl.studies.plan_playback import play_plan


@pytest.mark.parametrize("current_a", [0.0, 1.25, 2.0])
def test_constant_plan_is_the_passive_seat_of_simulate(current_a: float) -> None:
    config = load_config(
        None,
        [
            "excitation.duration_s=6",
            "controller.name=passive",
            f"controller.passive_current_a={current_a}",
        ],
    )
    motion = make_excitation(config.excitation, config.runtime.period_s)
    trace = play_plan(config, motion, np.full(len(motion.t) - 1, current_a))
    reference = simulate(config, motion=motion)
    for name in ("acc_seat_meas", "acc_base_meas", "rel_disp_meas", "i_cmd", "acc_seat"):
        np.testing.assert_array_equal(trace.channel(name), reference.trace.channel(name))
    seat, base = trace_metrics(trace, config)
    assert seat == reference.metrics
    assert base == reference.base


def test_plan_of_the_wrong_length_is_refused() -> None:
    config = load_config(None, ["excitation.duration_s=3"])
    motion = make_excitation(config.excitation, config.runtime.period_s)
    with pytest.raises(ValueError, match="ticks"):
        play_plan(config, motion, np.zeros(10))
