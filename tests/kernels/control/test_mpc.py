"""The predictive law ``mpc`` (issue 15, item 2): its road forecast, its plan search, its
bounds, and that the daemon runs the same law as the simulator.

The forecast is checked against processes whose future is known in closed form (a sum of
sines, an AR(2) with known innovations), the search against brute force over every plan
with the same model integration, and the law's score against the constant currents run by
the ordinary simulator.
"""

from __future__ import annotations

import itertools
import json
import math
import subprocess

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from seatctl_children import child_env, seatctl_command

from seatctl.config import load_config
from seatctl.kernels.control import base_predictor as bp
from seatctl.kernels.control import mpc
from seatctl.kernels.control import plan_search as ps
from seatctl.kernels.control.controller import controller_reset, controller_step
from seatctl.kernels.control.estimator import (
    EST_ACC_BASE,
    EST_ACC_SEAT,
    EST_Q,
    EST_QD,
    ESTIMATE_SIZE,
)
from seatctl.kernels.control.params import (
    COEF_MPC,
    COEF_MPC_AT,
    RECORD_SIZE,
    controller_params,
    controller_state_size,
)
from seatctl.kernels.control.passive_gate import passive_gate_coefficients
from seatctl.kernels.model.plant import plant_params
from seatctl.kernels.simulation import simulate
from seatctl.studies.comparison import CONSTANT_CURRENTS_A


def _predictor(order: int, gate_steps: int = 10) -> tuple[np.ndarray, np.ndarray]:
    c = bp.base_predictor_coefficients(
        order=order,
        window=1000,
        refit=50,
        min_samples=100,
        ridge=1e-9,
        gate_steps=gate_steps,
        gate_alpha=0.01,
        gate_min=50,
    )
    state = np.zeros(bp.base_predictor_state_size(c))
    bp.base_predictor_reset(c, 0, state, 0)
    return c, state


def test_ar_forecast_carries_a_sum_of_sines_forward() -> None:
    c, state = _predictor(24)
    t = np.arange(2600) * 0.01
    y = np.sin(2 * np.pi * 2.1 * t) + 0.5 * np.sin(2 * np.pi * 2.9 * t + 1.0)
    out = np.zeros(35)
    for n in range(2500):
        bp.base_predictor_add(c, 0, state, 0, float(y[n]))
        bp.base_predictor_forecast(c, 0, state, 0, out, 0, out.size)  # scores itself
    assert bp.base_predictor_forecast(c, 0, state, 0, out, 0, out.size)
    truth = y[2500 : 2500 + out.size]
    # 350 ms ahead: a narrow-band signal's forecast stays within 1 % of its amplitude.
    assert np.max(np.abs(out - truth)) < 0.01 * np.max(np.abs(truth))
    assert bp.base_predictor_ratio(c, 0, state, 0) < 1e-3


def test_ar_self_score_counts_only_forecasts_and_waits_for_enough_of_them() -> None:
    # A road the model forecasts almost perfectly once fitted: the ratio must read 1 until
    # gate_min forecasts are scored, then drop at once. Scoring the unforecast samples
    # before the first fit as errors kept it near 1 for seconds (the gate shut).
    c, state = _predictor(8, gate_steps=10)  # first fit at 100 samples, gate_min 50
    y = np.sin(2 * np.pi * 2.1 * np.arange(400) * 0.01)
    out = np.zeros(10)
    ratios = []
    for n in range(y.size):
        bp.base_predictor_add(c, 0, state, 0, float(y[n]))
        bp.base_predictor_forecast(c, 0, state, 0, out, 0, out.size)
        ratios.append(bp.base_predictor_ratio(c, 0, state, 0))
    # Fitted at sample 100, its first forecast scored at 110, the 50th at 159.
    assert all(r == 1.0 for r in ratios[:158])
    assert max(ratios[159:]) < 1e-3


