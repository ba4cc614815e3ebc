"""The head of every one-case JSON result: the seat's metrics and what case it was."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from seatctl.metrics.summary import METRIC_KEYS, Metrics

if TYPE_CHECKING:
    # The commands import the simulation (and numba) only when they run.
    from seatctl.config import Config
    from seatctl.kernels.simulation import SimulationTrace


def case_payload(
    controller: str, config: Config, trace: SimulationTrace, metrics: Metrics
) -> dict[str, Any]:
    """The seat metrics of one case with its controller, excitation, mass and window.

    Parameters
    ----------
    controller
        The name shown for the law that ran (``"bound"`` for the clairvoyant plan).
    config
        The case's configuration.
    trace
        The simulated run.
    metrics
        The seat's metrics over the evaluation window.

    Returns
    -------
    dict
        ``METRIC_KEYS`` and the case fields shared by ``simulate`` and ``bound``; the
        command adds its own.
    """
    seat = metrics.to_dict()
    payload: dict[str, Any] = {key: seat[key] for key in METRIC_KEYS}
    payload.update(
        {
            "controller": controller,
            "excitation": trace.excitation,
            "mass_kg": config.plant.mass_kg,
            "duration_s": trace.data.shape[0] * trace.period_s,
            "window_start_s": seat["window_start_s"],
            "window_end_s": seat["window_end_s"],
            "dominant_hz": seat["dominant_hz"],
            "dominant_amp": seat["dominant_amp"],
        }
    )
    return payload
