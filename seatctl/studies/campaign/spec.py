"""Campaign and tune specs: parse the YAML, validate everything, expand into runs.

Everything a spec can get wrong is found here, before a single simulation starts: an
unknown top-level key or axis, an empty grid, a bad value specification, an override key
the config schema does not know (each value is dry-run through
:func:`seatctl.config.with_overrides`), an unknown controller or metric. Each problem is a
:class:`SpecError` naming the spec key, which the command line turns into exit code 2.

A scenario set is the Cartesian product of its *grid* axes crossed with ``samples``
draws of its *random* axes (seeded, so the same spec always expands to the same runs).
A campaign crosses its scenarios with its controllers.

Spec example (see ``configs/campaign-example.yaml``)::

    config: null                  # base config; null = the packaged paper.yaml
    set: {excitation.duration_s: 8.0}
    controllers: [passive, abcc, {name: passive, label: passive-2A,
                                  set: {controller.passive_current_a: 2.0}}]
    axes:
      excitation: [em1, em3, em5]
      seed: {range: [1, 4]}
      mass: [50, 80, 110]
      set: {plant.delay_s: {uniform: [0.02, 0.06]}}
    samples: 2
    metrics: [fw_rms, vdv, rms_rd]
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from seatctl.config import Config, flatten, load_config, with_overrides
from seatctl.config.controllers import CONTROLLERS
from seatctl.errors import ConfigError, InputFileError, UsageError
from seatctl.metrics.summary import METRIC_KEYS, Metrics

#: Named axes and the config key each one sets; ``set`` takes dotted keys directly.
AXIS_KEYS: dict[str, str] = {
    "excitation": "excitation.name",
    "seed": "excitation.seed",
    "mass": "plant.mass_kg",
}

#: Every metric a run can keep (the fields of :class:`seatctl.metrics.summary.Metrics`).
METRIC_NAMES: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(Metrics))

#: Value specifications that give a fixed list of values.
GRID_KINDS = ("values", "range", "linspace")
#: Value specifications drawn at random (``samples`` draws per scenario set).
RANDOM_KINDS = ("uniform", "loguniform", "normal", "randint", "choice")

#: Columns every result row has besides its inputs and metrics.
ROW_ID = "run_id"
ROW_CONTROLLER = "controller"
ROW_TRIPS = "watchdog_trips"
ROW_ERROR = "error"


class SpecError(UsageError):
    """A campaign or tune spec is malformed; names the spec key and what is allowed.

    Parameters
    ----------
    key
        Dotted path inside the spec (``axes.set.plant.delay_s``).
    problem
        What is wrong.
    allowed
        What would have been accepted.
    """

    def __init__(self, key: str, problem: str, allowed: str | Sequence[str] | None = None) -> None:
        self.key = key
        self.problem = problem
        self.allowed = (
            allowed if allowed is None or isinstance(allowed, str) else (", ".join(allowed))
        )
        message = f"spec key '{key}': {problem}"
        if self.allowed:
            message += f" (allowed: {self.allowed})"
        super().__init__(message)


# --------------------------------------------------------------------------- values


def _plain(value: Any) -> Any:
    """A numpy scalar as the Python scalar YAML, JSON and Parquet agree on."""
    if isinstance(value, np.generic):
        return value.item()
    return value


def _number(key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise SpecError(key, f"expected a finite number, got {value!r}")
    return float(value)


def _pair(key: str, raw: Any) -> tuple[float, float]:
    if not isinstance(raw, list) or len(raw) != 2:
        raise SpecError(key, f"expected [low, high], got {raw!r}")
    return _number(f"{key}[0]", raw[0]), _number(f"{key}[1]", raw[1])


@dataclass(frozen=True, slots=True)
class Axis:
    """One scenario axis: a config key and either grid values or a random distribution.

    Attributes
    ----------
    name
        Spec name (``excitation``, ``seed``, ``mass`` or the dotted key under ``set``).
    key
        Config key the axis sets.
    values
        Grid values (empty for a random axis).
    random
        ``(kind, parameters)`` of a random axis, ``None`` for a grid axis.
    """

    name: str
    key: str
    values: tuple[Any, ...] = ()
    random: tuple[str, tuple[Any, ...]] | None = None

    @property
    def is_random(self) -> bool:
        """Drawn at random rather than enumerated."""
        return self.random is not None

    def draw(self, rng: np.random.Generator, n: int) -> list[Any]:
        """``n`` draws of a random axis from ``rng`` (numpy ``Generator``)."""
        assert self.random is not None
        kind, p = self.random
        if kind == "uniform":
            out: Any = rng.uniform(p[0], p[1], n)
        elif kind == "loguniform":
            out = np.exp(rng.uniform(math.log(p[0]), math.log(p[1]), n))
        elif kind == "normal":
            out = rng.normal(p[0], p[1], n)
        elif kind == "randint":
            out = rng.integers(int(p[0]), int(p[1]), n, endpoint=True)
        else:  # choice
            out = [p[i] for i in rng.integers(0, len(p), n)]
        return [_plain(v) for v in out]


def parse_axis(key: str, name: str, config_key: str, raw: Any) -> Axis:
    """Parse one axis value specification (a list, a scalar or a one-key mapping).

    Parameters
    ----------
    key
        Spec path of the axis, for messages.
    name
        Axis name.
    config_key
        Config key it sets.
    raw
        ``[v, ...]``, a scalar, ``{values: [...]}``, ``{range: [start, stop(, step)]}``
        (integers, stop exclusive), ``{linspace: [a, b, n]}``, ``{uniform: [lo, hi]}``,
        ``{loguniform: [lo, hi]}``, ``{normal: [mean, sd]}``, ``{randint: [lo, hi]}``
        (inclusive) or ``{choice: [...]}``.
    """
    if isinstance(raw, list):
        raw = {"values": raw}
    elif not isinstance(raw, Mapping):
        raw = {"values": [raw]}
    if len(raw) != 1:
        raise SpecError(
            key, f"expected one value specification, got {sorted(raw)}", GRID_KINDS + RANDOM_KINDS
        )
    kind, params = next(iter(raw.items()))
    where = f"{key}.{kind}"
    if kind == "values":
        if not isinstance(params, list):
            raise SpecError(where, f"expected a list, got {params!r}")
        if not params:
            raise SpecError(where, "empty grid: an axis needs at least one value")
        if any(isinstance(v, (list, dict)) or v is None for v in params):
            raise SpecError(where, "grid values must be scalars")
        return Axis(name, config_key, values=tuple(params))
    if kind == "range":
        if (
            not isinstance(params, list)
            or len(params) not in (2, 3)
            or any(isinstance(v, bool) or not isinstance(v, int) for v in params)
        ):
            raise SpecError(
                where, f"expected integers [start, stop] or [start, stop, step], got {params!r}"
            )
        if len(params) == 3 and params[2] == 0:
            raise SpecError(where, "step must not be 0")
        values = tuple(range(*params))
        if not values:
            raise SpecError(where, f"empty grid: range{tuple(params)} has no values")
        return Axis(name, config_key, values=values)
    if kind == "linspace":
        if not isinstance(params, list) or len(params) != 3:
            raise SpecError(where, f"expected [start, stop, count], got {params!r}")
        a, b = _number(f"{where}[0]", params[0]), _number(f"{where}[1]", params[1])
        count = params[2]
        if isinstance(count, bool) or not isinstance(count, int) or count < 1:
            raise SpecError(
                f"{where}[2]", f"empty grid: count must be an integer >= 1, got {count!r}"
            )
        return Axis(name, config_key, values=tuple(_plain(v) for v in np.linspace(a, b, count)))
    if kind in ("uniform", "loguniform", "normal", "randint"):
        lo, hi = _pair(where, params)
        if kind in ("uniform", "randint") and not lo <= hi:
            raise SpecError(where, f"low {lo:g} is above high {hi:g}")
        if kind == "loguniform" and not 0 < lo <= hi:
            raise SpecError(where, "needs 0 < low <= high")
        if kind == "normal" and hi < 0:
            raise SpecError(where, "standard deviation must be >= 0")
        if kind == "randint" and not (lo.is_integer() and hi.is_integer()):
            raise SpecError(where, "randint bounds must be integers")
        return Axis(name, config_key, random=(kind, (lo, hi)))
    if kind == "choice":
        if not isinstance(params, list) or not params:
            raise SpecError(where, "empty grid: choice needs at least one value")
        return Axis(name, config_key, random=(kind, tuple(params)))
    raise SpecError(key, f"unknown value specification '{kind}'", GRID_KINDS + RANDOM_KINDS)


# --------------------------------------------------------------------------- scenarios


def _coerce_like(base: Mapping[str, Any], key: str, value: Any) -> Any:
    # A stable id and a typed column need 80 and 80.0 to be the same input: take the
    # schema's type from the base config (with_overrides has accepted the value already).
    ref = base.get(key)
    if isinstance(ref, float) and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return value


def dry_run(config: Config, overrides: Mapping[str, Any], where: str) -> Config:
    """Validate ``overrides`` on ``config`` through the config schema (no simulation).

    Raises
    ------
    SpecError
        Naming the spec key ``where`` and the config's own complaint.
    """
    try:
        return with_overrides(config, dict(overrides))
    except ConfigError as exc:
        raise SpecError(where, str(exc)) from exc


@dataclass(frozen=True, slots=True)
class ScenarioSet:
    """Axes crossed into scenarios; each scenario is a ``{config key: value}`` mapping.

    Attributes
    ----------
    axes
        In spec order; grid axes form a Cartesian product.
    samples
        Draws of the random axes (crossed with the grid); 1 when there are none.
    sample_seed
        Seed of the draws, so a spec always expands to the same scenarios.
    """

    axes: tuple[Axis, ...]
    samples: int = 1
    sample_seed: int = 0

    @property
    def keys(self) -> tuple[str, ...]:
        """Config keys the axes set, in spec order."""
        return tuple(a.key for a in self.axes)

    def scenarios(self) -> list[dict[str, Any]]:
        """Every scenario, grid-major, then sample index."""
        rng = np.random.default_rng(self.sample_seed)
        random_axes = [a for a in self.axes if a.is_random]
        draws = {a.key: a.draw(rng, self.samples) for a in random_axes}
        grid_axes = [a for a in self.axes if not a.is_random]
        out: list[dict[str, Any]] = []
        for combo in itertools.product(*(a.values for a in grid_axes)):
            for i in range(self.samples if random_axes else 1):
                scenario: dict[str, Any] = {}
                grid = dict(zip((a.key for a in grid_axes), combo, strict=True))
                for a in self.axes:  # spec order, whatever kind
                    scenario[a.key] = grid[a.key] if not a.is_random else draws[a.key][i]
                out.append(scenario)
        return out

    def validate(self, config: Config, where: str) -> None:
        """Dry-run every axis value, and the first full scenario, on ``config``."""
        rng = np.random.default_rng(self.sample_seed)
        for a in self.axes:
            values = a.draw(rng, self.samples) if a.is_random else list(a.values)
            for value in dict.fromkeys(values):
                path = a.name if a.name in AXIS_KEYS else f"set.{a.name}"
                dry_run(config, {a.key: value}, f"{where}.{path}")
        first = self.scenarios()[:1]
        if first:
            dry_run(config, first[0], where)


def parse_scenarios(raw: Any, where: str, samples: Any = None, sample_seed: Any = 0) -> ScenarioSet:
    """Parse an ``axes`` mapping (``excitation``, ``seed``, ``mass``, ``set``)."""
    if raw is None:
        raw = {}
    if not isinstance(raw, Mapping):
        raise SpecError(where, f"expected a mapping of axes, got {raw!r}", (*AXIS_KEYS, "set"))
    axes: list[Axis] = []
    for name, value in raw.items():
        if name == "set":
            if not isinstance(value, Mapping) or not value:
                raise SpecError(
                    f"{where}.set",
                    "expected a mapping of dotted config keys to value specifications",
                    "plant.delay_s: [0.02, 0.04]",
                )
            for key, spec in value.items():
                axes.append(parse_axis(f"{where}.set.{key}", str(key), str(key), spec))
        elif name in AXIS_KEYS:
            axes.append(parse_axis(f"{where}.{name}", name, AXIS_KEYS[name], value))
        else:
            raise SpecError(f"{where}.{name}", "unknown axis", (*AXIS_KEYS, "set"))
    keys = [a.key for a in axes]
    for key in keys:
        if keys.count(key) > 1:
            raise SpecError(where, f"config key '{key}' is set by two axes")
    has_random = any(a.is_random for a in axes)
    if samples is None:
        if has_random:
            raise SpecError("samples", "random axes need a number of samples", ">= 1")
        n = 1
    else:
        if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
            raise SpecError("samples", f"expected an integer >= 1, got {samples!r}")
        if not has_random:
            raise SpecError("samples", "given but no axis is random", RANDOM_KINDS)
        n = samples
    if isinstance(sample_seed, bool) or not isinstance(sample_seed, int) or sample_seed < 0:
        raise SpecError("sample_seed", f"expected an integer >= 0, got {sample_seed!r}")
    return ScenarioSet(tuple(axes), n, sample_seed)


# --------------------------------------------------------------------------- runs


@dataclass(frozen=True, slots=True)
class ControllerVariant:
    """A controller as a campaign column: a label, a ``controller.name`` and overrides."""

    label: str
    name: str
    overrides: tuple[tuple[str, Any], ...] = ()


@dataclass(frozen=True, slots=True)
class Run:
    """One simulation: its id, controller label and every override that defines it."""

    run_id: str
    controller: str
    overrides: tuple[tuple[str, Any], ...]


def config_digest(config: Config) -> str:
    """Stable hash of a whole resolved config (every key, canonical JSON)."""
    text = json.dumps(flatten(config), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def run_id(base_digest: str, controller: str, overrides: Mapping[str, Any]) -> str:
    """Stable id of a run: a hash of the base config, the label and the overrides.

    The same inputs give the same id in every process and on every machine, so a
    resumed campaign recognises its finished rows whatever order they arrived in.
    """
    payload = {
        "base": base_digest,
        "controller": controller,
        "overrides": sorted((k, v) for k, v in overrides.items()),
    }
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def _parse_set(raw: Any, where: str) -> dict[str, Any]:
    if raw is None:
        return {}
    if not isinstance(raw, Mapping):
        raise SpecError(
            where,
            f"expected a mapping of dotted config keys, got {raw!r}",
            "excitation.duration_s: 8.0",
        )
    for key, value in raw.items():
        if isinstance(value, (list, dict)):
            raise SpecError(
                f"{where}.{key}", "a fixed override takes one value (put value lists under axes)"
            )
    return {str(k): v for k, v in raw.items()}


def _parse_controllers(raw: Any, where: str) -> list[ControllerVariant]:
    if isinstance(raw, str):
        raw = [raw]
    if not isinstance(raw, list) or not raw:
        raise SpecError(where, "expected a non-empty list of controllers", CONTROLLERS)
    out: list[ControllerVariant] = []
    for i, item in enumerate(raw):
        key = f"{where}[{i}]"
        if isinstance(item, str):
            item = {"name": item}
        if not isinstance(item, Mapping):
            raise SpecError(key, f"expected a name or a mapping, got {item!r}", CONTROLLERS)
        unknown = set(item) - {"name", "label", "set"}
        if unknown:
            raise SpecError(f"{key}.{sorted(unknown)[0]}", "unknown key", ("name", "label", "set"))
        name = item.get("name")
        if name not in CONTROLLERS:
            raise SpecError(f"{key}.name", f"unknown controller {name!r}", CONTROLLERS)
        label = str(item.get("label", name))
        overrides = _parse_set(item.get("set"), f"{key}.set")
        if "controller.name" in overrides:
            raise SpecError(f"{key}.set.controller.name", "give the controller as 'name'")
        out.append(ControllerVariant(label, str(name), tuple(overrides.items())))
    labels = [v.label for v in out]
    for label in labels:
        if labels.count(label) > 1:
            raise SpecError(where, f"two controllers are labelled '{label}'; give each a label")
    return out


def _parse_metrics(raw: Any, where: str = "metrics") -> tuple[str, ...]:
    if raw is None:
        return METRIC_KEYS
    if isinstance(raw, str):
        raw = [raw]
    if not isinstance(raw, list) or not raw:
        raise SpecError(where, "expected a non-empty list of metric names", METRIC_NAMES)
    for name in raw:
        if name not in METRIC_NAMES:
            raise SpecError(where, f"unknown metric {name!r}", METRIC_NAMES)
    return tuple(dict.fromkeys(raw))


def _base_config(raw: Any, spec_dir: Path) -> tuple[Config, str | None]:
    if raw is None:
        return load_config(None), None
    if not isinstance(raw, str):
        raise SpecError("config", f"expected a path to a YAML config, got {raw!r}")
    path = Path(raw)
    if not path.is_absolute():
        path = spec_dir / path
    try:
        return load_config(path), str(path)
    except ConfigError as exc:
        raise SpecError("config", str(exc)) from exc


def _check_keys(raw: Mapping[str, Any], allowed: Sequence[str], where: str = "") -> None:
    for key in raw:
        if key not in allowed:
            raise SpecError(f"{where}{key}", "unknown key", allowed)


@dataclass(frozen=True, slots=True)
class CampaignSpec:
    """A validated campaign: base config, fixed overrides, controllers, axes, metrics.

    Attributes
    ----------
    name
        Title for the report.
    config
        Base configuration (the spec's ``config`` file, or the packaged default).
    config_path
        Where it came from (``None``: packaged default).
    fixed
        Overrides applied to every run (``set``).
    controllers
        Controller variants, crossed with every scenario.
    scenarios
        The scenario axes.
    metrics
        Metric names kept in each row.
    """

    name: str
    config: Config
    config_path: str | None
    fixed: tuple[tuple[str, Any], ...]
    controllers: tuple[ControllerVariant, ...]
    scenarios: ScenarioSet
    metrics: tuple[str, ...]

    @property
    def input_keys(self) -> tuple[str, ...]:
        """Config keys that appear as input columns (every key any run overrides)."""
        keys: dict[str, None] = {"controller.name": None}
        keys.update(dict.fromkeys(k for k, _ in self.fixed))
        for v in self.controllers:
            keys.update(dict.fromkeys(k for k, _ in v.overrides))
        keys.update(dict.fromkeys(self.scenarios.keys))
        return tuple(keys)

    @property
    def axis_keys(self) -> tuple[str, ...]:
        """Config keys of the scenario axes (what the report's sensitivity is about)."""
        return self.scenarios.keys

    def runs(self) -> list[Run]:
        """Every run, scenario-major with the controllers innermost.

        Controllers innermost means a partial campaign already compares every
        controller on the same scenarios.
        """
        base = flatten(self.config)
        digest = config_digest(self.config)
        out: list[Run] = []
        for scenario in self.scenarios.scenarios():
            for v in self.controllers:
                merged: dict[str, Any] = dict(self.fixed)
                merged["controller.name"] = v.name
                merged.update(v.overrides)
                merged.update(scenario)
                merged = {k: _coerce_like(base, k, val) for k, val in merged.items()}
                out.append(Run(run_id(digest, v.label, merged), v.label, tuple(merged.items())))
        return out

    def input_values(self, run: Run) -> dict[str, Any]:
        """Every input column's value for ``run`` (the base config's where not overridden)."""
        base = flatten(self.config)
        given = dict(run.overrides)
        return {k: given.get(k, base.get(k)) for k in self.input_keys}


def _read_spec(path: Path) -> dict[str, Any]:
    import yaml

    from seatctl.config.strict_yaml import DuplicateKeyError, MergeKeyError, parse_yaml
    from seatctl.io.textfile import MAX_YAML_BYTES, read_user_text

    try:
        text = read_user_text(path, max_bytes=MAX_YAML_BYTES, what="a YAML spec")
    except InputFileError as exc:
        raise UsageError(f"{path}: cannot read the spec: {exc.problem}") from exc
    try:
        data = parse_yaml(text, str(path))
    except (DuplicateKeyError, MergeKeyError) as exc:
        raise SpecError(exc.key_path, f"{exc.problem} in {path}") from exc
    except yaml.YAMLError as exc:
        raise UsageError(f"{path}: not valid YAML: {exc}") from exc
    if not isinstance(data, dict):
        raise UsageError(f"{path}: a spec must be a mapping at the top level")
    return data


CAMPAIGN_KEYS = (
    "name",
    "config",
    "set",
    "controllers",
    "axes",
    "samples",
    "sample_seed",
    "metrics",
)


def parse_campaign(
    raw: Mapping[str, Any], spec_dir: Path = Path("."), default_name: str = "campaign"
) -> CampaignSpec:
    """Validate a campaign spec mapping (see the module docstring) without running it.

    Raises
    ------
    SpecError
        On the first problem, naming its key.
    """
    _check_keys(raw, CAMPAIGN_KEYS)
    config, config_path = _base_config(raw.get("config"), spec_dir)
    fixed = _parse_set(raw.get("set"), "set")
    for key in fixed:
        if key == "controller.name":
            raise SpecError("set.controller.name", "name controllers under 'controllers'")
    base = dry_run(config, fixed, "set")
    controllers = _parse_controllers(raw.get("controllers"), "controllers")
    scenarios = parse_scenarios(
        raw.get("axes"), "axes", raw.get("samples"), raw.get("sample_seed", 0)
    )
    if "controller.name" in scenarios.keys:
        raise SpecError("axes.set.controller.name", "name controllers under 'controllers'")
    for i, v in enumerate(controllers):
        variant = dry_run(
            base, {"controller.name": v.name, **dict(v.overrides)}, f"controllers[{i}]"
        )
        scenarios.validate(variant, "axes")
    metrics = _parse_metrics(raw.get("metrics"))
    name = raw.get("name", default_name)
    spec = CampaignSpec(
        str(name), config, config_path, tuple(fixed.items()), tuple(controllers), scenarios, metrics
    )
    runs = spec.runs()
    ids = {r.run_id for r in runs}
    if len(ids) != len(runs):
        raise SpecError("axes", "two runs have the same inputs (a repeated grid value?)")
    return spec


# --------------------------------------------------------------------------- tune


@dataclass(frozen=True, slots=True)
class Gain:
    """A searched gain: config key, bounds, and whether to search its logarithm."""

    key: str
    low: float
    high: float
    log: bool = False

    def to_search(self, value: float) -> float:
        """Config value → coordinate the optimiser moves."""
        return math.log(value) if self.log else value

    def from_search(self, x: float) -> float:
        """Optimiser coordinate → config value."""
        return math.exp(x) if self.log else x

    @property
    def bounds(self) -> tuple[float, float]:
        """Search-space bounds."""
        return (self.to_search(self.low), self.to_search(self.high))


@dataclass(frozen=True, slots=True)
class TuneSpec:
    """A validated tune spec.

    Attributes
    ----------
    name
        Title for the report.
    config, config_path
        Base configuration and its file (``None``: packaged default).
    fixed
        Overrides of every run (``set``), the controller's name among them.
    controller
        Controller whose gains are searched.
    gains
        The searched gains.
    objective
        Metric → weight; the objective is the weighted sum of the mean (normalised)
        metrics over the training set.
    normalise
        Divide each scenario's metric by the default gains' value on that scenario, so
        every scenario and metric weighs the same whatever its scale.
    train, heldout
        Scenario sets for the search and for the final comparison.
    passive_currents_a
        Constant currents evaluated on the held-out set as the semi-active baseline.
    popsize, maxiter, seed, tol, polish
        Differential-evolution settings (scipy names).
    """

    name: str
    config: Config
    config_path: str | None
    fixed: tuple[tuple[str, Any], ...]
    controller: str
    gains: tuple[Gain, ...]
    objective: tuple[tuple[str, float], ...]
    normalise: bool
    train: ScenarioSet
    heldout: ScenarioSet
    passive_currents_a: tuple[float, ...]
    popsize: int = 6
    maxiter: int = 8
    seed: int = 1
    tol: float = 0.01
    polish: bool = False

    @property
    def base(self) -> Config:
        """The base config with the fixed overrides and the controller applied."""
        return with_overrides(self.config, dict(self.fixed))


TUNE_KEYS = (
    "name",
    "config",
    "set",
    "controller",
    "gains",
    "objective",
    "normalise",
    "train",
    "heldout",
    "passive_currents_a",
    "search",
)
SEARCH_KEYS = ("popsize", "maxiter", "seed", "tol", "polish")


def _int_option(raw: Mapping[str, Any], key: str, default: int, lo: int) -> int:
    value = raw.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int) or value < lo:
        raise SpecError(f"search.{key}", f"expected an integer >= {lo}, got {value!r}")
    return value


def parse_tune(
    raw: Mapping[str, Any], spec_dir: Path = Path("."), default_name: str = "tune"
) -> TuneSpec:
    """Validate a tune spec mapping (see ``configs/tune-example.yaml``).

    Raises
    ------
    SpecError
        On the first problem, naming its key.
    """
    _check_keys(raw, TUNE_KEYS)
    config, config_path = _base_config(raw.get("config"), spec_dir)
    controller = raw.get("controller", "abcc")
    if controller not in CONTROLLERS:
        raise SpecError("controller", f"unknown controller {controller!r}", CONTROLLERS)
    fixed = _parse_set(raw.get("set"), "set")
    fixed["controller.name"] = controller
    base = dry_run(config, fixed, "set")
    gains_raw = raw.get("gains")
    if not isinstance(gains_raw, Mapping) or not gains_raw:
        raise SpecError(
            "gains",
            "expected a mapping of config keys to [low, high] or {low, high, log}",
            "controller.k1: {low: 1, high: 100, log: true}",
        )
    gains: list[Gain] = []
    for key, g in gains_raw.items():
        where = f"gains.{key}"
        if isinstance(g, list):
            g = {"low": g[0] if g else None, "high": g[1] if len(g) > 1 else None}
        if not isinstance(g, Mapping):
            raise SpecError(where, f"expected [low, high] or a mapping, got {g!r}")
        _check_keys(g, ("low", "high", "log"), f"{where}.")
        low, high = _pair(where, [g.get("low"), g.get("high")])
        if not low < high:
            raise SpecError(where, f"low {low:g} must be below high {high:g}")
        log = bool(g.get("log", False))
        if log and low <= 0:
            raise SpecError(where, "a log-scaled gain needs low > 0")
        if key == "controller.name":
            raise SpecError(where, "the controller is not a gain")
        for bound in (low, high):
            dry_run(base, {str(key): bound}, where)
        gains.append(Gain(str(key), low, high, log))
    objective_raw = raw.get("objective", {"fw_rms": 1.0})
    if not isinstance(objective_raw, Mapping) or not objective_raw:
        raise SpecError("objective", "expected a mapping metric: weight", "fw_rms: 1.0")
    objective: list[tuple[str, float]] = []
    for metric, weight in objective_raw.items():
        if metric not in METRIC_NAMES:
            raise SpecError("objective", f"unknown metric {metric!r}", METRIC_NAMES)
        objective.append((str(metric), _number(f"objective.{metric}", weight)))
    normalise = raw.get("normalise", True)
    if not isinstance(normalise, bool):
        raise SpecError("normalise", f"expected true or false, got {normalise!r}")
    sets: dict[str, ScenarioSet] = {}
    for part in ("train", "heldout"):
        block = raw.get(part)
        if not isinstance(block, Mapping):
            raise SpecError(
                part,
                "expected a mapping with 'axes' (and 'samples')",
                ("axes", "samples", "sample_seed"),
            )
        _check_keys(block, ("axes", "samples", "sample_seed"), f"{part}.")
        if not block.get("axes"):
            raise SpecError(f"{part}.axes", "empty scenario set", (*AXIS_KEYS, "set"))
        sets[part] = parse_scenarios(
            block.get("axes"), f"{part}.axes", block.get("samples"), block.get("sample_seed", 0)
        )
        if any(k.split(".")[0] == "controller" for k in sets[part].keys):
            raise SpecError(f"{part}.axes", "scenario axes must not set controller keys")
        sets[part].validate(base, f"{part}.axes")
    currents_axis = parse_axis(
        "passive_currents_a",
        "current",
        "controller.passive_current_a",
        raw.get("passive_currents_a", {"linspace": [0.0, 2.0, 9]}),
    )
    if currents_axis.is_random:
        raise SpecError("passive_currents_a", "expected grid values", GRID_KINDS)
    for current in currents_axis.values:
        dry_run(
            base,
            {"controller.name": "passive", "controller.passive_current_a": current},
            "passive_currents_a",
        )
    search = raw.get("search", {}) or {}
    if not isinstance(search, Mapping):
        raise SpecError("search", f"expected a mapping, got {search!r}", SEARCH_KEYS)
    _check_keys(search, SEARCH_KEYS, "search.")
    tol = _number("search.tol", search.get("tol", 0.01))
    return TuneSpec(
        name=str(raw.get("name", default_name)),
        config=config,
        config_path=config_path,
        fixed=tuple(fixed.items()),
        controller=str(controller),
        gains=tuple(gains),
        objective=tuple(objective),
        normalise=normalise,
        train=sets["train"],
        heldout=sets["heldout"],
        passive_currents_a=tuple(float(c) for c in currents_axis.values),
        popsize=_int_option(search, "popsize", 6, 1),
        maxiter=_int_option(search, "maxiter", 8, 0),
        seed=_int_option(search, "seed", 1, 0),
        tol=tol,
        polish=bool(search.get("polish", False)),
    )


def load_spec(path: str | Path, kind: str = "campaign") -> CampaignSpec | TuneSpec:
    """Read and validate a campaign (``kind="campaign"``) or tune spec file."""
    p = Path(path)
    raw = _read_spec(p)
    if kind == "tune":
        return parse_tune(raw, p.parent, p.stem)
    return parse_campaign(raw, p.parent, p.stem)
