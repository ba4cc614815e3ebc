"""``seatctl tune``: search controller gains on training scenarios, judge them on held-out ones."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from seatctl.commands.campaign import add_executor_options, check_workers
from seatctl.commands.common import print_json
from seatctl.commands.numeric import check_option
from seatctl.commands.outputs import prepare_output_dir


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg,unused-ignore]
    """Add the ``tune`` subcommand."""
    p = sub.add_parser(
        "tune",
        help="tune controller gains with differential evolution",
        description="Minimise a weighted objective of the spec's metrics over its training "
        "scenarios with scipy's differential_evolution (each generation evaluated on the "
        "executor), then run the tuned gains, the defaults and constant currents on the "
        "held-out scenarios and write a config with the tuned gains.",
    )
    p.add_argument("spec", metavar="SPEC.yaml", help="tune spec")
    add_executor_options(p)
    p.add_argument("--out", metavar="DIR", help="output directory (default: <spec name>-tune)")
    p.add_argument(
        "--popsize",
        type=int,
        metavar="N",
        help="population size multiplier (overrides search.popsize)",
    )
    p.add_argument(
        "--maxiter", type=int, metavar="N", help="generations (overrides search.maxiter)"
    )
    p.add_argument("--check", action="store_true", help="validate the spec; run nothing")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Handler of ``seatctl tune``."""
    from seatctl.errors import UsageError
    from seatctl.studies.campaign.results import jsonable
    from seatctl.studies.campaign.spec import TuneSpec, load_spec
    from seatctl.studies.campaign.tune import run_tune, write_tune_report, write_tuned_config
    from seatctl.studies.executors import make_executor

    check_workers(args)
    spec = load_spec(args.spec, "tune")
    assert isinstance(spec, TuneSpec)
    for name in ("popsize", "maxiter"):
        value = getattr(args, name)
        if value is not None and value < (1 if name == "popsize" else 0):
            raise UsageError(f"--{name} {value}: must be >= {1 if name == 'popsize' else 0}")
    # A population of a billion is a billion simulations per generation (and the
    # memory to plan them): refused rather than started.
    if args.popsize is not None:
        check_option("--popsize", args.popsize, 1, 1000)
    if args.maxiter is not None:
        check_option("--maxiter", args.maxiter, 0, 100_000)
    if args.check:
        print(
            f"{args.spec}: valid, {len(spec.gains)} gains, "
            f"{len(spec.train.scenarios())} training and "
            f"{len(spec.heldout.scenarios())} held-out scenarios"
        )
        return 0
    out = prepare_output_dir("--out", args.out or f"{spec.name}-tune")
    with make_executor(args.executor, workers=args.workers, scheduler=args.scheduler) as executor:
        result = run_tune(
            spec,
            executor,
            popsize=args.popsize,
            maxiter=args.maxiter,
            progress=True if args.progress else None,
        )
        executor_text = executor.description
    o = result.heldout["overall"]
    key = result.heldout["metric"]
    config_path = write_tuned_config(
        spec,
        result.tuned,
        out / "tuned.yaml",
        note=f"held-out mean {key}: tuned {o['tuned'][key]:.4g}, default {o['default'][key]:.4g}",
    )
    report = write_tune_report(spec, result, out / "tune-report.md", executor_text)
    payload = {
        **result.to_dict(),
        "config": str(config_path),
        "report": str(report),
        "executor": executor_text,
    }
    (out / "tune.json").write_text(json.dumps(jsonable(payload), indent=2) + "\n")
    _write_rows(result.rows, out / "heldout.csv")
    if args.json:
        print_json(payload)
    else:
        print(
            f"{spec.name}: {result.evaluations} evaluations, training objective "
            f"{result.train_default:.4g} -> {result.train_tuned:.4g}"
        )
        print("tuned gains: " + ", ".join(f"{k}={v:.4g}" for k, v in result.tuned.items()))
        print(
            f"held-out mean {key}: tuned {o['tuned'][key]:.4g}, default "
            f"{o['default'][key]:.4g}, best constant current {o['best_current_a']:g} A "
            f"{o['best_current'][key]:.4g}"
        )
        print(f"wrote {config_path}, {report}")
    return 0


def _write_rows(rows: list[dict[str, object]], path: Path) -> None:
    import pyarrow as pa
    import pyarrow.csv as pacsv

    if rows:
        pacsv.write_csv(pa.Table.from_pylist(rows), path)