def test_ar_fit_recovers_a_known_ar2_and_its_innovation_variance() -> None:
    rng = np.random.default_rng(5)
    a1, a2, sigma = 1.6, -0.8, 0.1
    y = np.zeros(3000)
    e = rng.normal(0.0, sigma, y.size)
    for n in range(2, y.size):
        y[n] = a1 * y[n - 1] + a2 * y[n - 2] + e[n]
    c, state = _predictor(2, gate_steps=1)
    for n in range(y.size):
        bp.base_predictor_add(c, 0, state, 0, float(y[n]))
        bp.base_predictor_forecast(c, 0, state, 0, np.zeros(1), 0, 1)
    coef = state[bp.AR_COEF : bp.AR_COEF + 2]
    assert coef == pytest.approx([a1, a2], abs=0.05)
    # One step ahead the error is the innovation: ratio = sigma^2 / var(y).
    ratio = bp.base_predictor_ratio(c, 0, state, 0)
    assert ratio == pytest.approx(sigma**2 / np.var(y[-1000:]), rel=0.3)


def test_ar_window_forgets_what_left_it() -> None:
    # After the road changes, the sliding normal equations equal those of the new
    # samples alone (computed directly here).
    c, state = _predictor(3)
    rng = np.random.default_rng(1)
    y = np.concatenate([5.0 * rng.normal(size=1500), rng.normal(size=1500)])
    for v in y:
        bp.base_predictor_add(c, 0, state, 0, float(v))
    p, window = 3, 1000
    last = y[-(window + p) :]
    phi = np.stack([last[p - 1 - i : p - 1 - i + window] for i in range(p)], axis=1)
    r_at = bp.AR_COEF + p
    got = state[r_at : r_at + p * p].reshape(p, p)
    np.testing.assert_allclose(got, phi.T @ phi, rtol=1e-9)


def _search_case(blocks: int, levels: int, growing: bool = False) -> dict:
    config = load_config(None)
    model = plant_params(config.plant, 0.001)
    wk = passive_gate_coefficients(
        period_s=0.001, enabled=True, window_s=4.0, decide_s=1.0, ratio_start=0.95, ratio_end=0.88
    )
    block, tail = 10, 40
    wk = np.concatenate(
        [wk, ps.tail_coefficients(wk, 1, tail_ticks=tail, stride=5, lag_step=1.0 - math.exp(-0.1))]
    )
    rng = np.random.default_rng(3)
    t = np.arange(ps.block_start(blocks, block, growing) + tail) * 0.001
    zdd = 3.0 * np.sin(2 * np.pi * 2.3 * t + rng.uniform(0, 6)) + rng.normal(0, 0.3, t.size)
    start = np.zeros(ps.LEVEL_SIZE)
    start[ps.S_Q], start[ps.S_QD], start[ps.S_IA] = 0.004, -0.05, 0.7
    return {
        "model": model,
        "inv_mass": 1.0 / 60.0,
        "wk": wk,
        "kw": 1,
        "kt": len(wk) - ps.TAIL_SIZE,
        "blocks": blocks,
        "levels": levels,
        "step": 2.0 / (levels - 1),
        "block": block,
        "growing": growing,
        "tail": tail,
        "zdd": zdd,
        "start": start,
        "lag": 1.0 - math.exp(-0.001 / 0.01),
    }


def _brute_force(case: dict) -> tuple[tuple[int, ...], float]:
    best: tuple[tuple[int, ...], float] = ((), math.inf)
    # Growing blocks last 1, 2, 3, ... blocks: written out here, not taken from the kernel.
    lengths = [case["block"] * ((j + 1) if case["growing"] else 1) for j in range(case["blocks"])]
    starts = np.concatenate([[0], np.cumsum(lengths)]).astype(int)
    for plan in itertools.product(range(case["levels"]), repeat=case["blocks"]):
        s = case["start"].copy()
        for j, d in enumerate(plan):
            ps.rollout(case["model"], case["inv_mass"], case["wk"], case["kw"], s, 0,
                       case["step"] * d, case["zdd"], int(starts[j]), lengths[j],
                       case["lag"], 0.001)  # fmt: skip
        ps.rollout_tail(case["model"], case["inv_mass"], case["wk"], case["kt"], s, 0,
                        case["step"] * plan[-1], case["zdd"], int(starts[-1]),
                        0.001)  # fmt: skip
        if s[ps.S_COST] < best[1]:
            best = (plan, float(s[ps.S_COST]))
    return best


