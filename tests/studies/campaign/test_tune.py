"""Gain tuning: the objective, the YAML rewrite, and a tiny tune end to end."""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import yaml

from seatctl.cli import main
from seatctl.config import default_config_path, flatten, load_config, with_overrides
from seatctl.config.yaml_edit import edit_yaml_text
from seatctl.kernels.simulation import simulate
from seatctl.studies.campaign.spec import parse_tune
from seatctl.studies.campaign.tune import GainObjective


def tiny_tune(**changes: Any) -> dict[str, Any]:
    raw: dict[str, Any] = {
        "name": "tiny",
        "controller": "abcc",
        "set": {"excitation.duration_s": 3.0, "metrics.skip_s": 0.5},
        "gains": {
            "controller.k1": {"low": 1.0, "high": 100.0, "log": True},
            "controller.tau_c_s": {"low": 0.0, "high": 0.08},
        },
        "objective": {"fw_rms": 1.0},
        "train": {"axes": {"excitation": ["em3", "em5"], "mass": [60]}},
        "heldout": {"axes": {"excitation": ["em3", "em5"], "mass": [90], "seed": [7]}},
        "passive_currents_a": [0.0, 1.0, 2.0],
        "search": {"popsize": 3, "maxiter": 1, "seed": 2},
    }
    raw.update(changes)
    return raw


def test_objective_is_mean_fw_rms_over_training_scenarios() -> None:
    spec = parse_tune(tiny_tune())
    scenarios = tuple(tuple(s.items()) for s in spec.train.scenarios())
    objective = GainObjective(spec.base, ("controller.k1",), (True,), scenarios, (("fw_rms", 1.0),))
    k1 = 20.0
    expected = sum(
        simulate(with_overrides(spec.base, {**dict(s), "controller.k1": k1})).metrics.fw_rms
        for s in scenarios
    ) / len(scenarios)
    # exp(log(k1)) is k1 to a few ulps, and the closed loop is smooth in k1.
    assert objective([math.log(k1)]) == pytest.approx(expected, rel=1e-9)


def test_normalised_objective_of_the_references_is_the_weight_sum() -> None:
    spec = parse_tune(tiny_tune())
    scenarios = tuple(tuple(s.items()) for s in spec.train.scenarios())
    k1 = float(flatten(spec.base)["controller.k1"])
    refs = tuple(
        (
            ("fw_rms", simulate(with_overrides(spec.base, dict(s))).metrics.fw_rms),
            ("vdv", simulate(with_overrides(spec.base, dict(s))).metrics.vdv),
        )
        for s in scenarios
    )
    objective = GainObjective(
        spec.base, ("controller.k1",), (False,), scenarios, (("fw_rms", 2.0), ("vdv", 0.5)), refs
    )
    assert objective([k1]) == pytest.approx(2.5, rel=1e-12)


def test_yaml_rewrite_keeps_comments_and_finds_nested_keys() -> None:
    text = default_config_path().read_text()
    new = edit_yaml_text(text, {"controller.k1": 12.5, "plant.damper.k1": 400.0}, where="paper")
    assert new.count("\n") == text.count("\n")
    assert sum(line.lstrip().startswith("#") for line in new.splitlines()) == sum(
        line.lstrip().startswith("#") for line in text.splitlines()
    )
    data = yaml.safe_load(new)
    assert data["controller"]["k1"] == 12.5 and data["plant"]["damper"]["k1"] == 400.0
    assert data["controller"]["k2"] == yaml.safe_load(text)["controller"]["k2"]


def test_tiny_tune_end_to_end(write_spec: Callable[..., Path], tmp_path: Path) -> None:
    path = write_spec(tiny_tune(), "tiny")
    out = tmp_path / "tune"
    assert main(["tune", str(path), "--out", str(out), "--workers", "2"]) == 0
    result = json.loads((out / "tune.json").read_text())
    assert result["train_tuned"] <= result["train_default"]
    assert result["evaluations"] >= 3 * 2
    tuned = load_config(out / "tuned.yaml")
    assert flatten(tuned)["controller.k1"] == result["tuned"]["controller.k1"]
    assert flatten(tuned)["controller.tau_c_s"] == result["tuned"]["controller.tau_c_s"]
    # Everything but the gains is the base config's.
    base = flatten(load_config(None))
    changed = {k for k, v in flatten(tuned).items() if base[k] != v}
    assert changed <= {"controller.k1", "controller.tau_c_s"}
    held = result["heldout"]
    assert set(held["classes"]) == {"em3", "em5"}
    for entry in held["classes"].values():
        assert entry["best_current_a"] in (0.0, 1.0, 2.0)
        best = entry["best_current"]["fw_rms"]
        assert all(best <= v["fw_rms"] for v in entry["passive"].values())
    assert (out / "tune-report.md").read_text().count("| em") == 2
    rows = (out / "heldout.csv").read_text().splitlines()
    assert len(rows) == 1 + 2 * (2 + 3)  # header + scenarios x (default, tuned, 3 currents)


@pytest.mark.slow
def test_example_tune_beats_the_default_gains_on_held_out_scenarios(tmp_path: Path) -> None:
    # Minutes on 2 cores; depends on the abcc law of the day, so it reports as it asserts.
    spec = Path(__file__).resolve().parents[3] / "configs" / "tune-example.yaml"
    out = tmp_path / "tune"
    assert main(["tune", str(spec), "--out", str(out)]) == 0
    overall = json.loads((out / "tune.json").read_text())["heldout"]["overall"]
    print(
        f"\nheld-out mean fw_rms: tuned {overall['tuned']['fw_rms']:.4f}, default "
        f"{overall['default']['fw_rms']:.4f}, best constant current "
        f"{overall['best_current_a']} A {overall['best_current']['fw_rms']:.4f}"
    )
    assert overall["tuned"]["fw_rms"] < overall["default"]["fw_rms"]
