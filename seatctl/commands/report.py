"""``seatctl report RUN.h5 --out DIR``: metrics, plots and a Markdown page of a daemon run.

Reads a ``seatctl run --record`` file (:func:`seatctl.io.recording.read_recording`),
computes the docs/design.md 11 metrics with the recorded config's ``metrics.skip_s`` on the
samples the daemon actually received, draws the figures ``simulate`` draws plus a
histogram of the loop's timing, and writes ``report.md`` linking them.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from seatctl.commands.common import print_json, print_table
from seatctl.errors import InputFileError, UsageError
from seatctl.runtime.handoff_timing import NEAR_TICKS, HandoffTiming, handoff_timing

#: Channels a recording must have to be reported on (a daemon recording has them all).
REQUIRED_CHANNELS: tuple[str, ...] = (
    "acc_seat",
    "acc_base",
    "rel_disp",
    "i_cmd",
    "wake_latency_s",
    "compute_s",
    "missed",
    "fresh",
    "latched",
)
#: Timing channels summarised and plotted, with the figure's label.
TIMING_CHANNELS: dict[str, str] = {
    "wake_latency_s": "wake-up latency",
    "compute_s": "compute (read to write)",
}
#: Config keys shown in the report's summary table, when the recording carries them.
SUMMARY_KEYS: tuple[str, ...] = (
    "backend.name",
    "controller.name",
    "excitation.name",
    "excitation.seed",
    "plant.mass_kg",
    "plant.delay_s",
    "controller.tau_c_s",
    "watchdog.i_max_a",
    "runtime.period_s",
    "runtime.clock",
    "runtime.pacing",
    "metrics.skip_s",
)
_PERCENTILES = (("p50", 50.0), ("p99", 99.0), ("p999", 99.9))


@dataclass(frozen=True, slots=True)
class RunReport:
    """What :func:`write_report` produced.

    Attributes
    ----------
    recording
        The HDF5 file reported on.
    markdown
        The ``report.md`` written.
    plots
        Figures written, in the order ``report.md`` shows them.
    metrics
        docs/design.md 11 metrics (empty when the run was shorter than ``skip_s``).
    timing
        ``{channel}_{p50,p99,p999,max}_s`` of the timing channels, plus ``overruns``
        (ticks that skipped slots) and ``missed_slots``.
    rows, complete
        Rows in the file, and whether the recorder closed it (False after a kill).
    latch_episodes, latched_ticks, stale_ticks
        Times the watchdog latched (0 -> 1 of the ``latched`` channel), ticks spent
        latched, and ticks without a fresh sample.
    config
        The summary keys of the recorded config, as text.
    note
        Why metrics are missing, when they are.
    handoff
        Wake-up and compute time aligned to the recorder's hand-offs (None when the
        recording does not say its block size).
    """

    recording: Path
    markdown: Path
    plots: list[Path]
    metrics: dict[str, float]
    timing: dict[str, float]
    rows: int
    complete: bool
    latch_episodes: int
    latched_ticks: int
    stale_ticks: int
    config: dict[str, str] = field(default_factory=dict)
    note: str = ""
    handoff: HandoffTiming | None = None


def register(sub: Any) -> None:
    """Add the ``report`` subcommand."""
    p = sub.add_parser(
        "report",
        help="metrics, plots and a Markdown report of a recorded daemon run",
        description="Read a recording written by 'seatctl run --record', compute the "
        "ISO 2631-1 metrics with the recorded metrics.skip_s, and write time-history, "
        "spectrum and timing-histogram figures and report.md into --out.",
    )
    p.add_argument("recording", metavar="RUN.h5", help="recording from seatctl run --record")
    p.add_argument(
        "--out",
        metavar="DIR",
        required=True,
        help="directory for report.md and the figures (created)",
    )
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Handler of ``seatctl report``."""
    report = write_report(Path(args.recording), Path(args.out))
    if args.json:
        payload: dict[str, Any] = dict(report.metrics)
        payload.update(
            {
                "recording": str(report.recording),
                "report": str(report.markdown),
                "plots": [str(p) for p in report.plots],
                "rows": report.rows,
                "complete": report.complete,
                "timing": report.timing,
                "latch_episodes": report.latch_episodes,
                "latched_ticks": report.latched_ticks,
                "stale_ticks": report.stale_ticks,
                "config": report.config,
                "note": report.note,
                "handoff": report.handoff.to_dict() if report.handoff else None,
            }
        )
        print_json(payload)
    else:
        if report.metrics:
            print_table({k: report.metrics[k] for k in _metric_keys()}, f"{report.recording}:")
        else:
            print(f"{report.recording}: {report.note}")
        if report.handoff is not None:
            print("\n".join(_handoff_lines(report.handoff)))
        print(f"wrote {report.markdown}")
        for path in report.plots:
            print(f"wrote {path}")
    return 0


