"""Gain tuning: differential evolution over a training scenario set, judged on a held-out one.

The objective of a gain vector is the weighted sum, over the spec's metrics, of the
metric's mean over the training scenarios; with ``normalise`` each scenario's metric is
divided by the default gains' value on that scenario first, so a rough EM7 run and a
gentle EM4 run weigh the same and the default gains score exactly the sum of the
weights. Every evaluation is a sequence of runs on the shared fast simulation path.

scipy's :func:`~scipy.optimize.differential_evolution` evaluates each generation through
the executor's ordered ``map`` (its ``workers`` protocol, ``updating="deferred"``), so a
tune uses the machine's cores or a Dask cluster like a campaign. The defaults are put in
the initial population, so the result is never worse than them on the training set.

The tuned gains, the defaults, and passive constant currents (the baseline a semi-active
law has to beat) are then run on the held-out scenarios; the best constant current is
picked per excitation class.
"""

from __future__ import annotations

import math
import sys
from collections import defaultdict
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

from seatctl.config import Config, default_config_path, flatten, load_config, with_overrides
from seatctl.config.yaml_edit import edit_yaml_file
from seatctl.errors import SeatctlError, UsageError
from seatctl.studies.campaign.runner import RunTask, run_one, simulate_metrics
from seatctl.studies.campaign.spec import ROW_ERROR, TuneSpec, config_digest, run_id
from seatctl.studies.executors import Executor

#: Objective of a gain vector that cannot be configured or gives a non-finite metric;
#: finite, so the optimiser's population statistics stay finite too.
PENALTY = 1e6


def gain_overrides(spec: TuneSpec, x: Sequence[float]) -> dict[str, float]:
    """Config overrides of the search-space point ``x``."""
    return {g.key: float(g.from_search(float(v))) for g, v in zip(spec.gains, x, strict=True)}


def default_gains(spec: TuneSpec) -> dict[str, float]:
    """The base config's values of the searched gains."""
    base = flatten(spec.base)
    return {g.key: float(base[g.key]) for g in spec.gains}


@dataclass(frozen=True, slots=True)
class GainObjective:
    """The training objective as a picklable callable (it travels to every worker).

    Parameters
    ----------
    base
        Base config (fixed overrides and controller applied).
    keys, log
        Gain config keys and whether each is searched as its logarithm.
    scenarios
        Training scenarios (``{config key: value}``).
    weights
        ``(metric, weight)`` pairs.
    refs
        Per scenario, the default gains' metrics to divide by (empty: no normalising).
    """

    base: Config
    keys: tuple[str, ...]
    log: tuple[bool, ...]
    scenarios: tuple[tuple[tuple[str, Any], ...], ...]
    weights: tuple[tuple[str, float], ...]
    refs: tuple[tuple[tuple[str, float], ...], ...] = field(default=())

    def gains(self, x: Sequence[float] | NDArray[np.float64]) -> dict[str, float]:
        """Config values of the search point ``x``."""
        return {
            k: float(math.exp(v) if lg else v)
            for k, lg, v in zip(self.keys, self.log, x, strict=True)
        }

    def __call__(self, x: Sequence[float] | NDArray[np.float64]) -> float:
        """Objective of the search point ``x`` (lower is better)."""
        gains = self.gains(x)
        total = 0.0
        for i, scenario in enumerate(self.scenarios):
            try:
                config = with_overrides(self.base, {**dict(scenario), **gains})
                metrics, _ = simulate_metrics(config)
            except (SeatctlError, ArithmeticError, ValueError):
                return PENALTY
            ref = dict(self.refs[i]) if self.refs else {}
            for name, weight in self.weights:
                value = metrics[name]
                if ref:
                    value /= ref[name]
                if not math.isfinite(value):
                    return PENALTY
                total += weight * value
        return total / max(1, len(self.scenarios))


def _scenario_metrics(item: tuple[Config, tuple[tuple[str, Any], ...]]) -> dict[str, float]:
    config, overrides = item
    metrics, _ = simulate_metrics(with_overrides(config, dict(overrides)))
    return metrics


