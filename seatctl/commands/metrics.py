"""``seatctl metrics FILE``: ISO 2631-1 comfort metrics of a recorded acceleration.

docs/design.md 7 (the metrics) and 11 (the command line and its JSON keys).
"""

from __future__ import annotations

import argparse
import math
from typing import Any

import numpy as np

from seatctl.commands.common import add_config_options, config_from_args, print_json, print_table
from seatctl.errors import InputFileError
from seatctl.io.loaders import SeatSignals, load_recording
from seatctl.metrics.summary import UNITS, NonFiniteMetricError, compute_metrics


def _positive_hz(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a sample rate in Hz, got {text!r}") from None
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f"sample rate must be a positive number, got {text!r}")
    return value


def register(sub: Any) -> None:
    """Add the ``metrics`` subcommand to the CLI's subparsers."""
    parser = sub.add_parser(
        "metrics",
        help="ISO 2631-1 metrics (FW-RMS, VDV, MTVV, SEAT, ...) of a recorded acceleration",
        description="Frequency-weight (Wk) a recorded seat acceleration and print FW-RMS, "
        "VDV, MTVV, crest factor, SEAT (with a base column), relative-displacement and "
        "current statistics over the evaluation window. CSV with a header row; the seat "
        "column defaults to acc_seat (or acc when that is the only acceleration column), "
        "the base column to acc_base; rel_disp and i_cmd/current are used when present; "
        "the rate comes from a uniform t column [s] or --fs.",
    )
    parser.add_argument(
        "file", metavar="FILE", help="recording (.csv, or .h5 from seatctl run --record)"
    )
    parser.add_argument(
        "--column", metavar="NAME", default=None, help="seat acceleration column (m/s^2)"
    )
    parser.add_argument(
        "--base-column",
        metavar="NAME",
        default=None,
        help="base acceleration column (m/s^2); default acc_base when present",
    )
    parser.add_argument(
        "--fs", metavar="HZ", type=_positive_hz, default=None, help="sample rate, if no t column"
    )
    parser.add_argument(
        "--skip",
        metavar="S",
        type=float,
        default=None,
        help="start-up time left out of the metrics (default: metrics.skip_s)",
    )
    add_config_options(parser)
    parser.set_defaults(handler=run)


def _overflow_error(rec: SeatSignals, exc: NonFiniteMetricError) -> InputFileError:
    """Name the file's column whose values are too large, and the largest of them."""
    channels = {
        "acc_seat": (rec.seat_column, rec.acc_seat),
        "acc_base": (rec.base_column, rec.acc_base),
        "rel_disp": ("rel_disp", rec.rel_disp),
        "current": (rec.current_column, rec.current),
    }
    column, values = channels.get(exc.channel, (exc.channel, None))
    largest = f", largest |value| {float(np.max(np.abs(values))):.3g}" if values is not None else ""
    return InputFileError(
        rec.path,
        f"column '{column or exc.channel}': values too large, {exc.metric} is not a finite "
        f"number (non-finite result{largest}); metrics need physical values in SI units",
    )


def run(args: argparse.Namespace) -> int:
    """Load the recording the arguments name, compute its metrics and print them."""
    extra = [] if args.skip is None else [f"metrics.skip_s={args.skip!r}"]
    config = config_from_args(args, extra)
    rec = load_recording(args.file, args.column, args.base_column, args.fs)
    skip_s = config.metrics.skip_s
    if rec.duration_s <= skip_s:
        raise InputFileError(
            rec.path,
            f"record is {rec.duration_s:g} s long, nothing is left after skipping the first "
            f"{skip_s:g} s (--skip)",
        )
    try:
        metrics = compute_metrics(
            rec.acc_seat,
            rec.fs_hz,
            acc_base=rec.acc_base,
            rel_disp=rec.rel_disp,
            current=rec.current,
            skip_s=skip_s,
            mtvv_window_s=config.metrics.mtvv_window_s,
            t0_s=rec.t0_s,
            refuse_overflow=True,
        )
    except NonFiniteMetricError as exc:
        raise _overflow_error(rec, exc) from exc
    values = metrics.to_dict()
    if args.json:
        payload: dict[str, Any] = dict(values)
        payload.update(
            file=rec.path,
            fs_hz=rec.fs_hz,
            column=rec.seat_column,
            base_column=rec.base_column,
            skip_s=skip_s,
        )
        print_json(payload)
    else:
        title = (
            f"{rec.path}: column {rec.seat_column}"
            + (f", base {rec.base_column}" if rec.base_column else "")
            + f", {rec.fs_hz:g} Hz, window {metrics.window_start_s:g}-"
            f"{metrics.window_end_s:g} s"
        )
        print_table({f"{k} [{UNITS[k]}]": v for k, v in values.items()}, title=title)
    return 0