def _metric_keys() -> tuple[str, ...]:
    from seatctl.metrics.summary import METRIC_KEYS

    return METRIC_KEYS


def write_report(recording: Path, out_dir: Path) -> RunReport:
    """Report on one daemon recording: metrics, figures and ``report.md`` in ``out_dir``.

    Parameters
    ----------
    recording
        HDF5 file from ``seatctl run --record`` (complete, or cut short by a kill).
    out_dir
        Directory to write into; created if missing.

    Returns
    -------
    RunReport

    Raises
    ------
    InputFileError
        The file is missing, not HDF5, not a seatctl recording, or lacks a channel.
    UsageError
        ``out_dir`` exists and is not a directory, or cannot be created or written.
    """
    from seatctl.io.loaders import load_h5
    from seatctl.io.recording import read_recording
    from seatctl.metrics.summary import compute_metrics

    if out_dir.exists() and not out_dir.is_dir():
        raise UsageError(f"--out {out_dir}: exists and is not a directory")
    rec = read_recording(recording)
    missing = [name for name in REQUIRED_CHANNELS if name not in rec.channels]
    if missing:
        raise InputFileError(
            str(recording),
            f"not a seatctl run recording: no channel {', '.join(missing)} "
            f"(it has: {', '.join(rec.channels) or 'none'})",
        )
    if len(rec) == 0:
        raise InputFileError(str(recording), "the recording has no rows")
    config = rec.config
    skip_s = _recorded_seconds(recording, rec.attrs, config, "metrics.skip_s", 2.0)
    mtvv_window_s = _recorded_seconds(recording, rec.attrs, config, "metrics.mtvv_window_s", 1.0)
    fs_hz = 1.0 / rec.period_s

    metrics: dict[str, float] = {}
    note = ""
    samples = None
    try:
        samples = load_h5(recording, None, None, None)
    except InputFileError as exc:
        note = f"no metrics: {exc.problem}"
    if samples is not None:
        if samples.duration_s > skip_s:
            metrics = compute_metrics(
                samples.acc_seat,
                fs_hz,
                acc_base=samples.acc_base,
                rel_disp=samples.rel_disp,
                current=samples.current,
                skip_s=skip_s,
                mtvv_window_s=mtvv_window_s,
                t0_s=samples.t0_s,
            ).to_dict()
        else:
            note = (
                f"no metrics: {samples.duration_s:g} s of samples, not more than the "
                f"{skip_s:g} s start-up skip (metrics.skip_s)"
            )

    timing = _timing(rec.channels)
    latched = rec.channels["latched"] != 0.0
    latch_episodes = int(np.count_nonzero(latched[1:] & ~latched[:-1]) + int(latched[0]))
    summary = {key: str(_recorded(rec.attrs, config, key, "")) for key in SUMMARY_KEYS}
    summary = {k: v for k, v in summary.items() if v != ""}

    handoff = _handoff(rec)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        plots = _figures(rec, samples, fs_hz, out_dir, summary)
        if handoff is not None:
            plots.append(_handoff_figure(out_dir / "handoff.png", handoff, rec.period_s))
    except OSError as exc:
        raise _unwritable(out_dir, exc) from exc
    report = RunReport(
        recording=recording,
        markdown=out_dir / "report.md",
        plots=plots,
        metrics=metrics,
        timing=timing,
        rows=len(rec),
        complete=rec.complete,
        latch_episodes=latch_episodes,
        latched_ticks=int(np.count_nonzero(latched)),
        stale_ticks=int(np.count_nonzero(rec.channels["fresh"] == 0.0)),
        config=summary,
        note=note,
        handoff=handoff,
    )
    try:
        report.markdown.write_text(_markdown(report, rec.attrs, skip_s), encoding="utf-8")
    except OSError as exc:
        raise _unwritable(out_dir, exc) from exc
    return report


def _unwritable(out_dir: Path, exc: OSError) -> UsageError:
    where = f" ({exc.filename})" if exc.filename else ""
    return UsageError(
        f"--out {out_dir}: cannot write the report there{where}: {exc.strerror or exc} "
        "(allowed: a directory this user can create and write)"
    )


def _recorded(attrs: Mapping[str, Any], config: Mapping[str, Any], key: str, default: Any) -> Any:
    # The recorder stores the config twice: as JSON and as one flat attribute per key.
    node: Any = config
    for part in key.split("."):
        if not isinstance(node, Mapping) or part not in node:
            node = None
            break
        node = node[part]
    if node is not None:
        return node
    return attrs.get(key, default)


