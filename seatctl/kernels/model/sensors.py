"""Simulated sensors: the rig's three channels with seeded noise, bias and quantisation.

docs/design.md 4.5. Noise is drawn from one seeded stream in rows of three (seat, base,
relative displacement), so a run drawn in blocks sees exactly the values of a run drawn
at once, and the daemon's sim backend matches the offline simulator sample for sample.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from seatctl.config import Config, SensorsConfig
from seatctl.kernels.jit import kernel

#: Offset added to the excitation seed so noise and road are independent streams.
_NOISE_SEED_OFFSET = 7919


class SensorParams(NamedTuple):
    """Noise standard deviations, biases and quantisation steps (0 = off)."""

    sigma_acc_seat: float
    sigma_acc_base: float
    sigma_rel_disp: float
    bias_acc_seat: float
    bias_acc_base: float
    quant_acc: float
    quant_rel_disp: float


def sensor_params(config: SensorsConfig) -> SensorParams:
    """Kernel parameters from the config section."""
    return SensorParams(
        config.noise_acc_seat_m_s2,
        config.noise_acc_base_m_s2,
        config.noise_rel_disp_m,
        config.bias_acc_seat_m_s2,
        config.bias_acc_base_m_s2,
        config.quant_acc_m_s2,
        config.quant_rel_disp_m,
    )


def noise_seed(config: Config) -> int:
    """The sensor-noise seed: ``sensors.seed``, or derived from ``excitation.seed``."""
    if config.sensors.seed >= 0:
        return config.sensors.seed
    return config.excitation.seed + _NOISE_SEED_OFFSET


class NoiseStream:
    """Standard-normal noise rows ``(n, 3)`` from one seeded generator."""

    def __init__(self, seed: int) -> None:
        self._rng = np.random.default_rng(seed)

    def draw(self, n: int) -> NDArray[np.float64]:
        """The next ``n`` rows."""
        return self._rng.standard_normal((n, 3))


@kernel
def _quantise(value: float, step: float) -> float:
    if step > 0.0:
        return step * np.round(value / step)
    return value


@kernel
def measure(
    acc_seat: float,
    acc_base: float,
    rel_disp: float,
    noise_row: NDArray[np.float64],
    p: SensorParams,
    out: NDArray[np.float64],
) -> None:
    """What the sensors report for the true channel values.

    Parameters
    ----------
    acc_seat, acc_base, rel_disp
        True upper-plate and lower-plate accelerations [m/s^2] and relative
        displacement [m].
    noise_row
        Three standard-normal draws.
    p
        Sensor parameters.
    out
        ``[acc_seat, acc_base, rel_disp]`` as measured, written in place.
    """
    out[0] = _quantise(acc_seat + p.bias_acc_seat + p.sigma_acc_seat * noise_row[0], p.quant_acc)
    out[1] = _quantise(acc_base + p.bias_acc_base + p.sigma_acc_base * noise_row[1], p.quant_acc)
    out[2] = _quantise(rel_disp + p.sigma_rel_disp * noise_row[2], p.quant_rel_disp)
