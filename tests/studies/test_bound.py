"""``seatctl bound``: exact gradient, a bound below every law, the CLI contract."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from seatctl.cli import main
from seatctl.config import load_config
from seatctl.excitation import make_excitation
from seatctl.kernels.model.plant import plant_params
from seatctl.kernels.simulation import simulate
from seatctl.metrics.keys import METRIC_KEYS
from seatctl.metrics.weighting import wk_sos
from seatctl.studies.bound import BoundResult, compute_bound, plan_statistics
from seatctl.studies.plan_optimiser import PlanObjective

#: Every law the bound must be at or below, as (controller, constant current).
LAWS = [
    ("passive", 0.0),
    ("passive", 2.0),
    ("skyhook", None),
    ("abc", None),
    ("abcc", None),
    ("abcc-paper", None),
]


def _objective(overrides: list[str], block_ticks: int = 5) -> PlanObjective:
    config = load_config(None, ["excitation.duration_s=3", "metrics.skip_s=1", *overrides])
    motion = make_excitation(config.excitation, 0.001)
    plant = plant_params(config.plant, 0.001)
    return PlanObjective(plant, motion.zdd, wk_sos(1000.0), 1000, block_ticks)


@pytest.mark.parametrize(
    "overrides",
    [
        [],
        ["plant.delay_s=0.0405"],
        ["plant.current_lag_s=0"],
        ["plant.current_lag_s=0", "plant.delay_s=0.0023"],
        ["plant.mass_kg=110", "excitation.name=em5"],
    ],
    ids=["default", "fractional-delay", "no-lag", "no-lag-fractional", "110kg-em5"],
)
def test_adjoint_gradient_matches_central_finite_differences(overrides: list[str]) -> None:
    objective = _objective(overrides)
    rng = np.random.default_rng(11)
    plan = rng.uniform(0.0, 2.0, objective.n_blocks)
    _, grad = objective.value_and_gradient(plan)

    def value(x: np.ndarray) -> float:
        return objective.mean_square(objective.command(x))

    eps = 1e-4
    for _ in range(3):
        direction = rng.standard_normal(objective.n_blocks)
        fd = (value(plan + eps * direction) - value(plan - eps * direction)) / (2 * eps)
        assert float(grad @ direction) == pytest.approx(fd, rel=1e-5)
    # Single blocks: inside the window, in the skipped start-up, and near the end (with
    # the 40 ms delay its command only lands once the run is over). A single block moves
    # the objective by ~1e-9 of itself: a larger step keeps the difference above rounding.
    for block in (300, 60, objective.n_blocks - 2):
        e = np.zeros(objective.n_blocks)
        e[block] = 1e-3
        fd = (value(plan + e) - value(plan - e)) / 2e-3
        assert grad[block] == pytest.approx(fd, rel=1e-4, abs=1e-10)
    if (objective.n_blocks - 2) * 5 >= objective.n_ticks - objective.plant.delay_ticks:
        assert grad[-2] == 0.0


def test_objective_is_the_noise_free_fw_rms_of_the_simulator() -> None:
    config = load_config(
        None,
        [
            "excitation.duration_s=3",
            "metrics.skip_s=1",
            "controller.name=passive",
            "controller.passive_current_a=0.75",
        ]
        + [f"sensors.{k}=0" for k in ("noise_acc_seat_m_s2", "noise_acc_base_m_s2")],
    )
    objective = _objective([])
    fw = math.sqrt(objective.mean_square(np.full(objective.n_ticks, 0.75)))
    assert fw == pytest.approx(simulate(config).metrics.fw_rms, rel=1e-12)


def test_plan_statistics_count_bounds_and_switches() -> None:
    command = np.array([0.0] * 250 + [2.0] * 250 + [1.0] * 500)
    stats = plan_statistics(np.concatenate([np.full(100, 2.0), command]), 100, 0.001, 2.0)
    assert stats.time_at_0a == pytest.approx(0.25)
    assert stats.time_at_imax == pytest.approx(0.25)
    # 2 -> 0 A and 0 -> 2 A cross I_max / 2; 2 -> 1 A reaches it without crossing.
    assert stats.switches_per_s == pytest.approx(2.0)


@pytest.fixture(scope="module")
def short_em3() -> BoundResult:
    return compute_bound(load_config(None, ["excitation.duration_s=8", "excitation.seed=2"]))


def test_bound_is_at_or_below_every_law_and_the_best_constant(short_em3: BoundResult) -> None:
    base = ["excitation.duration_s=8", "excitation.seed=2"]
    for controller, current in LAWS:
        overrides = [*base, f"controller.name={controller}"]
        if current is not None:
            overrides.append(f"controller.passive_current_a={current}")
        law = simulate(load_config(None, overrides)).metrics.fw_rms
        assert short_em3.metrics.fw_rms <= law, controller
    assert short_em3.metrics.fw_rms < short_em3.best_constant.fw_rms
    assert short_em3.headroom_fraction > 0.03
    command = short_em3.command_a
    assert command.min() >= 0.0 and command.max() <= 2.0


def test_bound_metrics_are_the_played_plans(short_em3: BoundResult) -> None:
    # Sensor noise only reaches the measured channels the metrics use: the noise-free
    # objective and the measured FW-RMS agree closely.
    assert short_em3.metrics.fw_rms == pytest.approx(short_em3.objective_fw_rms, rel=2e-3)
    np.testing.assert_array_equal(short_em3.trace.channel("i_cmd"), short_em3.command_a)
    assert short_em3.metrics.i_mean == pytest.approx(
        float(np.mean(short_em3.command_a[2000:])), rel=1e-12
    )


def test_a_search_cut_short_is_still_no_worse_than_the_best_constant() -> None:
    result = compute_bound(
        load_config(
            None,
            [
                "excitation.duration_s=4",
                "bound.screen_iterations=0",
                "bound.max_iterations=1",
                "watchdog.i_max_a=1.5",
            ],
        )
    )
    assert result.objective_fw_rms <= result.best_constant.fw_rms * (1 + 1e-3)
    assert result.command_a.max() <= 1.5
    assert result.best_constant_current_a <= 1.5


def test_cli_json_carries_the_metric_keys_and_the_bound_fields(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    plan = tmp_path / "plan.csv"
    code = main(["bound", "--duration", "4", "--seed", "3", "--json", "--out", str(plan)])
    out, err = capsys.readouterr()
    assert code == 0, err
    payload = json.loads(out)
    for key in METRIC_KEYS:
        assert isinstance(payload[key], float), key
    for key in (
        "best_constant_current_a",
        "best_constant_fw_rms",
        "headroom_fraction",
        "iterations",
        "switches_per_s",
        "time_at_0a",
        "time_at_2a",
        "plan_block_s",
    ):
        assert key in payload, key
    assert payload["plan"] == str(plan)
    assert payload["plan_block_s"] == pytest.approx(0.005)
    assert payload["headroom_fraction"] == pytest.approx(
        (payload["best_constant_fw_rms"] - payload["fw_rms"]) / payload["best_constant_fw_rms"]
    )
    rows = np.loadtxt(plan, delimiter=",", skiprows=1)
    assert rows.shape == (4000, 2)
    assert rows[:, 1].min() >= 0.0 and rows[:, 1].max() <= 2.0
    # The best constant is measured exactly as `simulate` measures the passive seat.
    code = main(["simulate", "--duration", "4", "--seed", "3", "--json",
                 "--current", str(payload["best_constant_current_a"])])  # fmt: skip
    simulated = json.loads(capsys.readouterr().out)
    assert code == 0
    assert simulated["fw_rms"] == payload["best_constant_fw_rms"]


@pytest.mark.parametrize(
    ("args", "named"),
    [
        (["--duration", "1"], "metrics.skip_s"),
        (["--set", "bound.block_s=0.0015"], "bound.block_s"),
        (["--set", "bound.block_s=0"], "bound.block_s"),
        (["--set", "bound.starts=3"], "bound.starts"),
        (["--set", "bound.max_iterations=0"], "bound.max_iterations"),
        (["--current", "1"], "--current"),
        (["--duration", "86400"], "--duration"),
        (["--excitation", "file:/no/such/drive.csv"], "/no/such/drive.csv"),
    ],
)
def test_bad_usage_exits_2_with_a_message_naming_the_input(
    args: list[str], named: str, capsys: pytest.CaptureFixture[str]
) -> None:
    code = main(["bound", *args])
    _, err = capsys.readouterr()
    assert code == 2
    assert named in err
    assert "Traceback" not in err


def test_out_into_a_missing_folder_or_onto_a_folder_is_refused_before_the_search(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    for target in (tmp_path / "missing" / "plan.csv", tmp_path):
        code = main(["bound", "--duration", "86400", "--out", str(target)])
        _, err = capsys.readouterr()
        assert code == 2
        assert "--out" in err and str(target) in err