@dataclass(frozen=True, slots=True)
class TuneResult:
    """What a tune found and how it did on the held-out scenarios.

    Attributes
    ----------
    defaults, tuned
        Gain values, by config key.
    train_default, train_tuned
        Training objective of each.
    evaluations
        Objective evaluations the search made.
    generations
        Generations it ran.
    heldout
        Held-out figures: ``overall`` (means of every objective metric and
        ``fw_rms``) and ``classes`` (per excitation class), for the defaults, the
        tuned gains and each constant current, plus the best constant current.
    rows
        Every held-out run's row (``variant`` label, inputs, metrics).
    elapsed_s
        Wall time of search plus evaluation.
    """

    defaults: dict[str, float]
    tuned: dict[str, float]
    train_default: float
    train_tuned: float
    evaluations: int
    generations: int
    heldout: dict[str, Any]
    rows: list[dict[str, Any]]
    elapsed_s: float

    def to_dict(self) -> dict[str, Any]:
        """As a plain mapping (``tune.json``), rows left out."""
        return {
            "defaults": self.defaults,
            "tuned": self.tuned,
            "train_default": self.train_default,
            "train_tuned": self.train_tuned,
            "evaluations": self.evaluations,
            "generations": self.generations,
            "heldout": self.heldout,
            "elapsed_s": self.elapsed_s,
        }


def _passive_label(current_a: float) -> str:
    return f"passive {current_a:g} A"


def heldout_tasks(
    spec: TuneSpec, tuned: Mapping[str, float], metrics: Sequence[str]
) -> list[RunTask]:
    """Held-out runs: defaults, tuned gains and every constant current per scenario."""
    base = spec.base
    digest = config_digest(base)
    variants: list[tuple[str, dict[str, Any]]] = [("default", {}), ("tuned", dict(tuned))]
    variants += [
        (_passive_label(c), {"controller.name": "passive", "controller.passive_current_a": c})
        for c in spec.passive_currents_a
    ]
    tasks = []
    for scenario in spec.heldout.scenarios():
        for label, extra in variants:
            overrides = {**scenario, **extra}
            inputs = tuple(scenario.items())
            tasks.append(
                RunTask(
                    run_id(digest, label, overrides),
                    label,
                    base,
                    tuple(overrides.items()),
                    inputs,
                    tuple(metrics),
                )
            )
    return tasks


def summarise_heldout(
    spec: TuneSpec, rows: Sequence[Mapping[str, Any]], metrics: Sequence[str]
) -> dict[str, Any]:
    """Means per variant, overall and per excitation class, and the best constant current.

    The best constant current of a class minimises that class's mean ``fw_rms`` (the
    first objective metric when ``fw_rms`` is not kept).
    """
    key = "fw_rms" if "fw_rms" in metrics else metrics[0]
    groups: dict[str, dict[str, list[Mapping[str, Any]]]] = defaultdict(lambda: defaultdict(list))
    for row in rows:
        cls = str(row.get("excitation.name", spec.base.excitation.name))
        groups[cls][row["controller"]].append(row)
        groups["all"][row["controller"]].append(row)

    def means(rs: Sequence[Mapping[str, Any]]) -> dict[str, float]:
        return {m: float(np.mean([r[m] for r in rs])) if rs else math.nan for m in metrics}

    out: dict[str, Any] = {"metric": key, "classes": {}}
    for cls, by_variant in groups.items():
        table = {label: means(rs) for label, rs in by_variant.items()}
        passive = {
            c: table[_passive_label(c)][key]
            for c in spec.passive_currents_a
            if _passive_label(c) in table
        }
        finite = {c: v for c, v in passive.items() if math.isfinite(v)}
        best_c = min(finite, key=lambda c: finite[c]) if finite else math.nan
        entry = {
            "default": table.get("default", {}),
            "tuned": table.get("tuned", {}),
            "passive": {f"{c:g}": table[_passive_label(c)] for c in passive},
            "best_current_a": best_c,
            "best_current": table[_passive_label(best_c)] if finite else {},
            "runs": sum(len(rs) for rs in by_variant.values()),
        }
        if cls == "all":
            out["overall"] = entry
        else:
            out["classes"][cls] = entry
    # The per-class best currents together: an oracle passive seat that knows the road.
    if out["classes"]:
        per_class = [e["best_current"].get(key, math.nan) for e in out["classes"].values()]
        out["overall"]["best_current_per_class_mean"] = float(np.mean(per_class))
        tuned_cls = [e["tuned"].get(key, math.nan) for e in out["classes"].values()]
        out["overall"]["tuned_class_mean"] = float(np.mean(tuned_cls))
        default_cls = [e["default"].get(key, math.nan) for e in out["classes"].values()]
        out["overall"]["default_class_mean"] = float(np.mean(default_cls))
    return out


