"""``seatctl simulate``: one closed-loop case on the virtual clock, metrics out."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from seatctl.commands.case_payload import case_payload
from seatctl.commands.common import add_config_options, config_from_args, print_json, print_table
from seatctl.commands.options import add_case_options, case_overrides
from seatctl.commands.outputs import prepare_output_dir
from seatctl.metrics.summary import METRIC_KEYS


def register(sub: Any) -> None:
    """Add the ``simulate`` subcommand."""
    p = sub.add_parser(
        "simulate",
        help="simulate one case on the virtual clock",
        description="Run one controller on the simulated seat as fast as the "
        "machine allows and print the ISO 2631-1 metrics.",
    )
    add_config_options(p)
    add_case_options(p)
    p.add_argument(
        "--ideal-sensors",
        action="store_true",
        help="give the controller the true state (analysis only)",
    )
    p.add_argument("--plot", metavar="DIR", help="write PNG figures into DIR")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Handler of ``seatctl simulate``."""
    from seatctl.kernels.simulation import simulate

    config = config_from_args(args, case_overrides(args))
    plot_dir = prepare_output_dir("--plot", args.plot) if args.plot else None
    result = simulate(config, ideal_sensors=args.ideal_sensors)
    seat = result.metrics.to_dict()
    payload = case_payload(config.controller.name, config, result.trace, result.metrics)
    payload.update(
        {
            "mass_estimate_kg": result.trace.mass_estimate_kg,
            "ideal_sensors": bool(args.ideal_sensors),
            "watchdog_trips": result.trace.watchdog_trips,
            "base": {
                key: result.base.to_dict()[key]
                for key in ("fw_rms", "vdv", "mtvv", "crest", "acc_pp", "acc_peak")
            },
        }
    )
    if plot_dir is not None:
        payload["plots"] = [str(p) for p in write_plots(result, plot_dir)]
    if args.json:
        print_json(payload)
    else:
        print(
            f"{config.controller.name} on {result.trace.excitation}, "
            f"{config.plant.mass_kg:g} kg, window {seat['window_start_s']:g}-"
            f"{seat['window_end_s']:g} s"
        )
        print_table({k: payload[k] for k in METRIC_KEYS}, "seat:")
        print_table(payload["base"], "base (excitation):")
        if payload["mass_estimate_kg"] is not None:
            print(f"mass estimate: {payload['mass_estimate_kg']:.1f} kg")
        for path in payload.get("plots", []):
            print(f"wrote {path}")
    return 0


def write_plots(result: object, plot_dir: Path) -> list[Path]:
    """Time histories and spectrum of one simulated run."""
    from seatctl.kernels.simulation import SimulationResult
    from seatctl.studies import plots

    assert isinstance(result, SimulationResult)
    plot_dir.mkdir(parents=True, exist_ok=True)
    tr = result.trace
    fs = 1.0 / tr.period_s
    channels = {
        "acc_seat": tr.channel("acc_seat"),
        "acc_base": tr.channel("acc_base"),
        "rel_disp": tr.channel("rel_disp"),
        "i_cmd": tr.channel("i_cmd"),
    }
    label = f"{tr.controller}"
    stem = f"{tr.controller}-{tr.excitation}".replace(":", "_").replace("/", "_")
    return [
        plots.time_histories(
            plot_dir / f"{stem}-time.png",
            tr.t,
            {label: channels},
            f"{tr.controller} on {tr.excitation}",
        ),
        plots.acceleration_spectra(
            plot_dir / f"{stem}-spectrum.png",
            fs,
            {"base": channels["acc_base"], label: channels["acc_seat"]},
            f"seat acceleration spectrum, {tr.excitation}",
        ),
    ]
