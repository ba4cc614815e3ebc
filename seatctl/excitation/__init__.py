"""Base excitations for the seat (docs/design.md 6): harmonic, sweep, bump, ISO 7096 EM1-EM9
and replay of a user CSV (``file:PATH``).

Every generator returns a :class:`BaseMotion` on the control grid ``t = k * T``; pure
functions of their arguments and seed, except :func:`replay` and :func:`write_drive_csv`,
which read and write the drive-signal CSV.
"""

from __future__ import annotations

from seatctl.config import EXCITATIONS, ExcitationConfig
from seatctl.errors import ConfigError
from seatctl.excitation.bump import bump
from seatctl.excitation.harmonic import harmonic
from seatctl.excitation.iso7096 import SPECTRAL_CLASSES, SpectralClass, iso7096, target_psd
from seatctl.excitation.replay import read_drive_csv, replay, write_drive_csv
from seatctl.excitation.signal import (
    BaseMotion,
    MotionSummary,
    from_acceleration,
    from_displacement,
    summarise,
)
from seatctl.excitation.sweep import sweep

__all__ = [
    "EXCITATION_NAMES",
    "SPECTRAL_CLASSES",
    "BaseMotion",
    "MotionSummary",
    "SpectralClass",
    "bump",
    "from_acceleration",
    "from_displacement",
    "harmonic",
    "iso7096",
    "make_excitation",
    "read_drive_csv",
    "replay",
    "summarise",
    "sweep",
    "target_psd",
    "write_drive_csv",
]

#: Every name :func:`make_excitation` accepts, as shown in error messages.
EXCITATION_NAMES: tuple[str, ...] = (*EXCITATIONS, "file:PATH")

FILE_PREFIX = "file:"


def make_excitation(
    config: ExcitationConfig, period_s: float, duration_s: float | None = None
) -> BaseMotion:
    """Build the base motion a config names (docs/design.md 6 and 11, ``excitation.*`` keys).

    Parameters
    ----------
    config
        The ``excitation`` section: ``name`` (harmonic, sweep, bump, em1..em9, file:PATH),
        ``seed``, amplitudes, frequencies, bump shape, ``taper_s``.
    period_s
        Control period T [s] (``runtime.period_s``).
    duration_s
        Length [s]; ``None`` takes ``config.duration_s``, except for ``file:PATH``, where
        ``None`` takes the whole file (``config.duration_s`` always has a value, so it
        cannot say whether the user asked for a cut). An explicit duration longer than
        the file is refused.

    Returns
    -------
    BaseMotion
        N + 1 samples, N = round(D / T).

    Raises
    ------
    ConfigError
        For an unknown name, with the allowed names.
    InputFileError
        For a ``file:`` that cannot be used.
    """
    name = config.name
    if name.startswith(FILE_PREFIX):
        path = name[len(FILE_PREFIX) :]
        if not path:
            raise ConfigError("excitation.name", "file: needs a path", "file:PATH")
        return replay(path, period_s, duration_s)
    length = config.duration_s if duration_s is None else duration_s
    if name == "harmonic":
        return harmonic(config.amplitude_m, config.frequency_hz, length, period_s)
    if name == "sweep":
        return sweep(
            config.amplitude_m, config.sweep_start_hz, config.sweep_end_hz, length, period_s
        )
    if name == "bump":
        return bump(
            config.bump_height_m, config.bump_start_s, config.bump_width_s, length, period_s
        )
    if name in SPECTRAL_CLASSES:
        return iso7096(SPECTRAL_CLASSES[name], length, period_s, config.seed, config.taper_s)
    raise ConfigError("excitation.name", f"unknown excitation '{name}'", EXCITATION_NAMES)
