"""``seatctl compare``: every controller, the paper's cases and the constant-current baseline."""

from __future__ import annotations

import argparse
import math
import sys
from typing import Any

from seatctl.commands.common import add_config_options, config_from_args, print_json
from seatctl.commands.outputs import prepare_output_dir


def register(sub: Any) -> None:
    """Add the ``compare`` subcommand."""
    p = sub.add_parser(
        "compare",
        help="compare the controllers against the paper and constant currents",
        description="Simulate passive, skyhook, ABC, ABC-C (ours and the paper's) under the "
        "paper's harmonic, bump and EM3 cases, the mass sweep and every EM class, beside "
        "the passive seat at constant currents; write a Markdown report with plots.",
    )
    add_config_options(p)
    p.add_argument(
        "--out",
        metavar="DIR",
        default="compare-report",
        help="folder for report.md and the PNG figures (default: compare-report)",
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help="only the paper's three cases and the mass sweep (no other EM classes)",
    )
    p.add_argument("--no-plots", action="store_true", help="write the report without figures")
    p.add_argument(
        "--no-bound",
        action="store_true",
        help="leave out the clairvoyant bound and the headroom column (about 10 s a case)",
    )
    p.set_defaults(handler=run)


def _finite_or_none(value: float | None) -> float | None:
    """JSON has no NaN: a share that cannot be measured is null."""
    return value if value is not None and math.isfinite(value) else None


def run(args: argparse.Namespace) -> int:
    """Handler of ``seatctl compare``."""
    from tqdm import tqdm

    from seatctl.studies.comparison import bound_cases, plan, run_comparison
    from seatctl.studies.comparison_report import claims, write_report

    config = config_from_args(args)
    out = prepare_output_dir("--out", args.out)
    with_bounds = not args.no_bound
    total = len(plan(config, quick=args.quick))
    total += len(bound_cases(config, quick=args.quick)) if with_bounds else 0
    # On stderr and only on a terminal: stdout carries the report path or the JSON.
    with tqdm(total=total, desc="compare", file=sys.stderr, disable=None) as bar:
        result = run_comparison(
            config, quick=args.quick, progress=bar.update, with_bounds=with_bounds
        )
    report = write_report(result, out, plots=not args.no_plots)
    rows = claims(result)
    if args.json:
        payload: dict[str, Any] = {
            "report": str(report),
            "claims": [{"claim": c, "paper": p, "here": h, "holds": ok} for c, p, h, ok in rows],
            "runs": [
                {
                    "case": r.case,
                    "controller": r.controller,
                    "mass_kg": r.mass_kg,
                    "current_a": r.current_a,
                    **r.metrics,
                    "headroom_share": _finite_or_none(
                        result.headroom_share(r.case, r.controller, r.mass_kg)
                        if r.current_a is None
                        else None
                    ),
                }
                for r in result.runs
            ],
            "bounds": [
                {
                    "case": b.case,
                    "mass_kg": b.mass_kg,
                    "best_constant_current_a": b.best_constant_current_a,
                    "best_constant_fw_rms": result.best_constant(
                        b.case, "fw_rms", b.mass_kg
                    ).metrics["fw_rms"],
                    "elapsed_s": b.elapsed_s,
                    **b.metrics,
                }
                for b in result.bounds
            ],
        }
        print_json(payload)
    else:
        for claim, paper, here, holds in rows:
            print(f"[{'yes' if holds else 'no '}] {claim}: paper {paper}; here {here}")
        print(f"wrote {report}")
    return 0
