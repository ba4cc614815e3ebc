"""``seatctl excitation NAME --out FILE.csv``: write a base drive signal to CSV.

docs/design.md 6 (the signals) and 11 (the command line).
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path
from typing import Any

from seatctl.commands.common import add_config_options, config_from_args, print_json, print_table
from seatctl.config import with_overrides
from seatctl.errors import InputFileError
from seatctl.excitation import (
    EXCITATION_NAMES,
    make_excitation,
    summarise,
    write_drive_csv,
)


def register(sub: Any) -> None:
    """Add the ``excitation`` subcommand to the CLI's subparsers."""
    parser = sub.add_parser(
        "excitation",
        help="write a base drive signal (t,z,zd,zdd) to CSV",
        description="Generate a base excitation at the control period and write it as CSV "
        "with columns t [s], z [m], zd [m/s], zdd [m/s^2].",
    )
    parser.add_argument("name", metavar="NAME", help=f"one of: {', '.join(EXCITATION_NAMES)}")
    parser.add_argument(
        "--duration",
        metavar="S",
        type=float,
        default=None,
        help="length in seconds (default: excitation.duration_s; file: the whole file)",
    )
    parser.add_argument("--out", metavar="FILE.csv", required=True, help="CSV file to write")
    parser.add_argument(
        "--seed", type=int, default=None, help="random seed (default: excitation.seed)"
    )
    add_config_options(parser)
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Build the excitation the arguments name, write it, print its summary."""
    out = Path(args.out)
    folder = out.parent if str(out.parent) else Path(".")
    # Checked before generating: a long random record takes memory and time to build.
    if not folder.is_dir():
        raise InputFileError(str(out), f"output folder '{folder}' does not exist")
    config = config_from_args(args)
    # Values go in unparsed (not through YAML), so a name such as 'yes' stays a string.
    overrides: dict[str, Any] = {"excitation.name": args.name}
    if args.seed is not None:
        overrides["excitation.seed"] = args.seed
    if args.duration is not None:
        overrides["excitation.duration_s"] = args.duration
    config = with_overrides(config, overrides)
    motion = make_excitation(config.excitation, config.runtime.period_s, args.duration)
    write_drive_csv(motion, out)
    summary = dataclasses.asdict(summarise(motion))
    summary["out"] = str(out)
    summary["seed"] = config.excitation.seed
    if args.json:
        print_json(summary)
    else:
        print_table({k: v for k, v in summary.items() if k != "name"}, title=motion.name)
    return 0
