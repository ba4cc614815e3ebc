"""On-off skyhook: full current when the damper force opposes the seat's motion."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from seatctl.kernels.control.estimator import EST_QD, EST_XD
from seatctl.kernels.control.params import ControllerParams
from seatctl.kernels.jit import kernel


@kernel
def skyhook_step(p: ControllerParams, est: NDArray[np.float64]) -> float:
    """I = I_max when x' q' > 0, else 0 (the damper force, opposing q', then opposes x')."""
    if est[EST_XD] * est[EST_QD] > 0.0:
        return p.i_max_a
    return 0.0
