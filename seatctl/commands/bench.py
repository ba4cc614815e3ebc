"""``seatctl bench``: simulation speed, controller tick time and the loop latency test."""

from __future__ import annotations

import argparse
import os
from dataclasses import asdict
from typing import Any

from seatctl.commands.common import add_config_options, config_from_args, print_json
from seatctl.commands.numeric import check_option


def register(sub: Any) -> None:
    """Add the ``bench`` subcommand."""
    p = sub.add_parser(
        "bench",
        help="measure simulation speed, tick time and loop latency",
        description="Medians of repeated runs on this machine. With --latency, the "
        "LinuxCNC-style latency test: the 1 kHz loop alone, optionally under CPU load.",
    )
    add_config_options(p)
    p.add_argument("--repeats", type=int, default=7, help="runs per speed figure (median)")
    p.add_argument("--latency", action="store_true", help="run only the latency test")
    p.add_argument(
        "--latency-s",
        type=float,
        default=10.0,
        metavar="S",
        help="latency test duration (default 10 s)",
    )
    p.add_argument(
        "--load",
        type=int,
        default=0,
        metavar="N",
        help="busy-loop processes beside the latency test",
    )
    p.set_defaults(handler=run)


#: Busy-loop load processes allowed per CPU.
MAX_LOAD_PER_CPU = 4


def run(args: argparse.Namespace) -> int:
    """Handler of ``seatctl bench``."""
    from seatctl.errors import UsageError

    if args.repeats < 1:
        raise UsageError("--repeats must be at least 1")
    if not args.latency_s > 0:
        raise UsageError("--latency-s must be positive")
    check_option("--latency-s", args.latency_s, 0.0, 86400.0, lo_open=True, unit="s")
    # Each load process is a busy loop: more than a few per CPU only starves the machine.
    check_option("--load", args.load, 0, MAX_LOAD_PER_CPU * (os.cpu_count() or 1))
    config = config_from_args(args)
    payload: dict[str, Any] = {}
    if args.latency:
        from seatctl.runtime.latency import run_latency_test

        rt = config.runtime
        result = run_latency_test(
            args.latency_s, rt.period_s, rt.spin_s, args.load, rt.rt_priority, rt.cpu
        )
        payload["latency"] = result.as_dict()
    else:
        from seatctl.studies.bench import (
            closed_loop_speed,
            controller_tick_time,
            plant_speed,
            whole_simulate_cost,
        )

        plant = plant_speed(config, repeats=args.repeats)
        loop = closed_loop_speed(config, repeats=args.repeats)
        tick = controller_tick_time(config)
        # The predictive law beside the default one: its search is the costly tick.
        loop_mpc = closed_loop_speed(config, repeats=args.repeats, controller="mpc")
        tick_mpc = controller_tick_time(config, controller="mpc")
        whole = whole_simulate_cost(config, repeats=args.repeats)
        kernel_ms = 1e3 / loop.realtime_factor
        payload["plant"] = {**asdict(plant), "realtime_factor": plant.realtime_factor}
        payload["closed_loop"] = {
            **asdict(loop),
            "realtime_factor": loop.realtime_factor,
            "ms_per_simulated_s": kernel_ms,
        }
        payload["controller_tick"] = asdict(tick)
        payload["closed_loop_mpc"] = {
            **asdict(loop_mpc),
            "realtime_factor": loop_mpc.realtime_factor,
        }
        payload["controller_tick_mpc"] = asdict(tick_mpc)
        payload["whole_simulate"] = {
            **asdict(whole),
            "ms_per_simulated_s": whole.ms_per_simulated_s,
            "ratio_to_closed_loop": whole.ms_per_simulated_s / kernel_ms,
        }
    if args.json:
        print_json(payload)
        return 0
    print("seatctl bench (this machine; a shared VM is not a rig)")
    if "latency" in payload:
        lat = payload["latency"]
        us = 1e6
        print(
            f"latency test: {lat['ticks']} ticks at {lat['period_s'] * 1e3:g} ms, "
            f"{lat['load_processes']} load processes, FIFO priority {lat['rt_priority']}"
        )
        print(
            f"  wake-up latency p50 {lat['wake_p50_s'] * us:.1f} us, p99 "
            f"{lat['wake_p99_s'] * us:.1f} us, p99.9 {lat['wake_p999_s'] * us:.1f} us, "
            f"max {lat['wake_max_s'] * us:.1f} us"
        )
        print(f"  overruns {lat['overruns']} (missed slots {lat['missed_slots']})")
        edges = lat["histogram_edges_s"]
        counts = lat["histogram_counts"]
        low = 0.0
        for edge, count in zip([*edges, float("inf")], counts, strict=True):
            label = f"> {low * us:.0f} us" if edge == float("inf") else f"<= {edge * us:.0f} us"
            print(f"    {label:>12}  {count}")
            low = edge
        if lat.get("refused"):
            print("  refused: " + ", ".join(lat["refused"]))
        return 0
    for key in ("plant", "closed_loop", "closed_loop_mpc"):
        r = payload[key]
        print(
            f"{r['what']}: {r['simulated_s']:g} s simulated in {r['median_wall_s'] * 1e3:.1f} ms "
            f"(median of {r['repeats']}, min {r['min_wall_s'] * 1e3:.1f}, max "
            f"{r['max_wall_s'] * 1e3:.1f}): {r['realtime_factor']:.0f}x real time"
        )
    w = payload["whole_simulate"]
    print(
        f"{w['what']}: {w['ms_per_simulated_s']:.2f} ms per simulated s (median of "
        f"{w['repeats']}), {w['ratio_to_closed_loop']:.2f}x the closed loop's "
        f"{payload['closed_loop']['ms_per_simulated_s']:.2f} ms"
    )
    for key in ("controller_tick", "controller_tick_mpc"):
        t = payload[key]
        print(
            f"controller tick ({t['controller']}, as the daemon calls it): median "
            f"{t['median_s'] * 1e6:.1f} us, p99 {t['p99_s'] * 1e6:.1f} us, max "
            f"{t['max_s'] * 1e6:.1f} us over {t['calls']} calls"
        )
    return 0
