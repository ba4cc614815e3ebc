"""``seatctl run``: the controller daemon, the main job."""

from __future__ import annotations

import argparse
import contextlib
import subprocess
import sys
from typing import TYPE_CHECKING, Any

from seatctl.commands.common import add_config_options, config_from_args, print_json, print_table
from seatctl.commands.options import add_case_options, case_overrides
from seatctl.errors import UsageError
from seatctl.metrics.keys import METRIC_KEYS

if TYPE_CHECKING:
    from seatctl.config import Config
    from seatctl.runtime.loop import RunResult

#: Exit status of a run whose seat was stopped safely but whose recording failed.
EXIT_RECORDING_FAILED = 1


def register(sub: Any) -> None:
    """Add the ``run`` subcommand."""
    p = sub.add_parser(
        "run",
        help="run the 1 kHz controller daemon",
        description="Run the controller on a backend until --duration ends or a signal "
        "(SIGTERM, SIGINT, SIGHUP, ...) arrives, then stop safely (0 A, amplifier disabled) "
        "and print a summary.",
    )
    add_config_options(p)
    p.add_argument(
        "--backend",
        metavar="NAME",
        help="HAL backend: sim, udp, can, serial or a plugin (backend.name)",
    )
    add_case_options(p)
    p.add_argument("--record", metavar="FILE.h5", help="record every tick into an HDF5 file")
    p.add_argument(
        "--clock",
        choices=("real", "virtual"),
        help="real time, or as fast as possible (runtime.clock)",
    )
    p.add_argument(
        "--pacing",
        choices=("clock", "input"),
        help="wake on the timer or on each sensor packet (runtime.pacing)",
    )
    p.add_argument(
        "--log-level",
        default="info",
        choices=("debug", "info", "warning", "error"),
        help="log level (JSON lines on a non-terminal or under systemd; default info)",
    )
    p.set_defaults(handler=run)


def _overrides(args: argparse.Namespace) -> list[str]:
    out = case_overrides(args)
    if args.backend is not None:
        out.append(f"backend.name={args.backend}")
    if args.clock is not None:
        out.append(f"runtime.clock={args.clock}")
    if args.pacing is not None:
        out.append(f"runtime.pacing={args.pacing}")
    return out


def start_status_line(config: Any) -> subprocess.Popen[bytes] | None:
    """On a terminal, the live status line's process (:mod:`seatctl.scope.status_line`)."""
    from seatctl.runtime.log import wants_json
    from seatctl.runtime.telemetry import resolve_socket_path

    path = resolve_socket_path(config.runtime.telemetry_socket)
    if path is None or config.runtime.clock != "real" or wants_json(sys.stderr):
        return None
    return subprocess.Popen(
        [sys.executable, "-m", "seatctl.scope.status_line", str(path)],
        stdin=subprocess.PIPE,
    )


def stop_status_line(proc: subprocess.Popen[bytes] | None) -> None:
    """Let the status line draw its last line and end."""
    if proc is None:
        return
    if proc.stdin is not None:
        with contextlib.suppress(OSError):
            proc.stdin.close()
    try:
        proc.wait(timeout=5.0)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def run(args: argparse.Namespace) -> int:
    """Handler of ``seatctl run``."""
    from hal import available_backends
    from seatctl.runtime.log import configure_logging
    from seatctl.runtime.loop import run_daemon
    from seatctl.runtime.stop_signals import StopFlag, stop_on_signals

    config = config_from_args(args, _overrides(args))
    if config.backend.name not in available_backends():
        from seatctl.errors import ConfigError

        raise ConfigError(
            "backend.name", f"unknown backend '{config.backend.name}'", available_backends()
        )
    if config.backend.name == "sim" and config.runtime.pacing == "input":
        raise UsageError("the sim backend has no packets to pace on: use --pacing clock")
    if args.record is not None:
        from seatctl.io.record_target import check_record_target

        check_record_target(args.record)  # exit 2 before anything is opened or energised
    status = start_status_line(config)
    configure_logging(args.log_level, status_line=status is not None)
    duration = args.duration
    if duration is None and config.runtime.clock == "virtual":
        duration = config.excitation.duration_s  # a virtual run must end by itself
    stop = StopFlag()
    # From here to the last line of the summary every terminating signal only asks for
    # the safe stop: a second Ctrl-C (or an ssh hang-up) during the stop is recorded,
    # and cannot cut the 0 A write, the recording's close or the summary short.
    with stop_on_signals(stop, final=True):
        try:
            result = run_daemon(
                config, duration_s=duration, record=args.record, stop=stop, handle_signals=False
            )
        finally:
            # Its last line goes before the summary.
            stop_status_line(status)
        _print_result(args, config, result)
        sys.stdout.flush()
    # The seat was stopped safely either way; a failed recording is still a failed run.
    return EXIT_RECORDING_FAILED if result.record_error else 0


