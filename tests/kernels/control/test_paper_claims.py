"""The paper's central claim in the default simulated configuration, and the baseline
it does not show (issue: controllers reproduced and beaten in simulation)."""

import pytest

from seatctl.config import load_config
from seatctl.kernels.simulation import simulate


def _metrics(*overrides: str) -> dict[str, float]:
    return simulate(load_config(None, list(overrides))).metrics.to_dict()


@pytest.fixture(scope="module")
def em3() -> dict[str, dict[str, float]]:
    runs = {
        name: _metrics(f"controller.name={name}")
        for name in ("passive", "skyhook", "abc", "abcc", "abcc-paper")
    }
    for current in (0.5, 1.0, 1.5, 2.0):
        runs[f"{current} A"] = _metrics(
            "controller.name=passive", f"controller.passive_current_a={current}"
        )
    return runs


def test_fw_rms_ordering_abcc_abc_skyhook_passive(em3: dict[str, dict[str, float]]) -> None:
    fw = {k: v["fw_rms"] for k, v in em3.items()}
    assert fw["abcc"] < fw["abc"] < fw["skyhook"] < fw["passive"]


def test_abcc_is_no_worse_than_the_best_constant_current(em3: dict[str, dict[str, float]]) -> None:
    best = min(v["fw_rms"] for k, v in em3.items() if k.endswith(" A") or k == "passive")
    assert em3["abcc"]["fw_rms"] <= best


def test_abcc_relative_displacement_below_passive(em3: dict[str, dict[str, float]]) -> None:
    assert em3["abcc"]["rms_rd"] < em3["passive"]["rms_rd"]


def test_abcc_relative_displacement_below_abc(em3: dict[str, dict[str, float]]) -> None:
    assert em3["abcc"]["rms_rd"] < em3["abc"]["rms_rd"]


@pytest.mark.parametrize("seed", [2, 3])
def test_abcc_beats_abc_on_both_metrics_on_other_em3_draws(seed: int) -> None:
    abc = _metrics("controller.name=abc", f"excitation.seed={seed}")
    abcc = _metrics("controller.name=abcc", f"excitation.seed={seed}")
    assert abcc["fw_rms"] < abc["fw_rms"]
    assert abcc["rms_rd"] < abc["rms_rd"]


def test_abcc_fw_rms_varies_at_most_10_percent_from_50_to_110_kg() -> None:
    values = [
        _metrics("controller.name=abcc", f"plant.mass_kg={m}")["fw_rms"] for m in (50, 70, 90, 110)
    ]
    assert max(values) / min(values) - 1.0 <= 0.10