def run_tune(
    spec: TuneSpec,
    executor: Executor,
    *,
    progress: bool | None = None,
    popsize: int | None = None,
    maxiter: int | None = None,
    on_generation: Callable[[int, float], None] | None = None,
) -> TuneResult:
    """Search the spec's gains, then evaluate them on the held-out scenarios.

    Parameters
    ----------
    spec
        Validated tune spec.
    executor
        Where objective evaluations and held-out runs execute.
    progress
        Draw progress bars (``None``: only on a terminal).
    popsize, maxiter
        Override the spec's search budget.
    on_generation
        Called with (generation, best objective so far) after each generation.

    Returns
    -------
    TuneResult
    """
    import time

    from scipy.optimize import differential_evolution

    t0 = time.monotonic()
    base = spec.base
    weights = spec.objective
    metric_names = tuple(dict.fromkeys(["fw_rms", *[m for m, _ in weights]]))
    train = [tuple(s.items()) for s in spec.train.scenarios()]
    defaults = default_gains(spec)
    refs: tuple[tuple[tuple[str, float], ...], ...] = ()
    if spec.normalise:
        ref_metrics = executor.map(_scenario_metrics, [(base, s) for s in train])
        for s, m in zip(train, ref_metrics, strict=True):
            bad = [k for k, _ in weights if not (math.isfinite(m[k]) and m[k] > 0)]
            if bad:
                raise UsageError(
                    f"normalise: the default gains give {bad[0]}={m[bad[0]]} on "
                    f"training scenario {dict(s)}; set normalise: false"
                )
        refs = tuple(tuple((k, m[k]) for k, _ in weights) for m in ref_metrics)
    objective = GainObjective(
        base,
        tuple(g.key for g in spec.gains),
        tuple(g.log for g in spec.gains),
        tuple(train),
        weights,
        refs,
    )
    x_default = np.array(
        [g.to_search(min(max(defaults[g.key], g.low), g.high)) for g in spec.gains]
    )
    inside = all(g.low <= defaults[g.key] <= g.high for g in spec.gains)
    # Normalised by their own runs, in-bounds defaults score exactly the sum of weights.
    train_default = (
        float(sum(w for _, w in weights)) if spec.normalise and inside else objective(x_default)
    )
    n_iter = spec.maxiter if maxiter is None else maxiter
    n_pop = spec.popsize if popsize is None else popsize
    bar = (
        tqdm(
            total=n_iter,
            desc="tune generations",
            file=sys.stderr,
            disable=None if progress is None else not progress,
        )
        if progress is not False
        else None
    )
    generation = 0

    def callback(intermediate_result: Any) -> None:
        nonlocal generation
        generation += 1
        if bar is not None:
            bar.update()
        if on_generation is not None:
            on_generation(generation, float(intermediate_result.fun))

    try:
        result = differential_evolution(
            objective,
            [g.bounds for g in spec.gains],
            popsize=n_pop,
            maxiter=n_iter,
            tol=spec.tol,
            rng=spec.seed,
            polish=spec.polish,
            init="latinhypercube",
            x0=x_default,
            updating="deferred",
            workers=executor.map,
            callback=callback,
        )
    finally:
        if bar is not None:
            bar.close()
    best_x = np.asarray(result.x)
    train_tuned = float(result.fun)
    # Six significant digits: what tuned.yaml shows is exactly what the held-out ran.
    tuned = {k: float(f"{v:.6g}") for k, v in objective.gains(best_x).items()}
    if train_tuned >= train_default:
        # Nothing beat the defaults on the training set: keep them (x0 was in the
        # population, so this only happens when no candidate is strictly better).
        tuned, train_tuned = dict(defaults), train_default
    tasks = heldout_tasks(spec, tuned, metric_names)
    rows = []
    bar2 = (
        tqdm(
            total=len(tasks),
            desc="held-out runs",
            file=sys.stderr,
            disable=None if progress is None else not progress,
        )
        if progress is not False
        else None
    )
    try:
        for row in executor.imap_unordered(run_one, tasks):
            if row[ROW_ERROR]:
                raise SeatctlError(f"held-out run failed: {row[ROW_ERROR]}")
            rows.append(row)
            if bar2 is not None:
                bar2.update()
    finally:
        if bar2 is not None:
            bar2.close()
    heldout = summarise_heldout(spec, rows, metric_names)
    return TuneResult(
        defaults=defaults,
        tuned=tuned,
        train_default=train_default,
        train_tuned=train_tuned,
        evaluations=int(result.nfev),
        generations=int(result.nit),
        heldout=heldout,
        rows=rows,
        elapsed_s=time.monotonic() - t0,
    )