def _recorded_seconds(
    recording: Path, attrs: Mapping[str, Any], config: Mapping[str, Any], key: str, default: float
) -> float:
    value = _recorded(attrs, config, key, default)
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise InputFileError(
            str(recording), f"recorded '{key}' is {value!r} (allowed: a finite number of seconds)"
        )
    if value < 0:
        raise InputFileError(str(recording), f"recorded '{key}' is {value!r} (allowed: >= 0 s)")
    return float(value)


def _handoff(rec: Any) -> HandoffTiming | None:
    block_ticks = rec.attrs.get("block_ticks")
    if isinstance(block_ticks, bool) or not isinstance(block_ticks, int) or block_ticks < 1:
        return None
    return handoff_timing(
        rec.tick,
        rec.channels["wake_latency_s"],
        rec.channels["compute_s"],
        block_ticks,
        rec.period_s,
    )


def _handoff_lines(h: HandoffTiming) -> list[str]:
    """The aligned table: one line per offset, then the typical tick and late wake-ups."""
    us = 1e6
    lines = [
        f"timing around the recorder's {h.handoffs} hand-offs (every {h.block_ticks} ticks; "
        "offset 0 = the tick that handed a block off):",
        "  offset  wake median  wake mean  wake p99  compute median  compute mean  [us]",
    ]
    for i, offset in enumerate(h.offsets):
        lines.append(
            f"  {offset:+6d}  {h.wake_median_s[i] * us:11.1f}  {h.wake_mean_s[i] * us:9.1f}"
            f"  {h.wake_p99_s[i] * us:8.1f}  {h.compute_median_s[i] * us:14.1f}"
            f"  {h.compute_mean_s[i] * us:12.1f}"
        )
    lines.append(
        f"   every  {h.typical_wake_median_s * us:11.1f}  {h.typical_wake_mean_s * us:9.1f}"
        f"  {'':8}  {h.typical_compute_median_s * us:14.1f}  {h.typical_compute_mean_s * us:12.1f}"
    )
    share = h.late_near_handoff / h.late_wakeups if h.late_wakeups else 0.0
    lines.append(
        f"  late wake-ups (> 1 period): {h.late_wakeups}, of them {h.late_near_handoff} "
        f"({share:.1%}) within {NEAR_TICKS} ticks after a hand-off "
        f"({h.near_fraction_by_chance:.1%} by chance)"
    )
    return lines


