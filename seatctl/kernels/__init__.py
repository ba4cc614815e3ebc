"""What runs every tick: the plant model, the controllers, the watchdog, the tick and the
closed-loop simulation, pure numba/numpy with no clocks, sockets or files.

Importing the kernels adds their step-stability check to the config engine, so that any
configuration validated by a process that can run the kernels is refused when their
integrators would diverge at its time step.
"""

from __future__ import annotations

from seatctl.config.checks import add_config_check
from seatctl.kernels.stability import check_step_stability

add_config_check(check_step_stability)