def _print_result(args: argparse.Namespace, config: Config, result: RunResult) -> None:
    payload: dict[str, Any] = dict(result.metrics)
    payload.update(
        {
            "ticks": result.ticks,
            "stopped_by": result.stopped_by,
            "backend": config.backend.name,
            "controller": config.controller.name,
            "mass_estimate_kg": result.mass_estimate_kg,
            "clock": config.runtime.clock,
            "timing": result.timing,
            "watchdog_trips": result.watchdog_trips,
            "backend_counters": result.backend_counters,
            "refused_privileges": result.refused_privileges,
            "final_current_a": result.final_current_a,
            "amplifier_enabled_at_exit": result.amplifier_enabled_at_exit,
            "startup_s": result.startup_s,
            "activated_monotonic_s": result.activated_monotonic_s,
            "first_tick_monotonic_s": result.first_tick_monotonic_s,
            "record": result.record_path,
            "recording_failed": bool(result.record_error),
            "record_error": result.record_error,
            "record_rows_written": result.record_rows_written,
            "record_dropped_blocks": result.record_dropped_blocks,
        }
    )
    if args.json:
        print_json(payload)
    else:
        _print_summary(payload)


def _print_summary(payload: dict[str, Any]) -> None:
    print(
        f"seatctl run: {payload['controller']} on {payload['backend']} "
        f"({payload['clock']} clock), {payload['ticks']} ticks, stopped by "
        f"{payload['stopped_by']}, final current {payload['final_current_a']:.3f} A, "
        f"amplifier {'enabled' if payload['amplifier_enabled_at_exit'] else 'disabled'}"
    )
    if payload["startup_s"] == payload["startup_s"]:  # NaN when no tick ran
        print(f"start-up: {payload['startup_s']:.2f} s from process start to the first tick")
    metrics = {k: payload[k] for k in METRIC_KEYS if k in payload}
    if metrics:
        print_table(metrics, "metrics:")
    else:
        print("metrics: none (the run was too short for the evaluation window, metrics.skip_s)")
    if payload["mass_estimate_kg"] is not None:
        print(f"mass estimate: {payload['mass_estimate_kg']:.1f} kg")
    t = payload["timing"]
    us = 1e6
    print("timing (this machine):")
    for what in ("wake", "compute"):
        print(
            f"  {what:<8} p50 {t[f'{what}_p50_s'] * us:8.1f} us  p99 {t[f'{what}_p99_s'] * us:8.1f}"
            f" us  p99.9 {t[f'{what}_p999_s'] * us:8.1f} us  max {t[f'{what}_max_s'] * us:8.1f} us"
        )
    print(f"  overruns {t['overruns']} (missed slots {t['missed_slots']})")
    if t.get("stalls"):
        print(
            f"  stalls {t['stalls']} (longest {t['longest_stall_s'] * 1e3:.1f} ms, "
            f"{t['stalled_s']:.3f} s in all)"
        )
    if t.get("seq_resyncs"):
        print(f"  sequence resyncs {t['seq_resyncs']}")
    trips = payload["watchdog_trips"]
    print("watchdog trips: " + ", ".join(f"{k} {v}" for k, v in trips.items()))
    if payload["backend_counters"]:
        print("backend: " + ", ".join(f"{k} {v}" for k, v in payload["backend_counters"].items()))
    if payload["refused_privileges"]:
        print("refused privileges: " + ", ".join(payload["refused_privileges"]))
    if payload["recording_failed"]:
        print(
            f"RECORDING FAILED {payload['record']}: {payload['record_error']} "
            f"({payload['record_rows_written']} of {payload['ticks']} rows on disk)"
        )
    elif payload["record"]:
        dropped = payload["record_dropped_blocks"]
        print(
            f"recorded {payload['record']} ({payload['record_rows_written']} rows"
            + (f", {dropped} blocks dropped: the disk fell behind)" if dropped else ")")
        )
