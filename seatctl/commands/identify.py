"""``seatctl identify``: fit the damper and spring models to test-machine data.

``identify damper FILE...``, ``identify spring FILE...`` and ``identify check-inverse``;
the work is done by :mod:`seatctl.identify`, this module parses, prints and writes.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml
from tqdm import tqdm

from seatctl.commands.common import add_config_options, config_from_args, print_json, print_table
from seatctl.commands.numeric import check_option
from seatctl.commands.outputs import check_output_file, prepare_output_dir
from seatctl.config import I_MAX_HARD_LIMIT_A, DamperConfig, build_section, read_yaml, to_dict
from seatctl.errors import ConfigError, UsageError
from seatctl.identify.damper_fit import CURRENT_MODELS, DamperFit, fit_damper
from seatctl.identify.datasets import (
    PHYSICAL_LIMITS,
    VELOCITY_WINDOW_S,
    ForceTest,
    expand_paths,
    load_tests,
)
from seatctl.identify.inverse_check import check_inverse
from seatctl.identify.spring_fit import SpringFit, fit_spring
from seatctl.kernels.model.damper import damper_params


def register(sub: Any) -> None:
    """Add ``identify`` and its ``damper``, ``spring``, ``check-inverse`` subcommands."""
    parser = sub.add_parser(
        "identify",
        help="fit the damper / spring models to force tests",
        description="Identify the plant's force elements from test-machine data.",
    )
    parser.set_defaults(handler=lambda _args: _no_target(parser))
    targets = parser.add_subparsers(dest="target", metavar="TARGET", parser_class=type(parser))

    damper = targets.add_parser(
        "damper",
        help="fit the MR damper's tanh model (paper eq. 5-7)",
        description="Fit F = (k1 I + b1) tanh(alpha3 n) + (k2 I + b2) n + f0, n = v + k x, "
        "to all files at once. FILE may be a CSV (header t, x, force, optional v, "
        "current; units in brackets) or a <amp>mm<freq>Hz<current>A.txt file of the "
        "provided MR-damper test dataset, or a directory of either.",
    )
    _add_fit_options(damper)
    damper.add_argument(
        "--current",
        type=float,
        metavar="A",
        default=None,
        help="coil current of a single file that has no current column",
    )
    damper.add_argument(
        "--starts",
        type=int,
        default=6,
        metavar="N",
        help="least-squares starts (first from the data's scales, rest random; default 6)",
    )
    damper.add_argument("--seed", type=int, default=0, help="seed of the random starts")
    damper.add_argument(
        "--current-model",
        choices=CURRENT_MODELS,
        default="linear",
        help="linear in I (default, the config's model) or saturating, I_sat tanh(I/I_sat)",
    )
    damper.set_defaults(handler=run_damper)

    spring = targets.add_parser(
        "spring",
        help="fit the air spring's Kelvin-Voigt model (paper eq. 9)",
        description="Fit F = K1 x + K2 x^2 + K3 x^3 + K4 + C_r v to all files at once "
        "(CSV with header t, x, force, optional v).",
    )
    _add_fit_options(spring)
    spring.set_defaults(handler=run_spring)

    check = targets.add_parser(
        "check-inverse",
        help="round-trip a damper model through its inverse",
        description="Drive the forward damper model with a triangle current profile along "
        "a harmonic stroke, recover the current with the inverse model and the force with "
        "the forward model again; report both errors and the time in the guard band.",
    )
    add_config_options(check)
    check.add_argument(
        "--params",
        metavar="FILE.yaml",
        default=None,
        help="damper parameters (an `identify damper --out` fragment or a full config); "
        "default: plant.damper of --config",
    )
    check.add_argument(
        "--amplitude",
        type=float,
        default=0.008,
        metavar="M",
        help="stroke amplitude [m] (default 0.008)",
    )
    check.add_argument(
        "--frequency",
        type=float,
        default=2.0,
        metavar="HZ",
        help="stroke frequency [Hz] (default 2)",
    )
    check.add_argument(
        "--i-max",
        type=float,
        default=None,
        metavar="A",
        help="top of the current profile and clamp [A] (default watchdog.i_max_a)",
    )
    check.add_argument(
        "--duration",
        type=float,
        default=10.0,
        metavar="S",
        help="length of the check [s] (default 10)",
    )
    check.add_argument(
        "--velocity-noise",
        type=float,
        default=0.0,
        metavar="M_S",
        help="r.m.s. noise on the velocity the inverse sees [m/s] (default 0)",
    )
    check.set_defaults(handler=run_check_inverse)


def _no_target(parser: argparse.ArgumentParser) -> int:
    raise UsageError(f"{parser.prog}: choose damper, spring or check-inverse")


def _add_fit_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("files", nargs="+", metavar="FILE", help="test files or directories")
    add_config_options(parser)
    parser.add_argument(
        "--plot",
        metavar="DIR",
        default=None,
        help="write measured vs fitted loops (one PNG per test) here",
    )
    parser.add_argument(
        "--out",
        metavar="FILE.yaml",
        default=None,
        help="write the config fragment (plant: ...) here",
    )
    parser.add_argument(
        "--hold-out",
        metavar="PATTERN",
        action="append",
        default=[],
        dest="holdout",
        help="glob on file names kept out of the fit and scored separately; may repeat",
    )
    parser.add_argument(
        "--velocity-window",
        type=float,
        default=VELOCITY_WINDOW_S,
        metavar="S",
        help="window of the Savitzky-Golay filter deriving v from x when a file has no v "
        f"column [s] (default {VELOCITY_WINDOW_S})",
    )
    parser.add_argument(
        "--progress",
        action="store_true",
        help="draw the progress bar even when stderr is not a terminal",
    )


def _quiet(args: argparse.Namespace) -> bool | None:
    # tqdm's ``disable``: None draws only on a terminal, False also on a pipe.
    return False if args.progress else None


def _fragment(section: str, values: Mapping[str, float], header: list[str]) -> str:
    body = yaml.safe_dump({"plant": {section: dict(values)}}, sort_keys=False)
    return "".join(f"# {line}\n" for line in header) + body


def _write(path: str, text: str) -> None:
    try:
        Path(path).write_text(text, encoding="utf-8")
    except OSError as exc:
        raise UsageError(f"--out {path}: cannot write ({exc.strerror})") from exc


def _plot_and_write(
    args: argparse.Namespace,
    tests: Sequence[ForceTest],
    fit: DamperFit | SpringFit,
    title: str,
    fragment: str,
) -> list[str]:
    """Plot each test's loop against ``fit`` (``--plot``), write ``fragment`` (``--out``);
    returns the paths of the plots."""
    plots: list[str] = []
    if args.plot:
        from seatctl.identify.plots import plot_loops  # matplotlib only when asked for

        scores = {**fit.nrmse, **fit.holdout_nrmse}
        paths = plot_loops(tests, fit.predict, args.plot, title=title, scores=scores)
        plots = [str(p) for p in paths]
    if args.out:
        _write(args.out, fragment)
    return plots


#: More least-squares starts than this only burn time (each one is a full fit).
MAX_STARTS = 1000

#: Longest velocity-deriving window [s]: far beyond any useful smoothing of a force test.
MAX_VELOCITY_WINDOW_S = 10.0


def _check_outputs(args: argparse.Namespace) -> None:
    # Before the fit, which can take a while: a wrong --plot or --out fails at once.
    if args.plot:
        prepare_output_dir("--plot", args.plot)
    if args.out:
        check_output_file("--out", args.out)


def _check_velocity_window(args: argparse.Namespace) -> None:
    check_option(
        "--velocity-window",
        args.velocity_window,
        0.0,
        MAX_VELOCITY_WINDOW_S,
        lo_open=True,
        unit="s",
    )


def _nrmse_rows(scores: Mapping[str, float]) -> dict[str, str]:
    return {name: f"{100.0 * value:.2f} %" for name, value in scores.items()}


def run_damper(args: argparse.Namespace) -> int:
    """``identify damper``: fit, print, and optionally plot and write the fragment."""
    config = config_from_args(args)
    if args.current is not None and len(expand_paths(args.files)) != 1:
        raise UsageError("--current applies to a single file; give each file a current column")
    _check_outputs(args)
    if args.current is not None:
        check_option("--current", args.current, 0.0, PHYSICAL_LIMITS["current"], unit="A")
    check_option("--starts", args.starts, 1, MAX_STARTS)
    check_option("--seed", args.seed, 0, 2**63 - 1)
    _check_velocity_window(args)
    tests = load_tests(args.files, current_a=args.current, velocity_window_s=args.velocity_window)
    with tqdm(
        total=args.starts, desc="identify damper", file=sys.stderr, disable=_quiet(args)
    ) as bar:
        fit = fit_damper(
            tests,
            holdout=args.holdout,
            n_starts=args.starts,
            seed=args.seed,
            current_model=args.current_model,
            base=config.plant.damper,
            on_start_done=bar.update,
        )
    try:
        fragment = _damper_fragment(fit)
    except ConfigError as exc:
        # The fit is outside what plant.damper accepts: garbage data or a unit slip.
        raise UsageError(
            f"the fitted damper is not a usable plant.damper ({exc}); check the test files' "
            "units and columns"
        ) from exc
    plots = _plot_and_write(args, tests, fit, "damper", fragment)
    if args.json:
        print_json(_damper_payload(fit, len(tests), plots, args.out))
        return 0
    print_table({**fit.parameters(), "inverse_guard": fit.params.guard}, "damper parameters")
    if fit.i_sat_a is not None:
        print_table({"i_sat_a": fit.i_sat_a})
    print_table(_nrmse_rows(fit.nrmse), "NRMSE (fitted tests)")
    if fit.holdout_nrmse:
        print_table(_nrmse_rows(fit.holdout_nrmse), "NRMSE (held-out tests)")
    summary: dict[str, Any] = {
        "median_nrmse": fit.median_nrmse,
        "max_nrmse": fit.max_nrmse,
        "starts_agreeing": f"{fit.n_starts_agreeing}/{len(fit.start_costs)}",
        "wall_s": fit.wall_s,
    }
    if fit.holdout_nrmse:
        summary["holdout_median_nrmse"] = fit.holdout_median_nrmse
        summary["holdout_max_nrmse"] = fit.holdout_max_nrmse
    print_table(summary, "summary")
    for note in fit.notes:
        print(f"note: {note}")
    if not args.out:
        print("\nconfig fragment:\n" + fragment, end="")
    return 0


def _damper_fragment(fit: DamperFit) -> str:
    header = [
        f"seatctl identify damper: {len(fit.nrmse)} tests fitted, median NRMSE "
        f"{100 * fit.median_nrmse:.2f} %, worst {100 * fit.max_nrmse:.2f} %",
        "merge under your config (or pass with --config) to simulate / control this damper",
    ]
    if fit.i_sat_a is not None:
        header.append(
            f"WARNING: fitted with the saturating current model (I_sat = {fit.i_sat_a:.4g} A), "
            "which plant.damper cannot express; these are its linear-law terms"
        )
    values = to_dict(fit.to_config())
    return _fragment("damper", values, header)


def _damper_payload(
    fit: DamperFit, n_tests: int, plots: list[str], out: str | None
) -> dict[str, Any]:
    return {
        **fit.parameters(),
        "inverse_guard": fit.params.guard,
        "nrmse": dict(fit.nrmse),
        "holdout_nrmse": dict(fit.holdout_nrmse),
        "median_nrmse": fit.median_nrmse,
        "max_nrmse": fit.max_nrmse,
        "holdout_median_nrmse": fit.holdout_median_nrmse,
        "holdout_max_nrmse": fit.holdout_max_nrmse,
        "current_model": fit.current_model,
        "i_sat_a": fit.i_sat_a,
        "cost": fit.cost,
        "start_costs": list(fit.start_costs),
        "n_starts_agreeing": fit.n_starts_agreeing,
        "n_tests": n_tests,
        "n_samples": fit.n_samples,
        "wall_s": fit.wall_s,
        "bounds": {k: list(v) for k, v in fit.bounds.items()},
        "notes": list(fit.notes),
        "config": {"plant": {"damper": to_dict(fit.to_config())}},
        "plots": plots,
        "out": out,
    }


def run_spring(args: argparse.Namespace) -> int:
    """``identify spring``: fit, print, and optionally plot and write the fragment."""
    config_from_args(args)  # validates --config / --set like every command
    _check_outputs(args)
    _check_velocity_window(args)
    tests = load_tests(args.files, require_current=False, velocity_window_s=args.velocity_window)
    with tqdm(total=1, desc="identify spring", file=sys.stderr, disable=_quiet(args)) as bar:
        fit = fit_spring(tests, holdout=args.holdout)
        bar.update()
    fragment = _spring_fragment(fit)
    plots = _plot_and_write(args, tests, fit, "spring", fragment)
    if args.json:
        print_json(
            {
                **fit.parameters(),
                "nrmse": dict(fit.nrmse),
                "holdout_nrmse": dict(fit.holdout_nrmse),
                "median_nrmse": fit.median_nrmse,
                "max_nrmse": fit.max_nrmse,
                "holdout_median_nrmse": fit.holdout_median_nrmse,
                "n_tests": len(tests),
                "n_samples": fit.n_samples,
                "config": {"plant": {"spring": fit.parameters()}},
                "plots": plots,
                "out": args.out,
                "notes": list(fit.notes),
            }
        )
        return 0
    print_table(fit.parameters(), "spring parameters")
    print_table(_nrmse_rows(fit.nrmse), "NRMSE (fitted tests)")
    if fit.holdout_nrmse:
        print_table(_nrmse_rows(fit.holdout_nrmse), "NRMSE (held-out tests)")
    print_table({"median_nrmse": fit.median_nrmse, "max_nrmse": fit.max_nrmse}, "summary")
    for note in fit.notes:
        print(f"note: {note}")
    if not args.out:
        print("\nconfig fragment:\n" + fragment, end="")
    return 0


def _spring_fragment(fit: SpringFit) -> str:
    header = [
        f"seatctl identify spring: {len(fit.nrmse)} tests fitted, median NRMSE "
        f"{100 * fit.median_nrmse:.2f} %, worst {100 * fit.max_nrmse:.2f} %",
    ]
    return _fragment("spring", fit.parameters(), header)


def _damper_from_params(path: str, base: DamperConfig) -> DamperConfig:
    raw = read_yaml(Path(path), "--params")
    plant = raw.get("plant")
    section = plant.get("damper") if isinstance(plant, dict) else None
    if not isinstance(section, dict):
        raise UsageError(f"--params {path}: no 'plant: damper:' mapping in the file")
    # Keys the file leaves out keep the --config values, as a merge would.
    return build_section(DamperConfig, {**to_dict(base), **section}, "plant.damper")


def run_check_inverse(args: argparse.Namespace) -> int:
    """``identify check-inverse``: forward -> inverse -> forward round trip."""
    config = config_from_args(args)
    damper = config.plant.damper
    if args.params:
        damper = _damper_from_params(args.params, damper)
    i_max = config.watchdog.i_max_a if args.i_max is None else args.i_max
    # The check runs at 1 kHz: a stroke above 500 Hz is aliased, and an hour of it is
    # 3.6 M inverse evaluations; nothing is learnt beyond these.
    check_option("--i-max", i_max, 0.0, I_MAX_HARD_LIMIT_A, lo_open=True, unit="A")
    check_option("--amplitude", args.amplitude, 0.0, 1.0, lo_open=True, unit="m")
    check_option("--frequency", args.frequency, 0.0, 500.0, lo_open=True, unit="Hz")
    check_option("--duration", args.duration, 0.0, 3600.0, lo_open=True, unit="s")
    check_option("--velocity-noise", args.velocity_noise, 0.0, 10.0, unit="m/s")
    result = check_inverse(
        damper_params(damper),
        i_max_a=i_max,
        amplitude_m=args.amplitude,
        frequency_hz=args.frequency,
        duration_s=args.duration,
        velocity_noise_m_s=args.velocity_noise,
    )
    payload = {
        "current_rms_error_a": result.current_rms_error_a,
        "current_max_error_a": result.current_max_error_a,
        "current_rms_error_outside_guard_a": result.current_rms_error_outside_guard_a,
        "current_max_error_outside_guard_a": result.current_max_error_outside_guard_a,
        "force_rms_error_n": result.force_rms_error_n,
        "force_max_error_n": result.force_max_error_n,
        "force_pp_n": result.force_pp_n,
        "guard_fraction": result.guard_fraction,
        "n_samples": result.n_samples,
        "amplitude_m": result.amplitude_m,
        "frequency_hz": result.frequency_hz,
        "i_max_a": result.i_max_a,
        "duration_s": result.duration_s,
        "velocity_noise_m_s": result.velocity_noise_m_s,
        "inverse_guard": damper.inverse_guard,
    }
    if args.json:
        print_json(payload)
    else:
        print_table(payload, "inverse round trip")
    return 0
