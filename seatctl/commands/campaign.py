"""``seatctl campaign``: many short simulations from a spec, locally or on a Dask cluster."""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path
from types import FrameType

from seatctl.commands.common import print_json
from seatctl.commands.numeric import check_option
from seatctl.commands.outputs import prepare_output_dir


def add_executor_options(parser: argparse.ArgumentParser) -> None:
    """``--executor --scheduler --workers``, shared with ``seatctl tune``."""
    parser.add_argument(
        "--executor",
        choices=("local", "dask"),
        default="local",
        help="local: this machine's cores (process pool); dask: a Dask cluster (default: local)",
    )
    parser.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="Dask scheduler address (tcp://host:8786); without it "
        "--executor dask starts a LocalCluster",
    )
    parser.add_argument(
        "--workers",
        type=int,
        metavar="N",
        help="worker processes (local, LocalCluster); with --scheduler, "
        "wait for N workers (default: the cores available)",
    )
    parser.add_argument(
        "--progress",
        action="store_true",
        help="draw the progress bar even when stderr is not a terminal",
    )


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg,unused-ignore]
    """Add the ``campaign`` subcommand."""
    p = sub.add_parser(
        "campaign",
        help="run a campaign of simulations from a spec",
        description="Expand a campaign spec (controllers x scenario axes) into runs, "
        "simulate them on this machine's cores or a Dask cluster, journal each row as it "
        "arrives (resumable), and write results.parquet, results.csv and a report.",
    )
    p.add_argument("spec", metavar="SPEC.yaml", help="campaign spec")
    add_executor_options(p)
    p.add_argument("--out", metavar="DIR", help="results directory (default: <spec name>-results)")
    p.add_argument(
        "--resume",
        action="store_true",
        help="continue the campaign in --out, skipping its finished rows",
    )
    p.add_argument(
        "--check",
        action="store_true",
        help="validate the spec and print the number of runs; run nothing",
    )
    p.add_argument("--no-report", action="store_true", help="skip report.md and figures")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(handler=run)


def _terminate_as_interrupt(signum: int, frame: FrameType | None) -> None:
    # SIGTERM (systemd, a batch scheduler, kill) takes the same path as Ctrl-C: flush
    # the journal and write the summary, so --resume loses nothing.
    raise KeyboardInterrupt


def check_workers(args: argparse.Namespace) -> None:
    """Refuse ``--workers`` below 1 (or absurdly many), for campaign and tune alike."""
    if args.workers is not None:
        check_option("--workers", args.workers, 1, 100_000)


def run(args: argparse.Namespace) -> int:
    """Handler of ``seatctl campaign``."""
    check_workers(args)
    from seatctl.studies.campaign.results import check_out_dir
    from seatctl.studies.campaign.session import run_campaign
    from seatctl.studies.campaign.spec import CampaignSpec, load_spec
    from seatctl.studies.executors import make_executor

    spec = load_spec(args.spec, "campaign")
    assert isinstance(spec, CampaignSpec)
    n_runs = len(spec.runs())
    if args.check:
        payload = {
            "name": spec.name,
            "runs": n_runs,
            "controllers": [v.label for v in spec.controllers],
            "axes": list(spec.axis_keys),
            "metrics": list(spec.metrics),
        }
        if args.json:
            print_json(payload)
        else:
            print(f"{args.spec}: valid, {n_runs} runs ({len(spec.controllers)} controller(s))")
        return 0
    out = Path(args.out) if args.out else Path(f"{spec.name}-results")
    check_out_dir(out, args.resume)
    prepare_output_dir("--out", out)  # a folder under /proc fails now, not after a run
    # SIGINT too, explicitly: a campaign started from a script in the background inherits
    # SIGINT ignored, and Python then never raises KeyboardInterrupt for it, so
    # `kill -INT` would let the campaign run on instead of stopping it resumably.
    previous = {
        sig: signal.signal(sig, _terminate_as_interrupt) for sig in (signal.SIGTERM, signal.SIGINT)
    }
    try:
        with make_executor(
            args.executor, workers=args.workers, scheduler=args.scheduler
        ) as executor:
            summary = run_campaign(
                spec,
                out,
                executor,
                resume=args.resume,
                spec_path=str(Path(args.spec).resolve()),
                report=not args.no_report,
                progress=True if args.progress else None,
            )
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    if args.json:
        print_json(summary.to_dict())
    else:
        print(
            f"{spec.name}: {summary.runs_total} runs, {summary.runs_computed} computed "
            f"({summary.runs_skipped} already done) in {summary.elapsed_s:.1f} s, "
            f"{summary.runs_per_s:.3g} runs/s on {summary.executor}"
        )
        print(
            f"wrote {out / 'results.parquet'}"
            + ("" if args.no_report else f" and {out / 'report.md'}")
        )
    if summary.runs_failed:
        print(
            f"seatctl: {summary.runs_failed} run(s) failed; see the 'error' column", file=sys.stderr
        )
        return 1
    return 0
