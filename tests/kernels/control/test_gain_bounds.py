"""Every gain the config accepts keeps the simulated loop finite: no ``nonfinite`` trip.

Before the gains had upper bounds, ``controller.k1=1e308`` was accepted and tripped
``nonfinite`` at run time; rates too fast for the integrators' steps (``controller.d1``,
``plant.damper.alpha3``, ``plant.current_lag_s``, ``runtime.period_s``) did the same or
quietly produced garbage. A config is now either refused, naming the key, or it runs.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from seatctl.config import (
    Config,
    ControllerConfig,
    DamperConfig,
    EstimatorConfig,
    PlantConfig,
    SensorsConfig,
    SpringConfig,
    load_config,
)
from seatctl.config.controllers import CONTROLLERS
from seatctl.errors import ConfigError
from seatctl.kernels.simulation import simulate_trace

#: Sections whose numeric keys are drawn, by dotted prefix.
SECTIONS: dict[str, type] = {
    "controller": ControllerConfig,
    "estimator": EstimatorConfig,
    "plant": PlantConfig,
    "plant.damper": DamperConfig,
    "plant.spring": SpringConfig,
    "sensors": SensorsConfig,
}

#: Channels of the trace that must stay finite (the others carry NaN on purpose: none).
FINITE_CHANNELS = ("acc_seat", "rel_disp", "i_cmd", "i_actual", "force_desired", "est_x")


def _numeric_fields() -> list[tuple[str, Any, dict[str, Any]]]:
    out = []
    for prefix, cls in SECTIONS.items():
        hints = typing.get_type_hints(cls)
        for f in dataclasses.fields(cls):
            if hints[f.name] in (int, float) and f.name != "seed":
                out.append((f"{prefix}.{f.name}", hints[f.name], dict(f.metadata)))
    return out


FIELDS = _numeric_fields()


def _value(draw: st.DrawFn, kind: type, meta: dict[str, Any], default: float) -> float:
    lo, hi = meta["lo"], meta["hi"]
    assert hi is not None, "every drawn key has an upper bound"
    lo = -hi if lo is None else lo
    if kind is int:
        return draw(st.integers(int(lo), int(hi)))
    where = draw(st.sampled_from(["low end", "high end", "inside", "log"]))
    if where == "low end":
        value = lo
    elif where == "high end":
        value = hi
    elif where == "log" and lo >= 0.0:
        low = max(lo, hi * 1e-9)
        value = math.exp(draw(st.floats(math.log(low), math.log(hi))))
    else:
        value = draw(st.floats(lo, hi))
    if meta["lo_open"] and value <= lo:
        value = default
    return value


@st.composite
def _overrides(draw: st.DrawFn) -> list[str]:
    base = load_config()
    out = [f"controller.name={draw(st.sampled_from(CONTROLLERS))}"]
    out.append(f"excitation.name={draw(st.sampled_from(['harmonic', 'bump', 'em3', 'sweep']))}")
    # A handful of keys away from their defaults at once: more would be refused
    # together (mass bounds, back-off order) far more often than not.
    chosen = draw(
        st.lists(st.sampled_from(FIELDS), min_size=1, max_size=6, unique_by=lambda f: f[0])
    )
    for key, kind, meta in chosen:
        default = _lookup(base, key)
        out.append(f"{key}={_value(draw, kind, meta, default)!r}")
    return out


def _lookup(config: Config, key: str) -> Any:
    value: Any = config
    for part in key.split("."):
        value = getattr(value, part)
    return value


def test_every_drawn_key_has_an_upper_bound() -> None:
    missing = [key for key, _, meta in FIELDS if meta["hi"] is None]
    assert missing == []


def _check_finite(overrides: list[str]) -> None:
    try:
        config = load_config(None, [*overrides, "excitation.duration_s=1.5"])
    except ConfigError:
        assume(False)  # refused, naming the key: that is the other half of the law
        return
    trace = simulate_trace(config)
    assert trace.watchdog_trips["nonfinite"] == 0, overrides
    for name in FINITE_CHANNELS:
        assert np.all(np.isfinite(trace.channel(name))), (name, overrides)


_SETTINGS: dict[str, Any] = {
    "deadline": None,
    "suppress_health_check": [HealthCheck.filter_too_much, HealthCheck.too_slow],
}


@settings(max_examples=25, **_SETTINGS)
@given(_overrides())
def test_accepted_gains_keep_every_controller_finite(overrides: list[str]) -> None:
    _check_finite(overrides)


@pytest.mark.slow
@settings(max_examples=400, **_SETTINGS)
@given(_overrides())
def test_accepted_gains_keep_every_controller_finite_many(overrides: list[str]) -> None:
    _check_finite(overrides)


@pytest.mark.parametrize(
    ("override", "key"),
    [
        ("controller.k1=1e308", "controller.k1"),  # issue 12: accepted, tripped nonfinite
        ("controller.k2=1e5", "controller.k2"),
        ("controller.k2=2000", "controller.k2"),  # above 1 / period_s
        ("controller.r=100", "controller.r"),
        ("controller.d1=5000", "controller"),  # the reference model's RK4 step
        ("controller.eps20_hz=1000", "controller.eps20_hz"),
        ("controller.backoff_end_hz=600", "controller.backoff_end_hz"),  # above Nyquist
        ("plant.damper.alpha3=2000", "plant.substeps"),  # the plant's RK4 step
        ("plant.damper.b2=1e300", "plant.damper.b2"),
        ("plant.current_lag_s=0.00001", "plant.substeps"),
        ("plant.spring.k1_n_m=1e9", "plant.spring.k1_n_m"),
        ("plant.spring.k2_n_m2=-1e8", "plant.spring"),  # negative stiffness in the stroke
        ("runtime.period_s=0.02", "controller"),
    ],
)
def test_gains_that_would_diverge_are_refused_naming_the_key(override: str, key: str) -> None:
    with pytest.raises(ConfigError) as info:
        load_config(None, [override])
    assert info.value.key == key, str(info.value)


@pytest.mark.parametrize("name", ["paper.yaml", "rig-udp.yaml", "rig-can.yaml", "rig-serial.yaml"])
def test_shipped_configs_and_the_paper_gains_are_accepted(name: str) -> None:
    from seatctl.config import packaged_file

    load_config(packaged_file(name))
    load_config(None, ["controller.k1=10", "controller.k2=10", "controller.eps10_hz=1.0",
                       "controller.tau_c_s=0.04"])  # fmt: skip


def test_the_tune_example_search_box_is_accepted() -> None:
    # Every corner of configs/tune-example.yaml's ranges.
    corners = {
        "controller.k1": (1.0, 200.0),
        "controller.k2": (1.0, 200.0),
        "controller.r": (1e-5, 0.1),
        "controller.eps10_hz": (0.2, 4.0),
        "controller.eps20_hz": (0.5, 8.0),
        "controller.tau_c_s": (0.0, 0.2),
        "controller.release_rate_a_s": (2.0, 200.0),
    }
    for high in (False, True):
        load_config(None, [f"{k}={v[int(high)]}" for k, v in corners.items()])