# --------------------------------------------------------------------------- outputs


def write_tuned_config(
    spec: TuneSpec, tuned: Mapping[str, float], path: Path, note: str = ""
) -> Path:
    """Write a copy of the spec's base config file with the tuned gains (YAML).

    Comments and layout are kept (:mod:`seatctl.yaml_edit`); the controller's name is set
    to the tuned one. The file is read back before it is put in place and must hold exactly
    the tuned values.
    """
    source = Path(spec.config_path) if spec.config_path else default_config_path()
    values: dict[str, Any] = {"controller.name": spec.controller, **tuned}
    header = (
        f"# Tuned by `seatctl tune` from {source.name}: "
        + ", ".join(f"{k}={v:.6g}" for k, v in tuned.items())
        + "\n"
    )
    if note:
        header += "".join(f"# {line}\n" for line in note.splitlines())

    def check(written: Path) -> None:
        back = flatten(load_config(written))
        for k, v in values.items():
            if back[k] != v and not (
                isinstance(v, float) and math.isclose(back[k], v, rel_tol=1e-12)
            ):
                raise SeatctlError(f"{path}: {k} reads back as {back[k]!r}, not {v!r}")

    return edit_yaml_file(
        source, values, target=path, header=header, added_comment="set by seatctl tune", check=check
    )


def write_tune_report(spec: TuneSpec, result: TuneResult, path: Path, executor_text: str) -> Path:
    """Markdown: gains, training objective, held-out means per class beside the baselines."""
    from seatctl.studies.campaign.report import _table, fmt

    h = result.heldout
    key = h["metric"]
    lines = [
        f"# Tune `{spec.name}` ({spec.controller})",
        "",
        f"{result.evaluations} objective evaluations over {result.generations} "
        f"generation(s), {len(spec.train.scenarios())} training scenarios each, in "
        f"{result.elapsed_s:.0f} s on {executor_text}.",
        "",
        "Objective: "
        + " + ".join(f"{w:g}·mean({m})" for m, w in spec.objective)
        + (" (each scenario divided by the defaults' value)" if spec.normalise else ""),
        "",
        "## Gains",
        "",
    ]
    lines += _table(
        ["gain", "default", "tuned", "search range"],
        [
            (
                f"`{g.key}`",
                result.defaults[g.key],
                result.tuned[g.key],
                f"{g.low:g} to {g.high:g}" + (" (log)" if g.log else ""),
            )
            for g in spec.gains
        ],
    )
    lines += [
        "",
        f"Training objective: default {fmt(result.train_default)}, tuned "
        f"{fmt(result.train_tuned)}.",
        "",
        f"## Held-out scenarios: mean {key}",
        "",
    ]
    rows = []
    for cls, e in sorted(h["classes"].items()):
        rows.append(
            (
                cls,
                e["default"].get(key),
                e["tuned"].get(key),
                e["best_current_a"],
                e["best_current"].get(key),
            )
        )
    o = h["overall"]
    rows.append(
        (
            "**all**",
            o["default"].get(key),
            o["tuned"].get(key),
            o["best_current_a"],
            o["best_current"].get(key),
        )
    )
    lines += _table(
        ["class", "default gains", "tuned gains", "best constant current [A]", "its " + key], rows
    )
    if "best_current_per_class_mean" in o:
        lines += [
            "",
            f"Mean over classes: default {fmt(o['default_class_mean'])}, tuned "
            f"{fmt(o['tuned_class_mean'])}, best constant current chosen per class "
            f"{fmt(o['best_current_per_class_mean'])}.",
        ]
    lines += ["", "## Held-out, every kept metric (all scenarios)", ""]
    metrics = list(o["default"])
    variants = [("default", o["default"]), ("tuned", o["tuned"])]
    variants += [(f"passive {c} A", v) for c, v in o["passive"].items()]
    lines += _table(["variant", *metrics], [(n, *[v[m] for m in metrics]) for n, v in variants])
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path
