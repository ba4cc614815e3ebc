"""Spec parsing and validation: every malformed spec is refused, naming the problem."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from campaign_helpers import small_spec

from seatctl.cli import main
from seatctl.config import load_config, with_overrides
from seatctl.studies.campaign.spec import SpecError, parse_campaign, parse_tune


def _error(raw: dict[str, Any]) -> SpecError:
    with pytest.raises(SpecError) as info:
        parse_campaign(raw)
    return info.value


def test_grid_expands_to_product_of_axes_times_controllers() -> None:
    spec = parse_campaign(small_spec())
    runs = spec.runs()
    assert len(runs) == 2 * 2 * 2 * 2
    # Controllers innermost: consecutive runs share a scenario.
    first, second = dict(runs[0].overrides), dict(runs[1].overrides)
    assert first["controller.name"] == "passive" and second["controller.name"] == "abcc"
    assert {k: v for k, v in first.items() if k != "controller.name"} == {
        k: v for k, v in second.items() if k != "controller.name"
    }


def test_run_ids_are_stable_and_ignore_int_float_spelling() -> None:
    a = parse_campaign(small_spec()).runs()
    b = parse_campaign(
        small_spec(axes={"excitation": ["em3", "em5"], "seed": [1, 2], "mass": [60.0, 100.0]})
    ).runs()
    assert [r.run_id for r in a] == [r.run_id for r in b]
    assert len({r.run_id for r in a}) == len(a)


def test_run_id_changes_with_any_input() -> None:
    a = parse_campaign(small_spec()).runs()
    b = parse_campaign(small_spec(set={"excitation.duration_s": 4.0, "metrics.skip_s": 0.5})).runs()
    assert not {r.run_id for r in a} & {r.run_id for r in b}


def test_random_axes_are_seeded_and_within_bounds() -> None:
    raw = small_spec(
        axes={
            "excitation": ["em3"],
            "set": {
                "plant.delay_s": {"uniform": [0.02, 0.06]},
                "controller.tau_c_s": {"choice": [0.02, 0.04]},
            },
        },
        samples=5,
        sample_seed=3,
    )
    runs = parse_campaign(raw).runs()
    assert len(runs) == 5 * 2
    delays = [dict(r.overrides)["plant.delay_s"] for r in runs]
    assert all(0.02 <= d <= 0.06 for d in delays)
    assert len(set(delays)) == 5
    assert [r.run_id for r in runs] == [r.run_id for r in parse_campaign(raw).runs()]
    other = parse_campaign({**raw, "sample_seed": 4}).runs()
    assert delays != [dict(r.overrides)["plant.delay_s"] for r in other]


def test_value_specifications_range_and_linspace() -> None:
    spec = parse_campaign(
        small_spec(axes={"seed": {"range": [1, 7, 2]}, "mass": {"linspace": [50, 110, 4]}})
    )
    assert spec.scenarios.axes[0].values == (1, 3, 5)
    assert spec.scenarios.axes[1].values == (50.0, 70.0, 90.0, 110.0)


@pytest.mark.parametrize(
    ("changes", "key", "words"),
    [
        ({"axes": {"road": ["em3"]}}, "axes.road", "unknown axis"),
        ({"axes": {"excitation": []}}, "axes.excitation.values", "empty grid"),
        ({"axes": {"seed": {"range": [5, 5]}}}, "axes.seed.range", "empty grid"),
        ({"axes": {"set": {"plant.dleay_s": [0.04]}}}, "axes.set.plant.dleay_s", "unknown key"),
        ({"axes": {"mass": [60, 400]}}, "axes.mass", "out of range"),
        ({"axes": {"excitation": ["em10"]}}, "axes.excitation", "unknown excitation"),
        ({"set": {"plant.damper.k9": 1.0}}, "set", "unknown key"),
        ({"controllers": ["passive", "fuzzy"]}, "controllers[1].name", "unknown controller"),
        ({"controllers": []}, "controllers", "non-empty"),
        ({"metrics": ["fw_rms", "comfort"]}, "metrics", "unknown metric"),
        ({"axes": {"set": {"plant.delay_s": {"uniform": [0.0, 0.1]}}}}, "samples", "samples"),
        ({"samples": 3}, "samples", "no axis is random"),
        ({"axes": {"seed": {"gaussian": [1, 2]}}}, "axes.seed", "unknown value specification"),
        ({"colour": "red"}, "colour", "unknown key"),
    ],
)
def test_malformed_spec_names_the_problem(changes: dict[str, Any], key: str, words: str) -> None:
    err = _error(small_spec(**changes))
    assert err.key == key
    assert words in str(err)


@pytest.mark.parametrize(
    "changes",
    [
        {"axes": {"bogus": [1]}},
        {"axes": {"excitation": []}},
        {"axes": {"set": {"plant.delay": [0.01]}}},
        {"controllers": ["skyhook", "lqr"]},
        {"metrics": ["fw_rms", "jerk"]},
    ],
)
def test_cli_exits_2_before_any_run(
    changes: dict[str, Any], write_spec: Any, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = write_spec(small_spec(**changes))
    out = tmp_path / "results"
    assert main(["campaign", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "spec key" in err
    assert not out.exists()


def test_bad_override_message_carries_the_config_schema_complaint() -> None:
    err = _error(small_spec(axes={"set": {"plant.damper.alpha3": [0.0]}}))
    assert "plant.damper.alpha3" in str(err) and "out of range" in str(err)
    # The same value is refused by the config itself: the spec defers to the schema.
    with pytest.raises(Exception, match="out of range"):
        with_overrides(load_config(), {"plant.damper.alpha3": 0.0})


def _tune(**changes: Any) -> dict[str, Any]:
    raw: dict[str, Any] = {
        "controller": "abcc",
        "set": {"excitation.duration_s": 3.0},
        "gains": {"controller.k1": {"low": 1, "high": 100, "log": True}},
        "train": {"axes": {"excitation": ["em3"], "mass": [60]}},
        "heldout": {"axes": {"excitation": ["em3"], "mass": [90]}},
    }
    raw.update(changes)
    return raw


def test_tune_spec_parses_with_defaults() -> None:
    spec = parse_tune(_tune())
    assert spec.objective == (("fw_rms", 1.0),)
    assert spec.passive_currents_a == tuple(0.25 * i for i in range(9))
    assert spec.gains[0].bounds == pytest.approx((0.0, 4.605170186))


@pytest.mark.parametrize(
    ("changes", "key"),
    [
        ({"gains": {"controller.k9": [1, 2]}}, "gains.controller.k9"),
        ({"gains": {"controller.k1": [5, 1]}}, "gains.controller.k1"),
        ({"gains": {"controller.r": {"low": 0, "high": 1, "log": True}}}, "gains.controller.r"),
        ({"objective": {"comfort": 1.0}}, "objective"),
        ({"controller": "pid"}, "controller"),
        ({"train": {"axes": {}}}, "train.axes"),
        ({"heldout": {"axes": {"mass": []}}}, "heldout.axes.mass.values"),
        ({"search": {"popsize": 0}}, "search.popsize"),
        ({"passive_currents_a": [0.0, 3.0]}, "passive_currents_a"),
    ],
)
def test_malformed_tune_spec_names_the_problem(changes: dict[str, Any], key: str) -> None:
    with pytest.raises(SpecError) as info:
        parse_tune(_tune(**changes))
    assert info.value.key == key
