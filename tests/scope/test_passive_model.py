"""The passive model's transmissibility that the scope draws beside its live estimate."""

from __future__ import annotations

import numpy as np

from seatctl.scope.passive_model import on_grid, passive_transmissibility


def test_passive_seat_transmits_slow_motion_whole_and_amplifies_near_resonance() -> None:
    f_hz, gain = (np.asarray(x) for x in passive_transmissibility(60.0))
    # Far below the seat's resonance a spring-mass mount moves with its base: |T| -> 1.
    assert 0.9 < gain[f_hz < 0.5].mean() < 1.1
    # Lightly damped (0 A) it amplifies somewhere in the band, as any such mount does.
    assert gain.max() > 1.1


def test_model_on_the_live_grid_is_blank_outside_its_band() -> None:
    model = ((1.0, 2.0, 3.0), (1.0, 2.0, 1.0))
    assert on_grid(model, [0.5, 1.5, 2.0, 10.0]) == [None, 1.5, 2.0, None]