def _search(case: dict, warm: tuple[int, ...], budget: int) -> tuple[tuple[int, ...], float, int]:
    n = case["blocks"]
    levels_at, digits_at, best_at = 0, (n + 2) * ps.LEVEL_SIZE, (n + 2) * ps.LEVEL_SIZE + n
    ctl_at = best_at + n
    s = np.zeros(ctl_at + 3)
    s[: ps.LEVEL_SIZE] = case["start"]
    s[digits_at : digits_at + n] = warm
    s[ctl_at : ctl_at + 3] = (ps.MODE_WARM, 0.0, math.inf)
    calls = 0
    while s[ctl_at] != ps.MODE_DONE:
        ps.search_slice(case["model"], case["inv_mass"], case["wk"], case["kw"], s, levels_at,
                        digits_at, best_at, ctl_at, n, case["levels"], case["step"],
                        case["block"], case["growing"], case["kt"], case["zdd"], 0,
                        case["lag"], 0.001,
                        budget)  # fmt: skip
        calls += 1
    plan = tuple(int(v) for v in s[best_at : best_at + n])
    return plan, float(s[ctl_at + 2]), calls


@pytest.mark.parametrize("growing", [False, True])
@pytest.mark.parametrize(("blocks", "levels"), [(2, 3), (3, 2), (3, 4)])
def test_search_finds_the_brute_force_optimum(blocks: int, levels: int, growing: bool) -> None:
    case = _search_case(blocks, levels, growing)
    plan, cost = _brute_force(case)
    got_plan, got_cost, _ = _search(case, warm=(0,) * blocks, budget=10**9)
    assert got_plan == plan
    assert got_cost == pytest.approx(cost, rel=1e-12)


@pytest.mark.parametrize("growing", [False, True])
def test_search_spread_over_calls_gives_the_same_plan(growing: bool) -> None:
    case = _search_case(3, 4, growing)
    whole = _search(case, warm=(1, 2, 3), budget=10**9)
    sliced = _search(case, warm=(1, 2, 3), budget=25)
    assert sliced[:2] == whole[:2]
    assert sliced[2] > 10  # it really was spread over many calls


