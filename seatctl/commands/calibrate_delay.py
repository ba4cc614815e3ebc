"""``seatctl calibrate-delay``: measure the actuator's delay, sweep ABC-C's tau_c (paper 4.2).

First an identification trial: under the excitation the daemon plays a random 0 A /
I_max current pattern with its watchdog active, and the transport delay and coil lag are
fitted to the seat's acceleration (``delay_s`` in the JSON: transport + lag). Then the
paper's sweep of tau_c (Fig. 18), with repeats of the best for the score's noise. A
score flat within noise (or the ``--flat-tol`` resolution) over a wide range of tau_c is
reported as flat, and tau_c is then set from the measured delay; otherwise the sweep's
optimum is the choice.

Prints the delay, the table of runs (passive and ABC references, then ABC-C per tau_c,
then the repeats), the tau_c to use and why, and optionally writes it into a copy of the
config, a JSON object and a plot of acceleration and relative displacement against tau_c
(the shape of the paper's Fig. 18). On the simulator the sweep runs in parallel; on a rig
everything runs in real time through the daemon, one trial after another with the
amplifier off in between, and Ctrl-C ends the calibration safely with the finished runs
kept.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

from seatctl.commands.common import add_config_options, config_from_args, print_json
from seatctl.errors import UsageError

#: Exit code after a stop request (128 + SIGINT), as a shell reports an interrupted job.
EXIT_INTERRUPTED = 130


def register(sub: Any) -> None:
    """Add the ``calibrate-delay`` subcommand."""
    from seatctl.config.controllers import CALIBRATABLE
    from seatctl.studies.calibrate_delay import ACC_METRICS, DISP_METRICS

    p = sub.add_parser(
        "calibrate-delay",
        help="measure the actuator's delay and pick ABC-C's tau_c (paper 4.2)",
        description="Measure the actuator's delay (transport + coil lag) by playing a "
        "random 0 A / I_max current pattern under a 2 Hz harmonic excitation and fitting "
        "the seat's acceleration; then run ABC-C with a range of compensator windows tau_c, "
        "score each run by its seat acceleration and relative displacement relative to the "
        "passive seat, refine around the best and repeat it for the score's noise (paper "
        "4.2, Fig. 18). A score flat within noise is reported as flat and tau_c is set from "
        "the measured delay; otherwise the lowest score's tau_c is the choice. On the "
        "simulator the sweep runs in parallel; on a rig backend every trial runs in real "
        "time through the daemon with the watchdog active, 0 A and the amplifier disabled "
        "between trials.",
    )
    add_config_options(p)
    p.add_argument(
        "--backend",
        metavar="NAME",
        help="HAL backend: sim, udp, can, serial or a plugin (backend.name)",
    )
    p.add_argument(
        "--controller",
        choices=CALIBRATABLE,
        default="abcc",
        help="compensated controller to calibrate (default abcc)",
    )
    p.add_argument(
        "--excitation",
        metavar="NAME",
        default="harmonic",
        help="excitation of each run (default harmonic: the paper's 2 Hz test; "
        "amplitude and frequency from excitation.amplitude_m/frequency_hz)",
    )
    p.add_argument(
        "--tau-min", type=float, default=0.0, metavar="S", help="smallest tau_c [s] (default 0)"
    )
    p.add_argument(
        "--tau-max", type=float, default=0.15, metavar="S", help="largest tau_c [s] (default 0.15)"
    )
    p.add_argument(
        "--tau-step",
        type=float,
        default=0.01,
        metavar="S",
        help="coarse grid step [s] (default 0.01)",
    )
    p.add_argument(
        "--refine-step",
        type=float,
        default=0.002,
        metavar="S",
        help="finer grid step within one coarse step of the best [s] "
        "(default 0.002; 0 = no refinement)",
    )
    p.add_argument(
        "--settle",
        type=float,
        default=8.0,
        metavar="S",
        help="settling time of each run, left out of the metrics [s] (default 8)",
    )
    p.add_argument(
        "--measure",
        type=float,
        default=30.0,
        metavar="S",
        help="measurement window of each run [s] (default 30)",
    )
    p.add_argument(
        "--weights",
        default="1,0",
        metavar="A,D",
        help="weights of acceleration and displacement in the score "
        "(default 1,0: acceleration only; 1,1 is the paper's equal weighting)",
    )
    p.add_argument(
        "--acc-metric",
        choices=ACC_METRICS,
        default="fw_rms",
        help="acceleration term of the score (default fw_rms)",
    )
    p.add_argument(
        "--disp-metric",
        choices=DISP_METRICS,
        default="rms_rd",
        help="relative-displacement term of the score (default rms_rd)",
    )
    p.add_argument(
        "--no-abc", action="store_true", help="skip the ABC (uncompensated) reference run"
    )
    p.add_argument(
        "--probe",
        type=float,
        default=10.0,
        metavar="S",
        help="length of the delay-identification trial's current pattern [s] "
        "(default 10, after 2 s at 0 A; 0 = do not measure the delay)",
    )
    p.add_argument(
        "--repeats",
        type=int,
        default=3,
        metavar="N",
        help="further runs at the best tau_c with other noise seeds, for the score's "
        "noise (default 3)",
    )
    p.add_argument(
        "--flat-tol",
        type=float,
        default=0.002,
        metavar="X",
        help="score differences below this are not told apart, whatever the noise "
        "(default 0.002: 0.2 %% of the passive seat's score)",
    )
    p.add_argument(
        "--flat-width",
        type=float,
        default=0.04,
        metavar="S",
        help="a range of tau_c at least this wide within the noise band of the best "
        "counts as a flat score [s] (default 0.04)",
    )
    p.add_argument(
        "--pause",
        type=float,
        default=2.0,
        metavar="S",
        help="pause between runs on a rig, amplifier off [s] (default 2)",
    )
    p.add_argument(
        "--sequential",
        action="store_true",
        help="run through the daemon one run at a time even on the simulator (as on a rig)",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        metavar="N",
        help="simulator worker processes (default: one per CPU)",
    )
    p.add_argument(
        "--write-config",
        metavar="FILE",
        help="write the config with the tau_c to use into FILE (comments kept)",
    )
    p.add_argument("--plot", metavar="DIR", help="write the tau_c plot (PNG) into DIR")
    p.add_argument(
        "--log-level",
        default="warning",
        choices=("debug", "info", "warning", "error"),
        help="daemon log level (default warning)",
    )
    p.set_defaults(handler=run)


def parse_weights(text: str) -> tuple[float, float]:
    """``A,D`` -> (acceleration weight, displacement weight)."""
    parts = text.split(",")
    try:
        if len(parts) != 2:
            raise ValueError
        a, d = float(parts[0]), float(parts[1])
    except ValueError:
        raise UsageError(f"--weights {text!r}: expected two numbers A,D such as 1,1") from None
    return a, d


def run(args: argparse.Namespace) -> int:
    """Handler of ``seatctl calibrate-delay``."""
    from tqdm import tqdm

    from hal import available_backends
    from seatctl.commands.numeric import check_option
    from seatctl.commands.outputs import check_output_file, prepare_output_dir
    from seatctl.errors import ConfigError
    from seatctl.studies.calibrate_delay import (
        DaemonRunner,
        Score,
        SimulatorRunner,
        Trial,
        calibrate_delay,
        compensated_delay_s,
        tau_grid,
    )

    extra = [] if args.backend is None else [f"backend.name={args.backend}"]
    config = config_from_args(args, extra)
    if config.backend.name not in available_backends():
        raise ConfigError(
            "backend.name", f"unknown backend '{config.backend.name}'", available_backends()
        )
    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers must be at least 1, got {args.workers}")
    plot_dir = prepare_output_dir("--plot", args.plot) if args.plot else None
    target = check_output_file("--write-config", args.write_config) if args.write_config else None
    check_option("--refine-step", args.refine_step, 0.0, 0.5, unit="s")
    check_option("--pause", args.pause, 0.0, 3600.0, unit="s")
    acc_w, disp_w = parse_weights(args.weights)
    score = Score(acc_w, disp_w, args.acc_metric, args.disp_metric)
    period_s = config.runtime.period_s
    if args.tau_max > 0.5:
        raise ConfigError(
            "controller.tau_c_s", f"--tau-max {args.tau_max} is out of range", "0 to 0.5"
        )
    grid = tau_grid(args.tau_min, args.tau_max, args.tau_step, period_s)

    on_rig = args.sequential or config.backend.name != "sim"
    from seatctl.runtime.log import configure_logging

    # The identification trial runs through the daemon on the simulator too.
    configure_logging(args.log_level)
    runner: SimulatorRunner | DaemonRunner = (
        DaemonRunner(args.pause) if on_rig else SimulatorRunner(args.workers)
    )
    refs = 1 + (0 if args.no_abc else 1)
    expected_fine = 0
    if args.refine_step > 0 and len(grid) > 1:
        expected_fine = max(0, 2 * round(args.tau_step / max(args.refine_step, period_s)) - 2)
    if args.repeats < 0:
        raise UsageError(f"--repeats must be >= 0, got {args.repeats}")
    probes = 1 if args.probe > 0 else 0
    bar = tqdm(
        total=probes + refs + len(grid) + expected_fine + args.repeats,
        desc="calibrate-delay",
        file=sys.stderr,
        disable=None,  # only on a terminal: stdout carries the table or the JSON
    )

    def on_trial(trial: Trial) -> None:
        bar.update()

    def on_probe(outcome: object) -> None:
        bar.update()

    with runner, bar:
        result = calibrate_delay(
            config,
            grid,
            runner=runner,
            controller=args.controller,
            settle_s=args.settle,
            measure_s=args.measure,
            excitation=args.excitation,
            score=score,
            refine_step_s=args.refine_step,
            include_abc=not args.no_abc,
            on_trial=on_trial,
            probe_s=args.probe,
            repeats=args.repeats,
            resolution=args.flat_tol,
            flat_width_s=args.flat_width,
            on_probe=on_probe,
        )

    payload = result.to_dict()
    payload["excitation"] = {
        "name": args.excitation,
        "amplitude_m": config.excitation.amplitude_m,
        "frequency_hz": config.excitation.frequency_hz,
    }
    on_sim = config.backend.name == "sim"
    # What the simulated plant really has, beside what was measured (None on a rig).
    payload["plant_delay_s"] = config.plant.delay_s if on_sim else None
    payload["plant_lag_s"] = config.plant.current_lag_s if on_sim else None
    payload["loop_delay_s"] = (
        compensated_delay_s(result.sweep_tau_s, config.excitation.frequency_hz)
        if result.sweep_tau_s is not None
        and result.controller == "abcc"
        and config.controller.release_rate_a_s == 0.0
        else None
    )
    written: str | None = None
    note: str | None = None
    if target is not None:
        if result.complete and result.tau_s is not None:
            written = str(write_config(args.config, target, result.tau_s))
        elif not result.complete:
            note = "calibration incomplete: config not written"
        else:
            note = "no tau_c to write (flat score and no measured delay): config not written"
    payload["config_written"] = written
    plots: list[str] = []
    if plot_dir is not None and result.trials:
        plots.append(str(write_plot(result, plot_dir)))
    payload["plots"] = plots

    if args.json:
        print_json(payload)
    else:
        print_report(payload)
    if note:
        print(f"seatctl calibrate-delay: {note}", file=sys.stderr)
    return 0 if result.complete else EXIT_INTERRUPTED


def write_config(source: str | None, target: Path, tau_s: float) -> Path:
    """Copy the config (``--config`` or the packaged default) into ``target`` with tau_c set.

    Comments, key order and every other value are kept (:mod:`seatctl.config.yaml_edit`); the file
    is written atomically and read back through the config schema before it replaces
    anything.
    """
    from seatctl.config import default_config_path, load_config
    from seatctl.config.yaml_edit import edit_yaml_file
    from seatctl.studies.calibrate_delay import format_tau

    src = Path(source) if source is not None else default_config_path()
    try:
        return edit_yaml_file(
            src,
            {"controller.tau_c_s": float(format_tau(tau_s))},
            target=target,
            added_comment="measured by seatctl calibrate-delay",
            check=load_config,
        )
    except UsageError as exc:
        raise UsageError(f"--write-config {target}: {exc}") from None


def _fmt(value: Any, scale: float = 1.0, digits: int = 4) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    if isinstance(value, float) and math.isinf(value):
        return "inf"
    return f"{value * scale:.{digits}g}"


def _print_delay(payload: dict[str, Any]) -> None:
    fit = payload.get("delay")
    probe = payload.get("probe")
    if fit is None:
        if payload.get("delay_error"):
            print(f"actuator delay: not measured ({payload['delay_error']})")
        return
    halves = "/".join(f"{d * 1e3:.1f}" for d in fit["half_delays_s"])
    print(
        f"actuator delay = {fit['delay_s'] * 1e3:.1f} ms: transport "
        f"{fit['transport_delay_s'] * 1e3:.0f} ms + lag {fit['lag_s'] * 1e3:.1f} ms "
        f"(halves of the record {halves} ms; current explains {100 * fit['r2']:.0f} % "
        f"of the acceleration; {fit['samples']} samples)"
    )
    if payload.get("plant_delay_s") is not None:
        print(
            f"  simulated plant: {payload['plant_delay_s'] * 1e3:g} ms + "
            f"{payload['plant_lag_s'] * 1e3:g} ms"
        )
    if probe is not None and (
        probe["final_current_a"] != 0.0 or probe["amplifier_enabled_at_exit"]
    ):
        print("  WARNING: the identification trial did not end at 0 A with the amplifier off")


def _print_choice(payload: dict[str, Any]) -> None:
    best = payload["best"]
    flat = payload.get("flat")
    if best is not None:
        text = f"sweep: lowest score at tau_c = {best['tau_s'] * 1e3:.1f} ms ({best['score']:.4f}"
        if payload["abc"] is not None:
            text += f"; ABC {payload['abc']['score']:.4f}"
        noise = payload.get("score_noise")
        if noise is not None and math.isfinite(noise):
            text += f"; noise +-{noise:.4f} over {1 + len(payload['repeats'])} runs"
        print(text + ")")
    if flat:
        lo, hi = payload["flat_range_s"]
        print(
            f"  score flat within {payload['score_spread'] * 100:.2f} % from {lo * 1e3:.0f} "
            f"to {hi * 1e3:.0f} ms (band {payload['score_band']:.4f}): the sweep does not "
            "place tau_c"
        )
    elif flat is False and payload.get("loop_delay_s") is not None:
        f_hz = payload["excitation"]["frequency_hz"]
        print(
            f"  = a loop delay of {payload['loop_delay_s'] * 1e3:.1f} ms at {f_hz:g} Hz "
            "(abcc's prediction v + tau_c a advances that motion by atan(w tau_c))"
        )
    if payload["tau_s"] is None:
        if best is None:
            print("no tau_c chosen (no complete ABC-C run)")
        else:
            print("no tau_c chosen (flat score and no measured delay; run with --probe)")
        return
    if payload["tau_source"] == "delay":
        print(
            f"tau_c = {payload['tau_s'] * 1e3:.1f} ms, from the measured delay "
            f"({payload['delay_s'] * 1e3:.1f} ms; what {payload['controller']} needs "
            "with these settings)"
        )
        return
    print(f"tau_c = {payload['tau_s'] * 1e3:.1f} ms, the sweep's optimum")
    if payload["at_edge"] and payload["tau_s"] == 0.0:
        print(
            "note: tau_c = 0 scores best: on this loop the compensator does not improve "
            "on ABC at any tau_c tried"
        )
    elif payload["at_edge"]:
        print(
            "note: the best tau_c is at an end of the range; the optimum may lie beyond "
            "(widen --tau-min/--tau-max)"
        )


def print_report(payload: dict[str, Any]) -> None:
    """The delay, the table and the choice, for a terminal."""
    exc = payload["excitation"]
    sd = payload["score_definition"]
    print(
        f"calibrate-delay: {payload['controller']} on {payload['backend']}, "
        f"{exc['name']} {exc['amplitude_m'] * 1e3:g} mm {exc['frequency_hz']:g} Hz, "
        f"settle {payload['settle_s']:g} s + measure {payload['measure_s']:g} s per run"
    )
    _print_delay(payload)
    print(
        f"score = ({sd['weights'][0]:g} {sd['acc_metric']}/passive + {sd['weights'][1]:g} "
        f"{sd['disp_metric']}/passive) / {sd['weights'][0] + sd['weights'][1]:g}  "
        "(passive = 1, lower is better)"
    )
    header = (
        f"  {'run':<8} {'tau_ms':>7} {'score':>7} {'fw_rms':>8} {'acc_peak':>8} "
        f"{'acc_pp':>8} {'rms_rd_mm':>9} {'rd_pp_mm':>8}"
    )
    print(header)

    def line(name: str, row: dict[str, Any], mark: str = " ") -> None:
        tau = "-" if row.get("tau_s") is None else f"{row['tau_s'] * 1e3:.1f}"
        print(
            f"{mark} {name:<8} {tau:>7} {_fmt(row['score']):>7} {_fmt(row['fw_rms']):>8} "
            f"{_fmt(row['acc_peak']):>8} {_fmt(row['acc_pp']):>8} "
            f"{_fmt(row['rms_rd'], 1e3):>9} {_fmt(row['rd_pp'], 1e3):>8}"
        )

    # The reference rows, when measured: the passive seat and the uncompensated law.
    if payload["passive"] is not None:
        line("passive", payload["passive"])
    if payload["abc"] is not None:
        line("abc", payload["abc"])
    lo_hi = payload.get("flat_range_s") if payload.get("flat") else None
    for row in payload["table"]:
        mark = "*" if row["tau_s"] == payload["sweep_tau_s"] else " "
        if mark == " " and lo_hi is not None and lo_hi[0] <= row["tau_s"] <= lo_hi[1]:
            mark = "~"  # within the flat band
        line(row["stage"], row, mark)
    for row in payload["repeats"]:
        line(row["stage"], row)
    if lo_hi is not None:
        print("  (* lowest score, ~ within its noise band)")
    _print_choice(payload)
    if not payload["complete"]:
        print(
            f"stopped by {payload['stopped_by']}: partial table, {len(payload['table'])} ABC-C runs"
        )
    print(f"wall time {payload['wall_time_s']:.1f} s")
    if payload["config_written"]:
        print(f"wrote {payload['config_written']} (controller.tau_c_s = {payload['tau_s']:g})")
    for path in payload["plots"]:
        print(f"wrote {path}")


def write_plot(result: Any, plot_dir: Path) -> Path:
    """Acceleration, relative displacement and score against tau_c (cf. paper Fig. 18)."""
    import numpy as np

    from seatctl.studies.calibrate_delay import CalibrationResult
    from seatctl.studies.plots import plt  # the shared figures' pyplot, on the Agg backend

    assert isinstance(result, CalibrationResult)
    plot_dir.mkdir(parents=True, exist_ok=True)
    trials = [t for t in result.trials if t.outcome.is_complete]
    tau_ms = np.array([t.tau_s * 1e3 for t in trials if t.tau_s is not None])

    def col(key: str, scale: float = 1.0) -> Any:
        return np.array([t.metrics.get(key, math.nan) * scale for t in trials])

    fig, axes = plt.subplots(3, 1, figsize=(8, 8.5), sharex=True)
    panels = (
        (axes[0], (("fw_rms", "FW-RMS"), ("acc_peak", "peak")), 1.0, "seat acc. [m/s²]"),
        (axes[1], (("rms_rd", "RMS_rd"), ("rd_pp", "peak-to-peak")), 1e3, "rel. disp. [mm]"),
    )
    for ax, keys, scale, ylabel in panels:
        for (key, label), color in zip(keys, ("C0", "C1"), strict=True):
            ax.plot(tau_ms, col(key, scale), "o-", ms=3, color=color, label=f"ABC-C {label}")
            for ref, style in ((result.passive, ":"), (result.abc, "--")):
                if ref is not None:
                    ax.axhline(
                        ref.metrics[key] * scale,
                        color=color,
                        ls=style,
                        lw=0.9,
                        label=f"{ref.label} {label}",
                    )
        ax.set_ylabel(ylabel)
        ax.legend(fontsize=7, ncol=3, loc="best")
    axes[2].plot(tau_ms, [t.score for t in trials], "o-", ms=3, color="k", label="ABC-C")
    if result.abc is not None:
        axes[2].axhline(result.abc.score, color="k", ls="--", lw=0.9, label="abc")
    axes[2].axhline(1.0, color="k", ls=":", lw=0.9, label="passive")
    if result.flat is not None and result.flat.is_flat:
        for ax in axes:
            ax.axvspan(result.flat.lo_s * 1e3, result.flat.hi_s * 1e3, color="0.85", lw=0)
    if result.tau_s is not None:
        for ax in axes:
            ax.axvline(result.tau_s * 1e3, color="C3", lw=1.0)
        how = "from the delay" if result.tau_source == "delay" else "chosen"
        axes[2].annotate(
            f"{how} {result.tau_s * 1e3:.0f} ms",
            (result.tau_s * 1e3, axes[2].get_ylim()[1]),
            color="C3",
            fontsize=8,
            va="top",
            ha="left",
        )
    axes[2].set_ylabel("score [-]")
    axes[2].set_xlabel("compensator window tau_c [ms]")
    axes[2].legend(fontsize=7, loc="best")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[0].set_title(f"delay calibration: {result.controller} on {result.backend}")
    fig.tight_layout()
    path = plot_dir / f"calibrate-delay-{result.controller}-{result.backend}.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
