"""Names other tools rely on (docs/design.md 11), in a module that imports nothing heavy."""

from __future__ import annotations

#: The metric keys every JSON result carries at its top level, SI units.
METRIC_KEYS: tuple[str, ...] = (
    "fw_rms",
    "vdv",
    "mtvv",
    "crest",
    "rms_rd",
    "acc_pp",
    "rd_pp",
    "acc_peak",
    "seat",
    "i_mean",
)