def _handoff_figure(path: Path, h: HandoffTiming, period_s: float) -> Path:
    """Mean and median wake-up latency and compute time against the hand-off offset."""
    from seatctl.studies.plots import plt  # pyplot with the Agg backend already selected

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    x = np.array(h.offsets)
    panels = (
        ("wake-up latency", h.wake_mean_s, h.wake_median_s, h.typical_wake_mean_s),
        ("compute (read to write)", h.compute_mean_s, h.compute_median_s, h.typical_compute_mean_s),
    )
    for ax, (what, mean, median, typical) in zip(axes, panels, strict=True):
        ax.bar(x, np.array(mean) * 1e6, color="tab:blue", alpha=0.6, label="mean")
        ax.plot(x, np.array(median) * 1e6, "o-", color="tab:orange", label="median")
        ax.axhline(typical * 1e6, color="tab:green", ls="--", lw=1.0, label="mean, every tick")
        ax.axvline(0.5, color="tab:red", lw=1.0, ls=":", label="hand-off")
        ax.set_xlabel(f"tick relative to a hand-off (every {h.block_ticks} ticks)")
        ax.set_ylabel(f"{what} [µs]")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(
        f"loop timing aligned to {h.handoffs} recorder hand-offs (period {period_s * 1e3:g} ms)"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _timing(channels: Mapping[str, NDArray[np.float64]]) -> dict[str, float]:
    out: dict[str, float] = {}
    for name in TIMING_CHANNELS:
        values = channels[name][np.isfinite(channels[name])]
        stem = name.removesuffix("_s")
        for label, q in _PERCENTILES:
            out[f"{stem}_{label}_s"] = float(np.percentile(values, q)) if values.size else math.nan
        out[f"{stem}_max_s"] = float(values.max()) if values.size else math.nan
    missed = channels["missed"]
    out["overruns"] = int(np.count_nonzero(missed > 0))
    out["missed_slots"] = int(missed.sum())
    return out


def _figures(
    rec: Any, samples: Any, fs_hz: float, out_dir: Path, summary: Mapping[str, str]
) -> list[Path]:
    from seatctl.studies import plots

    label = summary.get("controller.name", "run")
    title = f"{label} on {summary.get('backend.name', '?')}, {summary.get('excitation.name', '?')}"
    ch = rec.channels
    paths = [
        plots.time_histories(
            out_dir / "time.png",
            rec.time_s,
            {
                label: {
                    "acc_seat": ch["acc_seat"],
                    "acc_base": ch["acc_base"],
                    "rel_disp": ch["rel_disp"],
                    "i_cmd": ch["i_cmd"],
                }
            },
            title,
        ),
    ]
    if samples is not None and samples.acc_seat.size >= 16:
        runs = {label: samples.acc_seat}
        if samples.acc_base is not None:
            runs = {"base": samples.acc_base, **runs}
        paths.append(
            plots.acceleration_spectra(
                out_dir / "spectrum.png", fs_hz, runs, f"seat acceleration spectrum, {title}"
            )
        )
    paths.append(_timing_histogram(out_dir / "timing.png", ch, rec.period_s, title))
    return paths


def _timing_histogram(
    path: Path, channels: Mapping[str, NDArray[np.float64]], period_s: float, title: str
) -> Path:
    """Log-count histograms of wake-up latency and compute time [µs], period marked."""
    from seatctl.studies.plots import plt  # pyplot with the Agg backend already selected

    fig, axes = plt.subplots(1, len(TIMING_CHANNELS), figsize=(11, 4))
    for ax, (name, what) in zip(np.atleast_1d(axes), TIMING_CHANNELS.items(), strict=True):
        values = channels[name][np.isfinite(channels[name])] * 1e6
        if values.size and values.max() > values.min():
            ax.hist(values, bins=100, color="tab:blue", log=True)
        elif values.size:  # one value (the virtual clock never wakes late): say so
            ax.text(
                0.5,
                0.5,
                f"all {values.size} ticks: {values[0]:.1f} µs",
                transform=ax.transAxes,
                ha="center",
            )
        ax.axvline(period_s * 1e6, color="tab:red", lw=1.0, ls="--", label="period")
        ax.set_xlabel(f"{what} [µs]")
        ax.set_ylabel("ticks")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"loop timing, {title}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _markdown(report: RunReport, attrs: Mapping[str, Any], skip_s: float) -> str:
    from seatctl.metrics.summary import UNITS

    lines = [
        f"# seatctl run report: {report.recording.name}",
        "",
        f"- recording: `{report.recording}` ({report.rows} rows, "
        f"{'complete' if report.complete else 'not closed: the run was killed or crashed'})",
        f"- seatctl {attrs.get('seatctl_version', '?')}, recorded {attrs.get('created_utc', '?')}",
        f"- dropped blocks: {attrs.get('dropped_blocks', 'unknown')}",
        "",
        "## Configuration",
        "",
        "| key | value |",
        "| --- | --- |",
        *(f"| `{k}` | {v} |" for k, v in report.config.items()),
        "",
        "## Metrics",
        "",
    ]
    if report.metrics:
        lines += [
            f"Evaluation window {report.metrics['window_start_s']:g} to "
            f"{report.metrics['window_end_s']:g} s (first {skip_s:g} s skipped).",
            "",
            "| metric | value | unit |",
            "| --- | ---: | --- |",
            *(f"| {k} | {report.metrics[k]:.4g} | {UNITS[k]} |" for k in _metric_keys()),
        ]
    else:
        lines.append(report.note)
    t = report.timing
    lines += [
        "",
        "## Timing",
        "",
        "| | p50 [µs] | p99 [µs] | p99.9 [µs] | max [µs] |",
        "| --- | ---: | ---: | ---: | ---: |",
    ]
    for name, what in TIMING_CHANNELS.items():
        stem = name.removesuffix("_s")
        cells = " | ".join(f"{t[f'{stem}_{q}_s'] * 1e6:.1f}" for q in ("p50", "p99", "p999", "max"))
        lines.append(f"| {what} | {cells} |")
    lines += [
        "",
        f"Overruns: {t['overruns']} ticks, {t['missed_slots']} slots skipped.",
        "",
        *(
            ["## Recorder hand-offs", "", "```", *_handoff_lines(report.handoff), "```", ""]
            if report.handoff is not None
            else []
        ),
        "## Watchdog",
        "",
        f"- latched {report.latch_episodes} times, {report.latched_ticks} ticks at 0 A",
        f"- ticks without a fresh sample: {report.stale_ticks}",
        "",
        "## Figures",
        "",
        *(f"![{p.stem}]({p.name})" for p in report.plots),
        "",
    ]
    return "\n".join(lines)
