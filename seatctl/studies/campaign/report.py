"""The campaign report: Markdown tables and PNG figures from the result rows.

Three questions a control engineer asks of a campaign: how each metric is distributed
per controller (and which controller wins how often on the same scenario), which runs
are the worst, and which scenario axis moves the result most.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from seatctl.metrics.summary import UNITS
from seatctl.studies.campaign.spec import ROW_CONTROLLER, ROW_ERROR, ROW_ID, ROW_TRIPS, CampaignSpec

#: Up to this many distinct values an axis is shown as groups, above it as a scatter.
MAX_GROUPS = 12
#: Worst runs listed per controller.
WORST_N = 5


def fmt(value: Any) -> str:
    """A table cell: numbers with 4 significant digits, NaN as a dash."""
    if isinstance(value, float):
        return "–" if not math.isfinite(value) else f"{value:.4g}"
    return str(value)


def _table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(fmt(v) for v in row) + " |" for row in rows]
    return lines


def _finite(values: Sequence[Any]) -> np.ndarray:
    arr = np.array([np.nan if v is None else float(v) for v in values], dtype=float)
    return arr[np.isfinite(arr)]


def _spearman(x: Sequence[float], y: Sequence[float]) -> float:
    from scipy.stats import spearmanr

    xa, ya = np.asarray(x, float), np.asarray(y, float)
    ok = np.isfinite(xa) & np.isfinite(ya)
    if ok.sum() < 3 or np.ptp(xa[ok]) == 0 or np.ptp(ya[ok]) == 0:
        return math.nan
    return float(spearmanr(xa[ok], ya[ok]).statistic)


def _unit(metric: str) -> str:
    unit = UNITS.get(metric, "")
    return f" [{unit}]" if unit and unit != "-" else ""


def write_report(table: pa.Table, spec: CampaignSpec, summary: Any, out_dir: Path) -> Path:
    """Write ``report.md`` and its PNG figures into ``out_dir``.

    Parameters
    ----------
    table
        The campaign's rows (:func:`seatctl.studies.campaign.results.read_results`).
    spec
        The campaign spec (axes, controllers, metrics).
    summary
        :class:`seatctl.studies.campaign.session.CampaignSummary` of the invocation.
    out_dir
        Where ``report.md``, ``distributions.png`` and ``sensitivity.png`` go.

    Returns
    -------
    Path
        The Markdown file.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = table.to_pydict()
    n = table.num_rows
    labels = [v.label for v in spec.controllers]
    metrics = list(spec.metrics)
    primary = metrics[0]
    by_ctrl: dict[str, list[int]] = defaultdict(list)
    for i, c in enumerate(data[ROW_CONTROLLER]):
        by_ctrl[c].append(i)
    ok = [not data[ROW_ERROR][i] for i in range(n)]

    lines = [f"# Campaign `{spec.name}`", ""]
    lines += [
        f"{n} runs: {len(labels)} controller(s) × {n // max(1, len(labels))} scenario(s). "
        f"This invocation computed {summary.runs_computed} run(s) in "
        f"{summary.elapsed_s:.1f} s, **{summary.runs_per_s:.3g} runs/s** on "
        f"{summary.executor}; {summary.runs_skipped} were already done "
        f"(resumed). Failed runs: {sum(not o for o in ok)}. Watchdog-tripped runs: "
        f"{sum(1 for t in data[ROW_TRIPS] if t and t > 0)}.",
        "",
        "## Inputs",
        "",
    ]
    axis_rows = []
    for a in spec.scenarios.axes:
        if a.random is not None:
            kind, params = a.random
            what = f"{kind}{list(params)} × {spec.scenarios.samples} samples"
        else:
            what = ", ".join(fmt(v) for v in a.values)
        axis_rows.append((a.name, f"`{a.key}`", what))
    lines += _table(["axis", "config key", "values"], axis_rows)
    if spec.fixed:
        lines += ["", "Fixed overrides: " + ", ".join(f"`{k}={v}`" for k, v in spec.fixed)]
    lines += [
        "",
        "Controllers: "
        + ", ".join(
            f"`{v.label}`"
            + (
                f" ({v.name}, " + ", ".join(f"{k}={x}" for k, x in v.overrides) + ")"
                if v.overrides
                else ""
            )
            for v in spec.controllers
        ),
        "",
    ]

    # Distributions ------------------------------------------------------------------
    lines += ["## Metric distributions per controller", ""]
    for m in metrics:
        rows: list[tuple[Any, ...]] = []
        for c in labels:
            vals = _finite([data[m][i] for i in by_ctrl[c]])
            if vals.size:
                rows.append(
                    (
                        c,
                        vals.size,
                        vals.mean(),
                        vals.std(),
                        vals.min(),
                        float(np.median(vals)),
                        float(np.percentile(vals, 95)),
                        vals.max(),
                    )
                )
            else:
                rows.append((c, 0, *[math.nan] * 6))
        lines += [f"**{m}**{_unit(m)}", ""]
        lines += _table(["controller", "n", "mean", "std", "min", "median", "p95", "max"], rows)
        lines += [""]
    fig, axes = plt.subplots(1, len(metrics), figsize=(3.6 * len(metrics), 4), squeeze=False)
    for ax, m in zip(axes[0], metrics, strict=True):
        groups = [_finite([data[m][i] for i in by_ctrl[c]]) for c in labels]
        ax.boxplot([g if g.size else np.array([np.nan]) for g in groups])
        ax.set_xticks(range(1, len(labels) + 1), labels, rotation=30, ha="right", fontsize=8)
        ax.set_title(m + _unit(m), fontsize=10)
        ax.grid(True, axis="y", alpha=0.3)
    fig.suptitle(f"{spec.name}: metric distributions per controller")
    fig.tight_layout()
    fig.savefig(out_dir / "distributions.png", dpi=100)
    plt.close(fig)
    lines += ["![distributions](distributions.png)", ""]

    # Wins on the same scenario -------------------------------------------------------
    axis_keys = list(spec.axis_keys)
    if len(labels) > 1:
        scen: dict[tuple[Any, ...], dict[str, float]] = defaultdict(dict)
        for i in range(n):
            v = data[primary][i]
            if ok[i] and v is not None and math.isfinite(v):
                scen[tuple(data[k][i] for k in axis_keys)][data[ROW_CONTROLLER][i]] = v
        wins = dict.fromkeys(labels, 0)
        complete = [s for s in scen.values() if len(s) == len(labels)]
        for s in complete:
            wins[min(s, key=lambda c: s[c])] += 1
        lines += [f"## Best controller per scenario ({primary})", ""]
        lines += _table(
            ["controller", "scenarios won", "share"],
            [(c, wins[c], wins[c] / max(1, len(complete))) for c in labels],
        )
        lines += [""]

    # Worst cases ---------------------------------------------------------------------
    lines += [f"## Worst cases ({primary}, highest first)", ""]
    header = ["controller", primary, *[f"`{k}`" for k in axis_keys], ROW_ID]
    rows = []
    for c in labels:
        idx = [
            i
            for i in by_ctrl[c]
            if ok[i] and data[primary][i] is not None and math.isfinite(data[primary][i])
        ]
        idx.sort(key=lambda i: -data[primary][i])
        rows += [
            (c, data[primary][i], *[data[k][i] for k in axis_keys], data[ROW_ID][i])
            for i in idx[:WORST_N]
        ]
    lines += [*_table(header, rows), ""]

    # Sensitivity ---------------------------------------------------------------------
    lines += [
        f"## Sensitivity of {primary} to each axis",
        "",
        "Grouped axes: mean per value; *swing* is (largest − smallest group mean) / "
        "overall mean. Many-valued axes: Spearman rank correlation ρ.",
        "",
    ]
    n_axes = max(1, len(axis_keys))
    fig, axes = plt.subplots(1, n_axes, figsize=(4.2 * n_axes, 3.8), squeeze=False)
    swing_rows: list[tuple[str, str, float, float]] = []
    keys_or_none: list[str | None] = list(axis_keys) or [None]
    for ax, key in zip(axes[0], keys_or_none, strict=True):
        if key is None:
            ax.set_visible(False)
            continue
        distinct = list(dict.fromkeys(data[key]))
        numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in distinct)
        if numeric:
            distinct.sort()
        if len(distinct) <= MAX_GROUPS:
            table_rows = []
            for c in labels:
                means = []
                for v in distinct:
                    vals = _finite([data[primary][i] for i in by_ctrl[c] if data[key][i] == v])
                    means.append(float(vals.mean()) if vals.size else math.nan)
                overall = _finite([data[primary][i] for i in by_ctrl[c]])
                finite_means = [x for x in means if math.isfinite(x)]
                swing = (
                    (max(finite_means) - min(finite_means)) / overall.mean()
                    if finite_means and overall.size and overall.mean()
                    else math.nan
                )
                table_rows.append((c, *means, swing))
                swing_rows.append((key, c, swing, math.nan))
                xs = distinct if numeric else list(range(len(distinct)))
                ax.plot(xs, means, marker="o", label=c)
            if not numeric:
                ax.set_xticks(range(len(distinct)), [str(v) for v in distinct], fontsize=8)
            lines += [f"**`{key}`**", ""]
            lines += _table(["controller", *[fmt(v) for v in distinct], "swing"], table_rows)
            lines += [""]
        else:
            rows_rho = []
            for c in labels:
                xs_c = [data[key][i] for i in by_ctrl[c]]
                ys_c = [data[primary][i] for i in by_ctrl[c]]
                rho = _spearman(xs_c, ys_c)
                rows_rho.append((c, rho))
                swing_rows.append((key, c, math.nan, rho))
                ax.scatter(xs_c, ys_c, s=6, alpha=0.5, label=c)
            lines += [f"**`{key}`**", "", *_table(["controller", "Spearman ρ"], rows_rho)]
            lines += [""]
        ax.set_xlabel(key, fontsize=9)
        ax.set_ylabel(primary + _unit(primary), fontsize=9)
        ax.grid(True, alpha=0.3)
    if axis_keys:
        axes[0][0].legend(fontsize=7)
        ranking = []
        for key in axis_keys:
            swings = [r[2] for r in swing_rows if r[0] == key and math.isfinite(r[2])]
            rhos = [abs(r[3]) for r in swing_rows if r[0] == key and math.isfinite(r[3])]
            ranking.append(
                (f"`{key}`", max(swings) if swings else math.nan, max(rhos) if rhos else math.nan)
            )
        ranking.sort(
            key=lambda r: -(r[1] if math.isfinite(r[1]) else r[2] if math.isfinite(r[2]) else -1.0)
        )
        lines += ["**Axis ranking** (largest effect first; worst controller of each)", ""]
        lines += [*_table(["axis", "max swing", "max |ρ|"], ranking), ""]
    fig.suptitle(f"{spec.name}: sensitivity of {primary}")
    fig.tight_layout()
    fig.savefig(out_dir / "sensitivity.png", dpi=100)
    plt.close(fig)
    lines += ["![sensitivity](sensitivity.png)", ""]

    failed = [i for i in range(n) if not ok[i]]
    if failed:
        lines += ["## Failed runs", ""]
        lines += _table(
            [ROW_ID, ROW_CONTROLLER, "error"],
            [(data[ROW_ID][i], data[ROW_CONTROLLER][i], data[ROW_ERROR][i]) for i in failed[:50]],
        )
        lines += [""]
    path = out_dir / "report.md"
    path.write_text("\n".join(lines), encoding="utf-8")
    return path
