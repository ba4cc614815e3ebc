"""``seatctl bound``: the clairvoyant optimum of a case, metrics out."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from seatctl.commands.case_payload import case_payload
from seatctl.commands.common import add_config_options, config_from_args, print_json, print_table
from seatctl.commands.options import add_case_options, case_overrides
from seatctl.errors import UsageError
from seatctl.metrics.summary import METRIC_KEYS


def register(sub: Any) -> None:
    """Add the ``bound`` subcommand."""
    p = sub.add_parser(
        "bound",
        help="the clairvoyant bound: the best current plan any law could play",
        description="Optimise the current plan of one case over the whole run, knowing "
        "the true state and the future base motion, played through the actuator's delay "
        "and lag (exact adjoint gradient, L-BFGS-B, several starts), then simulate it and "
        "print its metrics beside the best constant current's.",
    )
    add_config_options(p)
    add_case_options(p, controller=False, current=False)
    p.add_argument(
        "--out", metavar="FILE", help="write the plan per tick as CSV (columns t, i_cmd)"
    )
    p.set_defaults(handler=run)


def _out_path(text: str | None) -> Path | None:
    if text is None:
        return None
    path = Path(text)
    if path.is_dir():
        raise UsageError(f"--out {path}: is a directory, expected a file name")
    if not path.parent.is_dir():
        raise UsageError(f"--out {path}: folder {path.parent} does not exist")
    return path


def write_plan_csv(path: Path, period_s: float, command_a: np.ndarray) -> None:
    """Write a per-tick plan as CSV: ``t`` [s] from the start of the run, ``i_cmd`` [A]."""
    t = np.arange(command_a.shape[0]) * period_s
    np.savetxt(
        path,
        np.column_stack([t, command_a]),
        delimiter=",",
        header="t,i_cmd",
        comments="",
        fmt=("%.6f", "%.9g"),
    )


def run(args: argparse.Namespace) -> int:
    """Handler of ``seatctl bound``."""
    from seatctl.studies.bound import compute_bound

    config = config_from_args(args, case_overrides(args))
    out = _out_path(args.out)
    result = compute_bound(config)
    seat = result.metrics.to_dict()
    stats = result.statistics
    payload = case_payload("bound", config, result.trace, result.metrics)
    payload.update(
        {
            "best_constant_current_a": result.best_constant_current_a,
            "best_constant_fw_rms": result.best_constant.fw_rms,
            "headroom_fraction": result.headroom_fraction,
            "objective_fw_rms": result.objective_fw_rms,
            "bang_bang_fw_rms": result.bang_bang_fw_rms,
            "plan_block_s": result.block_s,
            "time_at_0a": stats.time_at_0a,
            "time_at_2a": stats.time_at_imax,
            "switches_per_s": stats.switches_per_s,
            "iterations": result.iterations,
            "evaluations": result.evaluations,
            "screen_substeps": result.screen_substeps,
            "substeps": result.substeps,
            "starts": [
                {
                    "name": s.name,
                    "start_fw_rms": s.start_fw_rms,
                    "fw_rms": s.fw_rms,
                    "iterations": s.iterations,
                }
                for s in result.starts
            ],
            "elapsed_s": result.elapsed_s,
            "best_constant": {key: result.best_constant.to_dict()[key] for key in METRIC_KEYS},
            "base": {
                key: result.base.to_dict()[key]
                for key in ("fw_rms", "vdv", "mtvv", "crest", "acc_pp", "acc_peak")
            },
            "plan": str(out) if out is not None else None,
        }
    )
    if out is not None:
        write_plan_csv(out, result.trace.period_s, result.command_a)
    if args.json:
        print_json(payload)
        return 0
    print(
        f"bound on {result.trace.excitation}, {config.plant.mass_kg:g} kg, window "
        f"{seat['window_start_s']:g}-{seat['window_end_s']:g} s, blocks of "
        f"{result.block_s * 1e3:g} ms"
    )
    print_table({k: payload[k] for k in METRIC_KEYS}, "seat (bound plan):")
    print_table(
        {
            f"best constant ({result.best_constant_current_a:g} A) fw_rms": (
                result.best_constant.fw_rms
            ),
            "headroom_fraction": result.headroom_fraction,
            "time_at_0a": stats.time_at_0a,
            "time_at_2a": stats.time_at_imax,
            "switches_per_s": stats.switches_per_s,
            "iterations": result.iterations,
            "elapsed_s": result.elapsed_s,
        },
        "plan:",
    )
    if out is not None:
        print(f"wrote {out}")
    return 0
