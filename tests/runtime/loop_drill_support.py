"""Shared pieces of the daemon-loop drills: the passive case and the writes it made.

Imported by name (pytest puts this folder on sys.path; the tests are not a package). The
passive law at a constant 1 A makes "armed" and "latched" visible as 1 A and 0 A.
"""

from __future__ import annotations

from drivers.sim import SimBackend
from seatctl.config import Config, load_config

PASSIVE_A = 1.0
FAULT_AT = 300  # tick (1-based, as tick_hook counts) after which the fault happens


def passive_config(*extra: str) -> Config:
    """The packaged defaults with the passive law at :data:`PASSIVE_A`, harmonic
    excitation and the virtual clock, plus ``extra`` overrides."""
    return load_config(
        None,
        [
            "controller.name=passive",
            f"controller.passive_current_a={PASSIVE_A}",
            "excitation.name=harmonic",
            "runtime.clock=virtual",
            *extra,
        ],
    )


class LoopWrites:
    """The currents the daemon wrote to the sim amplifier, activation's 0 A writes apart.

    Parameters
    ----------
    backend
        The sim backend whose amplifier port is wrapped (before the run).
    """

    def __init__(self, backend: SimBackend) -> None:
        self.values: list[float] = []
        self.loop_from = 0
        port = backend.current
        write, enable = port.write, port.enable

        def record(current_a: float) -> None:
            self.values.append(current_a)
            write(current_a)

        def enabled() -> None:
            enable()
            # The loop's writes follow the enable; the ones before are activation's 0 A.
            self.loop_from = len(self.values)

        port.write = record  # type: ignore[method-assign]
        port.enable = enabled  # type: ignore[method-assign]

    @property
    def loop(self) -> list[float]:
        """Writes of the loop, index k = tick k + 1 as ``tick_hook`` numbers ticks."""
        return self.values[self.loop_from :]
