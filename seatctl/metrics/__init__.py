"""ISO 2631-1 comfort metrics: Wk weighting, FW-RMS, VDV, MTVV, SEAT, motion statistics.

Pure functions of sampled signals (no clocks, files or logging), except
:mod:`seatctl.io.loaders`, which reads recordings for ``seatctl metrics``.
"""

from seatctl.metrics.comfort import (
    crest_factor,
    dominant_frequency_amplitude,
    fw_rms,
    mtvv,
    peak_to_peak,
    rms,
    running_rms,
    spectrum,
    vdv,
)
from seatctl.metrics.summary import METRIC_KEYS, Metrics, base_metrics, compute_metrics
from seatctl.metrics.transmissibility import Transmissibility, resonance_hz, transmissibility
from seatctl.metrics.weighting import apply_wk, wk_magnitude, wk_response, wk_sos

__all__ = [
    "METRIC_KEYS",
    "Metrics",
    "Transmissibility",
    "apply_wk",
    "base_metrics",
    "compute_metrics",
    "crest_factor",
    "dominant_frequency_amplitude",
    "fw_rms",
    "mtvv",
    "peak_to_peak",
    "resonance_hz",
    "rms",
    "running_rms",
    "spectrum",
    "transmissibility",
    "vdv",
    "wk_magnitude",
    "wk_response",
    "wk_sos",
]
