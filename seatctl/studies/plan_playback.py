"""A current plan played open loop through the simulator's plant and sensor model.

The plan replaces the controller, nothing else: the plant kernel, the base motion, the
sensor model with the noise stream ``seatctl simulate`` draws (same seed, same samples),
and the trace layout are the closed-loop simulator's, so the metrics of a plan are
computed by the same code on the same channels as a law's and compare with them directly.
A plan reads no sensor, so the noise only reaches the measured channels the metrics use,
exactly as it does for every law.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from seatctl.config import Config
from seatctl.excitation import BaseMotion
from seatctl.kernels.control.estimator import offset_window_ticks
from seatctl.kernels.jit import kernel
from seatctl.kernels.model.plant import (
    IA,
    QD,
    PlantParams,
    Q,
    command_history_size,
    plant_params,
    plant_step,
    seat_acceleration,
)
from seatctl.kernels.model.sensors import (
    NoiseStream,
    SensorParams,
    measure,
    noise_seed,
    sensor_params,
)
from seatctl.kernels.simulation import CHANNELS, SimulationTrace

_C = {name: i for i, name in enumerate(CHANNELS)}


@kernel
def _play(
    pp: PlantParams,
    sp: SensorParams,
    command: NDArray[np.float64],
    z: NDArray[np.float64],
    zd: NDArray[np.float64],
    zdd: NDArray[np.float64],
    noise: NDArray[np.float64],
    n_rest: int,
    history: NDArray[np.float64],
    columns: NDArray[np.int64],
    out: NDArray[np.float64],
) -> None:
    # The closed-loop simulator's tick with the controller replaced by the plan.
    plant = np.zeros(3)
    meas = np.zeros(3)
    for k in range(out.shape[0]):
        acc_seat = seat_acceleration(plant, history, k, pp)
        measure(acc_seat, zdd[k], plant[Q], noise[n_rest + k], sp, meas)
        row = out[k]
        row[columns[0]] = acc_seat
        row[columns[1]] = zdd[k]
        row[columns[2]] = plant[Q]
        row[columns[3]] = plant[QD]
        row[columns[4]] = z[k]
        row[columns[5]] = zd[k]
        row[columns[6]] = meas[0]
        row[columns[7]] = meas[1]
        row[columns[8]] = meas[2]
        row[columns[9]] = command[k]
        row[columns[10]] = plant[IA]
        plant_step(plant, history, k, command[k], zdd[k], zdd[k + 1], pp)


# The plant and sensor channels of a trace; a plan has no controller or estimator ones.
_PLAYED = CHANNELS[: CHANNELS.index("i_actual") + 1]


def play_plan(
    config: Config, motion: BaseMotion, command_a: NDArray[np.float64], *, label: str = "plan"
) -> SimulationTrace:
    """Run a per-tick current plan through the simulated seat from rest.

    Parameters
    ----------
    config
        Resolved configuration (plant, sensors, estimator offset window, period).
    motion
        Base motion, ``len(command_a) + 1`` samples.
    command_a
        Commanded current per tick [A]; used as given (the caller keeps it in bounds).
    label
        Name put in the trace's ``controller`` field.

    Returns
    -------
    SimulationTrace
        The simulator's channels; the controller's own channels (record, estimate) are NaN.
    """
    period_s = config.runtime.period_s
    n = len(motion.t) - 1
    command = np.ascontiguousarray(command_a, dtype=np.float64)
    if command.shape != (n,):
        raise ValueError(f"plan has {command.shape} ticks, the motion {n}")
    pp = plant_params(config.plant, period_s)
    n_rest = offset_window_ticks(config.estimator, period_s)
    # The same stream as the simulator's: the offset window's rows come first.
    noise = NoiseStream(noise_seed(config)).draw(n_rest + n)
    out = np.full((n, len(CHANNELS)), np.nan)
    _play(
        pp,
        sensor_params(config.sensors),
        command,
        np.ascontiguousarray(motion.z),
        np.ascontiguousarray(motion.zd),
        np.ascontiguousarray(motion.zdd),
        noise,
        n_rest,
        np.zeros(command_history_size(pp)),
        np.array([_C[name] for name in _PLAYED], dtype=np.int64),
        out,
    )
    return SimulationTrace(period_s=period_s, data=out, controller=label, excitation=motion.name)
