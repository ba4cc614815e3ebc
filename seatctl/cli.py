"""Command-line entry point: argument parsing only; each command calls a library function.

Each subcommand lives in ``seatctl/commands/<name>.py`` with ``register(subparsers)``;
this module collects them, catches the user-facing errors once and maps them to exit
codes (0 ok, 2 bad usage or config, 1 runtime failure).
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import sys
import traceback
from collections.abc import Sequence

from hal.errors import HalConfigurationError
from seatctl import __version__
from seatctl.errors import SeatctlError, UsageError

#: Subcommand modules under ``seatctl.commands``, in the order ``--help`` lists them.
COMMANDS: tuple[str, ...] = (
    "run",
    "simulate",
    "bound",
    "compare",
    "calibrate_delay",
    "metrics",
    "report",
    "excitation",
    "identify",
    "bench",
    "fake_target",
    "campaign",
    "tune",
    "scope",
)

EXIT_OK = 0
EXIT_RUNTIME = 1
EXIT_USAGE = 2


class _Parser(argparse.ArgumentParser):
    """argparse that raises instead of exiting, so every usage error ends the same way."""

    def error(self, message: str) -> None:  # type: ignore[override]
        raise UsageError(f"{self.prog}: {message}")


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The parser with every available subcommand registered, or just ``only``.

    Registering one command imports only its module: a restarted daemon must not pay
    for the identification or campaign tools' imports before its first tick.
    """
    parser = _Parser(
        prog="seatctl",
        description="Controller daemon, simulator and commissioning tool for MR-damper "
        "seat suspensions (ABC-C).",
    )
    parser.add_argument("--version", action="version", version=f"seatctl {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    names = [only] if only is not None else list(COMMANDS)
    for name in names:
        try:
            module = importlib.import_module(f"seatctl.commands.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"seatctl.commands.{name}":
                continue  # command not built yet in this checkout
            raise
        module.register(sub)
    return parser


def _normalise(argv: list[str]) -> list[str]:
    # `seatctl --backend sim` (no subcommand) is the design brief's spelling of the main job.
    if argv and argv[0].startswith("-") and argv[0] not in ("-h", "--help", "--version"):
        return ["run", *argv]
    return argv


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the process exit code."""
    args_list = _normalise(list(sys.argv[1:] if argv is None else argv))
    chosen = args_list[0].replace("-", "_") if args_list else None
    try:
        parser = build_parser(chosen if chosen in COMMANDS else None)
        args = parser.parse_args(args_list)
        if not getattr(args, "handler", None):
            parser.print_help()
            return EXIT_USAGE
        return int(args.handler(args))
    except UsageError as exc:
        print(f"seatctl: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except HalConfigurationError as exc:
        # A driver refused its settings (an address, a port, a bus name): a config error.
        print(f"seatctl: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except SeatctlError as exc:
        print(f"seatctl: failed: {exc}", file=sys.stderr)
        return EXIT_RUNTIME
    except KeyboardInterrupt:
        print("seatctl: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader went away (`seatctl ... | head`): not an error of ours.
        with contextlib.suppress(OSError):
            sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - replaces the closed pipe
        return EXIT_OK
    except Exception as exc:  # a hardware fault or a bug: the safe stop already ran
        from hal.errors import HalError

        if not isinstance(exc, HalError):
            traceback.print_exc()
        print(f"seatctl: failed: {type(exc).__name__}: {exc}", file=sys.stderr)
        return EXIT_RUNTIME


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