def test_search_prunes_below_the_brute_force_work() -> None:
    case = _search_case(3, 4)
    best_plan, _ = _brute_force(case)
    # Warm-started from the optimum, branch and bound skips most of the walk.
    _, _, calls = _search(case, warm=best_plan, budget=case["block"])
    worst = ps.search_steps_worst(3, 4, case["block"], case["tail"] // 5)
    assert calls * case["block"] < 0.8 * worst


@pytest.fixture(scope="module")
def warmed_mpc() -> tuple[object, np.ndarray]:
    """An mpc controller after 3 s of a 2 Hz road: AR fitted, search running."""
    p = controller_params(load_config(None, ["controller.name=mpc"]))
    state = np.zeros(controller_state_size(p))
    controller_reset(p, state)
    est = np.zeros(ESTIMATE_SIZE)
    rec = np.zeros(RECORD_SIZE)
    for k in range(3000):
        t = k * 0.001
        est[EST_ACC_BASE] = 2.0 * math.sin(2 * math.pi * 2.0 * t)
        est[EST_ACC_SEAT] = 1.5 * math.sin(2 * math.pi * 2.0 * t - 0.5)
        est[EST_Q] = 0.005 * math.sin(2 * math.pi * 2.0 * t + 1.0)
        est[EST_QD] = 0.005 * 2 * math.pi * 2.0 * math.cos(2 * math.pi * 2.0 * t + 1.0)
        controller_step(p, state, est, rec)
    return p, state


@pytest.mark.parametrize(
    ("sets", "completes"),
    [
        ([], True),
        (["controller.mpc_growing_blocks=false"], True),
        # A budget far below the walk's: the same check sees decisions cut short.
        (["controller.mpc_steps_per_tick=40"], False),
    ],
)
def test_each_decision_is_complete_by_the_next_block_boundary(
    sets: list[str], completes: bool
) -> None:
    # The per-tick budget comes from search_steps_worst; a count that missed the growing
    # blocks' longer integrations would leave walks unfinished when their plan is played.
    p = controller_params(load_config(None, ["controller.name=mpc", *sets]))
    state = np.zeros(controller_state_size(p))
    controller_reset(p, state)
    at = int(p.coef[COEF_MPC_AT])
    ctl = at + int(p.coef[COEF_MPC + mpc.O_CTL])
    est = np.zeros(ESTIMATE_SIZE)
    rec = np.zeros(RECORD_SIZE)
    searched = unfinished = 0
    for k in range(4000):
        t = k * 0.001
        est[EST_ACC_BASE] = 2.0 * math.sin(2 * math.pi * 2.0 * t)
        est[EST_ACC_SEAT] = 1.5 * math.sin(2 * math.pi * 2.0 * t - 0.5)
        est[EST_Q] = 0.005 * math.sin(2 * math.pi * 2.0 * t + 1.0)
        est[EST_QD] = 0.005 * 2 * math.pi * 2.0 * math.cos(2 * math.pi * 2.0 * t + 1.0)
        boundary = state[at + mpc.PHASE] == 0.0
        if boundary and t > 1.5:
            unfinished += state[ctl] != ps.MODE_DONE
        controller_step(p, state, est, rec)
        if boundary and t > 1.5:
            searched += state[ctl] != ps.MODE_DONE  # a walk began: the AR model is fitted
    assert searched > 200
    assert (unfinished == 0) == completes


_value = st.one_of(
    st.floats(min_value=-1e3, max_value=1e3),
    st.just(math.nan),
    st.just(math.inf),
    st.just(-math.inf),
    st.floats(min_value=-1e-3, max_value=1e-3),
)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.lists(_value, min_size=4, max_size=4), min_size=12, max_size=25))
def test_mpc_current_is_finite_and_within_limits(warmed_mpc, samples) -> None:
    p, warm_state = warmed_mpc
    state = warm_state.copy()
    est = np.zeros(ESTIMATE_SIZE)
    rec = np.zeros(RECORD_SIZE)
    for acc_seat, acc_base, q, qd in samples:
        est[EST_ACC_SEAT], est[EST_ACC_BASE], est[EST_Q], est[EST_QD] = acc_seat, acc_base, q, qd
        current = controller_step(p, state, est, rec)
        assert math.isfinite(current)
        assert 0.0 <= current <= p.i_max_a


def _summary(args: list[str]) -> dict:
    done = subprocess.run(
        [*seatctl_command(), *args, "--json"],
        env=child_env(),
        capture_output=True,
        text=True,
        timeout=900,
        check=True,
    )
    return json.loads(done.stdout)


def test_daemon_runs_the_simulators_mpc() -> None:
    # The daemon on the virtual clock is the simulator tick for tick: same numbers.
    common = ["--controller", "mpc", "--duration", "12", "--set", "excitation.seed=4"]
    daemon = _summary(["run", "--backend", "sim", "--set", "runtime.clock=virtual", *common])
    offline = _summary(["simulate", *common])
    assert daemon["controller"] == "mpc"
    assert offline["mass_estimate_kg"] == pytest.approx(60.0, rel=0.05)
    for key in ("fw_rms", "vdv", "rms_rd", "mass_estimate_kg"):
        assert daemon[key] == pytest.approx(offline[key], rel=1e-9), key


