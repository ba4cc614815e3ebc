"""Shortcut options shared by the commands that run a case (simulate, run, compare, ...).

Each shortcut is only a spelling of a config key, turned into a ``--set`` override, so
that a value given either way is validated by the same schema.
"""

from __future__ import annotations

import argparse

from seatctl.config.controllers import CONTROLLERS


def add_case_options(
    parser: argparse.ArgumentParser, *, controller: bool = True, current: bool = True
) -> None:
    """Add ``--controller --excitation --duration --mass --seed --current`` (the first and
    the last optional: a command that chooses the current itself has neither)."""
    if controller:
        parser.add_argument(
            "--controller", choices=CONTROLLERS, help="controller (config key controller.name)"
        )
    parser.add_argument(
        "--excitation",
        metavar="NAME",
        help="harmonic, sweep, bump, em1..em9 or file:PATH (excitation.name)",
    )
    parser.add_argument(
        "--duration", type=float, metavar="S", help="seconds of excitation (excitation.duration_s)"
    )
    parser.add_argument("--mass", type=float, metavar="KG", help="seated mass (plant.mass_kg)")
    parser.add_argument("--seed", type=int, help="random seed (excitation.seed)")
    if not current:
        return
    parser.add_argument(
        "--current",
        type=float,
        metavar="A",
        help="constant current of the passive seat "
        "(controller.passive_current_a; implies --controller passive)",
    )


def case_overrides(args: argparse.Namespace) -> list[str]:
    """The ``KEY=VALUE`` overrides the shortcut options stand for."""
    out: list[str] = []
    controller = getattr(args, "controller", None)
    if getattr(args, "current", None) is not None:
        out.append(f"controller.passive_current_a={args.current}")
        if controller is None:
            controller = "passive"
    if controller is not None:
        out.append(f"controller.name={controller}")
    if getattr(args, "excitation", None) is not None:
        out.append(f"excitation.name={args.excitation}")
    if getattr(args, "duration", None) is not None:
        out.append(f"excitation.duration_s={args.duration}")
    if getattr(args, "mass", None) is not None:
        out.append(f"plant.mass_kg={args.mass}")
    if getattr(args, "seed", None) is not None:
        out.append(f"excitation.seed={args.seed}")
    return out
