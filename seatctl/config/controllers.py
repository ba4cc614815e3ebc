"""The one registry of controllers: every name a user may give ``controller.name``.

Config validation, ``seatctl compare``, ``calibrate-delay``, campaigns and the kernels'
dispatch all read this table; adding a control law is one entry here plus its kernel
(dispatched on :attr:`ControllerInfo.kind` in the control package's ``controller_step``).

This module imports nothing of seatctl's, so the config engine (the lowest layer) can
validate against it and every layer above can read it.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class ControllerInfo:
    """What the rest of seatctl needs to know about one control law.

    Attributes
    ----------
    name
        The value of ``controller.name`` (and ``--controller``).
    kind
        The number the compiled kernels dispatch on; unique, never reused.
    description
        One line for help texts and tables.
    estimates_mass
        The law carries an estimate of the seated mass (reported as
        ``mass_estimate_kg``).
    compared
        ``seatctl compare`` runs it in every case by default.
    mass_sweep
        ``seatctl compare`` also runs it over the paper's mass sweep (Table 4).
    delay_parameter
        The law has a delay-compensation window ``controller.tau_c_s`` that
        ``seatctl calibrate-delay`` can sweep.
    """

    name: str
    kind: int
    description: str
    estimates_mass: bool = False
    compared: bool = True
    mass_sweep: bool = False
    delay_parameter: bool = False


#: Every controller, in the paper's order and then ours.
REGISTRY: tuple[ControllerInfo, ...] = (
    ControllerInfo(
        "passive",
        0,
        "constant current (controller.passive_current_a)",
        mass_sweep=True,
    ),
    ControllerInfo("skyhook", 1, "on-off skyhook: I_max while the seat and q move together"),
    ControllerInfo(
        "abc",
        2,
        "adaptive backstepping, no delay compensation (paper 3.2)",
        estimates_mass=True,
        mass_sweep=True,
    ),
    ControllerInfo(
        "abcc",
        3,
        "backstepping with predictive delay compensation, mass identification, passive gate",
        estimates_mass=True,
        mass_sweep=True,
        delay_parameter=True,
    ),
    ControllerInfo(
        "abcc-paper",
        4,
        "backstepping with the paper's integral delay compensator (paper 3.2)",
        estimates_mass=True,
        delay_parameter=True,
    ),
    ControllerInfo(
        "mpc",
        5,
        "receding-horizon search over current plans with an online AR forecast of the road",
        estimates_mass=True,
    ),
)

#: ``controller.name`` values, in registry order.
CONTROLLERS: tuple[str, ...] = tuple(c.name for c in REGISTRY)
#: The controllers ``seatctl compare`` runs in every case.
COMPARED: tuple[str, ...] = tuple(c.name for c in REGISTRY if c.compared)
#: The controllers ``seatctl compare`` runs over the mass sweep.
MASS_SWEEP: tuple[str, ...] = tuple(c.name for c in REGISTRY if c.mass_sweep)
#: Controllers whose delay parameter ``calibrate-delay`` can sweep.
CALIBRATABLE: tuple[str, ...] = tuple(c.name for c in REGISTRY if c.delay_parameter)

_BY_NAME: dict[str, ControllerInfo] = {c.name: c for c in REGISTRY}


def controller_info(name: str) -> ControllerInfo:
    """The registry entry of a controller.

    Parameters
    ----------
    name
        A ``controller.name`` value.

    Returns
    -------
    ControllerInfo
        Its entry.

    Raises
    ------
    KeyError
        For a name not in the registry (config validation refuses those first).
    """
    return _BY_NAME[name]


def kind_of(name: str) -> int:
    """The kernels' dispatch number of a controller.

    Parameters
    ----------
    name
        A ``controller.name`` value.

    Returns
    -------
    int
        Its :attr:`ControllerInfo.kind`.
    """
    return _BY_NAME[name].kind


def _check(registry: tuple[ControllerInfo, ...]) -> None:
    # Two entries with one name or one kind would make a law unreachable or dispatch the
    # wrong kernel; refuse at import, where a new entry is first exercised.
    names = [c.name for c in registry]
    kinds = [c.kind for c in registry]
    if len(set(names)) != len(names) or len(set(kinds)) != len(kinds):
        raise ValueError(f"controller registry has a duplicate name or kind: {registry}")


_check(REGISTRY)