def test_real_time_daemon_runs_mpc_to_the_end_and_leaves_no_current() -> None:
    # On the real clock the result depends on how busy the machine is (late ticks, a
    # stall trip resets the law), so only what must hold on any machine is asserted.
    run = _summary(["run", "--backend", "sim", "--controller", "mpc", "--duration", "3"])
    assert run["controller"] == "mpc"
    assert run["ticks"] == 3000
    assert run["final_current_a"] == 0.0
    assert run["amplifier_enabled_at_exit"] is False
    assert 50.0 <= run["mass_estimate_kg"] <= 110.0
    assert math.isfinite(run["fw_rms"])


@pytest.mark.slow
def test_mpc_beats_the_best_constant_current_on_em3() -> None:
    # Seed 3 was not used for tuning (seed 1 was); the claim is 2 % (measured 2.2 %).
    base = ["excitation.name=em3", "excitation.duration_s=60", "excitation.seed=3"]
    law = simulate(load_config(None, [*base, "controller.name=mpc"])).metrics.fw_rms
    constants = [
        simulate(
            load_config(
                None, [*base, "controller.name=passive", f"controller.passive_current_a={i}"]
            )
        ).metrics.fw_rms
        for i in CONSTANT_CURRENTS_A
    ]
    assert law < 0.98 * min(constants)


@pytest.mark.parametrize(
    ("road", "mass_kg", "better_a"),
    [("em9", 50.0, 0.0), ("em3", 60.0, 2.0)],
)
def test_mpc_falling_back_rides_as_the_better_end_constant(
    road: str, mass_kg: float, better_a: float
) -> None:
    # A gate ratio of 0 keeps the law on its fallback for the whole run. EM9 at 50 kg
    # rides best free, EM3 at 60 kg best held (the constant-current runs say so); the
    # fallback must find that out and ride as that constant does, not as an
    # intermediate current would.
    base = [f"excitation.name={road}", "excitation.duration_s=20", f"plant.mass_kg={mass_kg}"]
    law = simulate(
        load_config(None, [*base, "controller.name=mpc", "controller.mpc_gate_ratio=0"])
    ).metrics.fw_rms
    constants = {
        i: simulate(
            load_config(
                None, [*base, "controller.name=passive", f"controller.passive_current_a={i}"]
            )
        ).metrics.fw_rms
        for i in (0.0, 1.0, 2.0)
    }
    assert min(constants, key=constants.__getitem__) == better_a
    # The first second is played held, before the comparison may decide.
    assert law == pytest.approx(constants[better_a], rel=0.01)


@pytest.mark.parametrize("current_a", [0.0, 1.0, 2.0])
@pytest.mark.parametrize("inv_mass", [1.0 / 50.0, 1.0 / 110.0])
def test_coarse_tail_scores_as_the_fine_integration(current_a: float, inv_mass: float) -> None:
    # The 10 ms tail against the 1 ms integration of the same 470 ms: the score it ranks
    # plans by, and where it leaves the seat, agree. The free seat is the hard case (the
    # damper's tanh switches at each velocity reversal, which a 10 ms step smooths): its
    # score reads up to 8 % low at 110 kg, the held seat's within 2 %.
    case = _search_case(1, 2)
    model, wk = case["model"], case["wk"][: -ps.TAIL_SIZE]
    tail = 470
    lag = case["lag"]
    t = ps.tail_coefficients(wk, 1, tail_ticks=tail, stride=10, lag_step=lag)
    zdd = 3.0 * np.sin(2 * np.pi * 2.3 * np.arange(tail) * 0.001 + 0.4)
    fine = case["start"].copy()
    ps.rollout(model, inv_mass, wk, 1, fine, 0, current_a, zdd, 0, tail, lag, 0.001)
    coarse = case["start"].copy()
    ps.rollout_tail(model, inv_mass, t, 0, coarse, 0, current_a, zdd, 0, 0.001)
    assert coarse[ps.S_COST] == pytest.approx(fine[ps.S_COST], rel=0.08 if current_a == 0 else 0.02)
    assert coarse[ps.S_Q] == pytest.approx(fine[ps.S_Q], abs=0.05 * np.max(np.abs(zdd)) / 40)
