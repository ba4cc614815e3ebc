"""Delay calibration (paper 4.2, Fig. 18): grid, score, search, flatness, the measured delay,
runners, config write-back."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from caldelay_synth import record

from seatctl.config import Config, default_config_path, load_config, with_overrides
from seatctl.config.yaml_edit import edit_yaml_text
from seatctl.errors import ConfigError, UsageError
from seatctl.studies.calibrate_delay import (
    TAU_PER_DELAY_RELEASE_LIMITED,
    CalibrationResult,
    DaemonRunner,
    Score,
    SimulatorRunner,
    Trial,
    TrialOutcome,
    TrialSpec,
    calibrate_delay,
    compensated_delay_s,
    flatness,
    format_tau,
    refine_grid,
    tau_for_delay,
    tau_grid,
)
from seatctl.studies.delay_probe import ProbeOutcome, ProbeRecord

#: Short runs for the tests that check bookkeeping rather than the optimum.
FAST: dict[str, Any] = {"settle_s": 2.0, "measure_s": 4.0}


def _sim_config(**overrides: object) -> Config:
    return with_overrides(load_config(), {"runtime.clock": "virtual", **overrides})


# -- grid and score ------------------------------------------------------------------


def test_grid_is_snapped_to_ticks_and_deduplicated() -> None:
    grid = tau_grid(0.0, 0.1, 0.01, 0.001)
    assert grid == [round(0.01 * i, 9) for i in range(11)]
    # 0.4 ms steps on a 1 ms tick: values that land on the same tick are run once.
    assert tau_grid(0.0, 0.002, 0.0004, 0.001) == [0.0, 0.001, 0.002]


def test_grid_refuses_empty_or_reversed_ranges() -> None:
    with pytest.raises(UsageError, match="below"):
        tau_grid(0.05, 0.01, 0.01, 0.001)
    with pytest.raises(UsageError, match="positive"):
        tau_grid(0.0, 0.1, 0.0, 0.001)
    with pytest.raises(UsageError):
        tau_grid(-0.01, 0.1, 0.01, 0.001)


def test_refine_grid_stays_within_one_coarse_step_and_the_range() -> None:
    assert refine_grid(0.04, 0.01, 0.002, 0.0, 0.1, 0.001) == [
        0.03,
        0.032,
        0.034,
        0.036,
        0.038,
        0.04,
        0.042,
        0.044,
        0.046,
        0.048,
        0.05,
    ]
    assert refine_grid(0.0, 0.01, 0.005, 0.0, 0.1, 0.001) == [0.0, 0.005, 0.01]
    # A finer step than the tick cannot be realised: it becomes one tick.
    assert refine_grid(0.04, 0.002, 0.0001, 0.0, 0.1, 0.001) == [
        0.038,
        0.039,
        0.04,
        0.041,
        0.042,
    ]


def test_score_is_one_for_the_passive_run_and_weights_the_two_terms() -> None:
    passive = {"fw_rms": 2.0, "rms_rd": 0.004}
    run = {"fw_rms": 1.0, "rms_rd": 0.004}  # half the acceleration, same displacement
    assert Score().of(passive, passive) == pytest.approx(1.0)
    assert Score(1.0, 1.0).of(run, passive) == pytest.approx(0.75)
    assert Score().of(run, passive) == pytest.approx(0.5)  # default: acceleration only
    assert Score(0.0, 1.0).of(run, passive) == pytest.approx(1.0)
    assert Score(3.0, 1.0).of(run, passive) == pytest.approx((3 * 0.5 + 1) / 4)
    assert Score().of({"fw_rms": math.nan, "rms_rd": 0.0}, passive) == math.inf


@pytest.mark.parametrize(
    "kwargs",
    [
        {"acc_weight": -1.0},
        {"acc_weight": 0.0, "disp_weight": 0.0},
        {"acc_metric": "rms_rd"},
        {"disp_metric": "fw_rms"},
    ],
)
def test_score_refuses_bad_definitions(kwargs: dict[str, object]) -> None:
    with pytest.raises(UsageError):
        Score(**kwargs)  # type: ignore[arg-type]


# -- the search, on a runner with a known surface ------------------------------------


class SurfaceRunner:
    """A runner whose ABC-C score surface is a parabola with its minimum at ``best_s``.

    Acceleration and displacement both grow with (tau - best)^2, so the true optimum is
    known in closed form; ``stop_after`` simulates a stop request after N runs.
    """

    def __init__(
        self,
        best_s: float,
        stop_after: int | None = None,
        *,
        curvature: float = 1e-4,
        delay_s: float = 0.05,
    ) -> None:
        self.best_s = best_s
        self.stop_after = stop_after
        self.curvature = curvature  # score per ms^2 away from the optimum (x 1/0.5 passive)
        self.delay_s = delay_s  # what the probe's far end delays the current by
        self.stopped_by: str | None = None
        self.ran: list[TrialSpec] = []
        self.probed = 0

    def probe(self, spec: TrialSpec, settle_s: float, measure_s: float) -> ProbeOutcome | None:
        # A closed-form record of an actuator with a known delay (10 ms of it a lag).
        self.probed += 1
        rec = record(self.delay_s - 0.010, 0.010, seconds=settle_s + measure_s)
        n = len(rec["acc_seat"])
        data = ProbeRecord(
            rec["acc_seat"],
            rec["acc_base"],
            rec["rel_disp"],
            np.full(n, np.nan),
            rec["command_a"],
            np.full(n, 2.0),
            0.001,
            n,
        )
        return ProbeOutcome(data, "duration", 0.0, False, 0.0, 0.0)

    def run(
        self, specs: Sequence[TrialSpec], on_done: Callable[[int, TrialOutcome], None]
    ) -> dict[int, TrialOutcome]:
        done: dict[int, TrialOutcome] = {}
        for i, spec in enumerate(specs):
            if self.stop_after is not None and len(self.ran) >= self.stop_after:
                self.stopped_by = "SIGINT"
                break
            self.ran.append(spec)
            name = spec.config.controller.name
            if name == "passive":
                acc, disp = 1.0, 0.004
            elif name == "abc":
                acc, disp = 0.8, 0.002
            else:
                err = (spec.config.controller.tau_c_s - self.best_s) * 1e3  # ms
                acc, disp = 0.5 + self.curvature * err**2, 0.001 + 1e-6 * err**2
            metrics = {
                "fw_rms": acc,
                "acc_peak": 2 * acc,
                "acc_pp": 4 * acc,
                "rms_rd": disp,
                "rd_pp": 3 * disp,
            }
            done[i] = TrialOutcome(metrics=metrics)
            on_done(i, done[i])
        return done


@pytest.mark.parametrize("best_s", [0.017, 0.037, 0.083])
def test_search_finds_the_optimum_to_the_tick_after_refinement(best_s: float) -> None:
    runner = SurfaceRunner(best_s)
    result = calibrate_delay(
        load_config(), tau_grid(0.0, 0.1, 0.01, 0.001), runner=runner, refine_step_s=0.001
    )
    assert result.tau_s == pytest.approx(best_s)
    assert result.tau_source == "sweep" and result.sweep_tau_s == result.tau_s
    assert result.complete
    assert not result.at_edge
    assert result.flat is not None and not result.flat.is_flat
    # Two references, 11 coarse, the 1 ms grid within 10 ms either side (minus repeats),
    # then three repeats of the best.
    assert len(runner.ran) == 2 + 11 + 18 + 3
    assert [t.tau_s for t in result.repeats] == [result.sweep_tau_s] * 3
    # The delay is measured whatever the sweep finds.
    assert runner.probed == 1
    assert result.delay_s == pytest.approx(0.05, abs=0.001)
    taus = [t.tau_s or 0.0 for t in result.trials]
    assert taus == sorted(taus)
    assert result.passive is not None and result.passive.score == pytest.approx(1.0)
    assert result.abc is not None and result.best is not None
    assert result.best.score < result.abc.score


def test_search_flags_an_optimum_at_the_end_of_the_range() -> None:
    result = calibrate_delay(
        load_config(),
        tau_grid(0.0, 0.05, 0.01, 0.001),
        runner=SurfaceRunner(0.09),
        refine_step_s=0.002,
    )
    assert result.tau_s == pytest.approx(0.05)
    assert result.at_edge


def test_stopped_search_keeps_the_finished_runs_and_chooses_among_them() -> None:
    runner = SurfaceRunner(0.037, stop_after=6)  # passive, abc, 0, 10, 20, 30 ms
    result = calibrate_delay(load_config(), tau_grid(0.0, 0.1, 0.01, 0.001), runner=runner)
    assert not result.complete
    assert result.stopped_by == "SIGINT"
    assert [t.tau_s for t in result.trials] == [0.0, 0.01, 0.02, 0.03]
    assert result.tau_s == pytest.approx(0.03)
    assert all(t.label == "coarse" for t in result.trials)  # no refinement after a stop
    assert not result.repeats  # nor repeats
    assert result.delay_s is not None  # measured before the stop: kept


def test_only_compensated_controllers_can_be_calibrated() -> None:
    with pytest.raises(ConfigError, match=r"controller\.name"):
        calibrate_delay(load_config(), [0.0], runner=SurfaceRunner(0.0), controller="abc")


def test_a_flat_score_is_reported_flat_and_tau_comes_from_the_measured_delay() -> None:
    # The score moves by 0.04 % over the whole range: no sweep can place tau_c there.
    runner = SurfaceRunner(0.083, curvature=1e-8, delay_s=0.060)
    result = calibrate_delay(load_config(), tau_grid(0.0, 0.15, 0.01, 0.001), runner=runner)
    assert result.flat is not None and result.flat.is_flat
    assert result.flat.lo_s == 0.0 and result.flat.hi_s == pytest.approx(0.15)
    assert result.flat.spread < 0.002
    assert result.delay_s == pytest.approx(0.060, abs=0.001)
    # abcc with its release limit (the default config) needs twice the delay.
    assert result.tau_source == "delay"
    assert result.tau_s == pytest.approx(TAU_PER_DELAY_RELEASE_LIMITED * 0.060, abs=0.0015)
    assert result.sweep_tau_s is not None and result.tau_s != result.sweep_tau_s
    out = result.to_dict()
    assert out["flat"] is True and out["delay_s"] == result.delay_s
    assert out["score_spread"] == result.flat.spread
    assert out["flat_range_s"] == [0.0, pytest.approx(0.15)]


def test_a_flat_score_without_a_measured_delay_gives_no_tau() -> None:
    result = calibrate_delay(
        load_config(),
        tau_grid(0.0, 0.15, 0.01, 0.001),
        runner=SurfaceRunner(0.083, curvature=1e-8),
        probe_s=0.0,
    )
    assert result.flat is not None and result.flat.is_flat
    assert result.delay is None and result.tau_s is None and result.tau_source is None
    assert result.sweep_tau_s is not None  # still reported, but not as a choice


def _trials(scores: dict[float, float]) -> list[Trial]:
    return [
        Trial("coarse", tau, score, {}, TrialOutcome(metrics={"fw_rms": score}))
        for tau, score in scores.items()
    ]


def test_flatness_uses_the_noise_of_the_repeats_when_it_exceeds_the_resolution() -> None:
    scores = {0.0: 0.95, 0.02: 0.94, 0.04: 0.915, 0.06: 0.91, 0.08: 0.914, 0.1: 0.94}
    quiet = flatness(_trials(scores), 0.06, [0.91, 0.9101, 0.9099], resolution=0.002)
    assert quiet.band == pytest.approx(0.002)
    assert (quiet.lo_s, quiet.hi_s) == (0.06, 0.06) and not quiet.is_flat
    # The same curve with repeats that scatter by 0.005: 0.04 to 0.08 is within noise.
    noisy = flatness(_trials(scores), 0.06, [0.91, 0.915, 0.905], resolution=0.002)
    assert noisy.noise == pytest.approx(0.005)
    assert noisy.band == pytest.approx(3 * math.sqrt(2) * 0.005)
    assert (noisy.lo_s, noisy.hi_s) == (0.04, 0.08) and noisy.is_flat
    assert noisy.spread == pytest.approx((0.915 - 0.91) / 0.91)


@pytest.mark.parametrize(
    ("controller", "release_rate", "expected_s"),
    [
        ("abcc", 12.0, 0.100),  # the shipped tau_c for the default 50 ms actuator
        ("abcc-paper", 12.0, 0.050),  # the paper's window is the delay itself
        # No limit: the prediction must advance the 2 Hz motion by the delay.
        ("abcc", 0.0, math.tan(2 * math.pi * 2.0 * 0.05) / (2 * math.pi * 2.0)),
    ],
)
def test_tau_for_a_measured_delay_is_what_each_law_needs(
    controller: str, release_rate: float, expected_s: float
) -> None:
    tau = tau_for_delay(0.05, controller, release_rate, 2.0)
    assert tau == pytest.approx(expected_s, rel=1e-9)
    if release_rate == 0.0:
        assert compensated_delay_s(tau, 2.0) == pytest.approx(0.05, rel=1e-9)


# -- on the simulated plant ----------------------------------------------------------


@pytest.fixture(scope="module")
def pool() -> Iterator[SimulatorRunner]:
    with SimulatorRunner() as runner:
        yield runner


def _sweep(
    pool: SimulatorRunner, tau_max_s: float = 0.12, probe_s: float = 0.0, **overrides: object
) -> CalibrationResult:
    pool.stopped_by = None
    return calibrate_delay(
        _sim_config(**overrides),
        tau_grid(0.0, tau_max_s, 0.01, 0.001),
        runner=pool,
        refine_step_s=0.002,
        probe_s=probe_s,
    )


def test_simulated_runs_score_the_passive_seat_as_one_and_measure_every_metric(
    pool: SimulatorRunner,
) -> None:
    result = calibrate_delay(
        _sim_config(), [0.0, 0.04], runner=pool, refine_step_s=0.0, probe_s=0.0, **FAST
    )
    assert result.complete
    assert result.passive is not None and result.passive.score == pytest.approx(1.0)
    for trial in result.trials:
        for key in ("fw_rms", "acc_peak", "acc_pp", "rms_rd", "rd_pp"):
            assert math.isfinite(trial.metrics[key]) and trial.metrics[key] > 0.0
        # A harmonic's peak-to-peak is about twice its peak (an independent sanity check).
        assert trial.metrics["acc_pp"] == pytest.approx(2 * trial.metrics["acc_peak"], rel=0.25)
    assert result.abc is not None and result.abc.score < 1.0


# The delay itself is measured with abcc's release limit off: the limit is there to hide
# the cost of a mistimed release, and it hides the timing from the sweep as well.
PREDICTION_ONLY = {"controller.release_rate_a_s": 0.0}


def test_default_plant_delay_is_found_between_30_and_60_ms(pool: SimulatorRunner) -> None:
    result = _sweep(pool, **PREDICTION_ONLY)
    # With the limit off the score has a minimum the noise cannot move: a choice.
    assert result.flat is not None and not result.flat.is_flat
    assert result.tau_source == "sweep"
    assert result.tau_s is not None and 0.030 <= result.tau_s <= 0.060
    best = result.best
    zero = next(t for t in result.trials if t.tau_s == 0.0)
    assert best is not None and result.abc is not None
    assert best.score < zero.score
    assert best.score < result.abc.score


def test_chosen_tau_follows_the_plant_delay(pool: SimulatorRunner) -> None:
    delays = (0.02, 0.04, 0.06)
    results = [_sweep(pool, **PREDICTION_ONLY, **{"plant.delay_s": d}) for d in delays]
    taus = [r.tau_s for r in results]
    assert all(t is not None for t in taus)
    # The tool measures: more plant delay moves the optimum the same way...
    assert taus[0] < taus[1] < taus[2]  # type: ignore[operator]
    # ... and the loop delay it stands for (transport delay + the 10 ms coil lag) moves
    # by roughly the plant's difference and sits near the plant's own delay.
    loop = [compensated_delay_s(t, 2.0) for t in taus]  # type: ignore[arg-type]
    assert loop[2] - loop[0] == pytest.approx(0.04, abs=0.015)
    for d, measured in zip(delays, loop, strict=True):
        assert measured == pytest.approx(d + 0.010, abs=0.015)


def test_with_the_release_limit_the_score_is_flat_and_tau_is_set_from_the_measured_delay(
    pool: SimulatorRunner,
) -> None:
    # The default law: the limit delays every release, so the score hardly moves with
    # tau_c (README: 0.904 to 0.906 from 40 to 150 ms) and where its minimum falls is not
    # the delay. That is reported as flat, and tau_c comes from the measured delay.
    result = _sweep(pool, tau_max_s=0.15, probe_s=5.0)
    assert result.flat is not None and result.flat.is_flat
    assert result.flat.hi_s - result.flat.lo_s >= 0.04
    assert result.flat.spread <= 0.005
    assert result.delay_s == pytest.approx(0.050, abs=0.005)
    assert result.tau_source == "delay"
    assert result.tau_s == pytest.approx(TAU_PER_DELAY_RELEASE_LIMITED * result.delay_s, abs=6e-4)
    # The compensator still pays off within the band, against tau_c = 0 and ABC.
    zero = next(t for t in result.trials if t.tau_s == 0.0)
    assert result.best is not None and result.abc is not None
    assert result.best.score < zero.score and result.best.score < result.abc.score


def test_daemon_runs_reproduce_the_simulator_and_end_at_zero_amps() -> None:
    config = _sim_config()
    grid = [0.0, 0.02, 0.04]
    kw: dict[str, Any] = {"settle_s": 1.0, "measure_s": 2.0, "refine_step_s": 0.0}
    kw.update(probe_s=3.0, repeats=1)
    with SimulatorRunner(workers=1) as sim:
        fast = calibrate_delay(config, grid, runner=sim, **kw)
    with DaemonRunner(pause_s=0.0, handle_signals=False) as daemon:
        slow = calibrate_delay(config, grid, runner=daemon, **kw)
    assert slow.complete
    # The identification trial is the daemon's on both runners: the same record.
    assert fast.delay is not None and slow.delay == fast.delay
    assert slow.probe is not None
    assert slow.probe.final_current_a == 0.0 and not slow.probe.amplifier_enabled_at_exit
    # Two ways to run the same loop: the compiled whole-run simulator and the daemon
    # stepping the sim backend tick by tick on the virtual clock.
    for a, b in zip(fast.trials, slow.trials, strict=True):
        assert a.tau_s == b.tau_s
        assert b.metrics["fw_rms"] == pytest.approx(a.metrics["fw_rms"], rel=1e-9)
        assert b.metrics["rms_rd"] == pytest.approx(a.metrics["rms_rd"], rel=1e-9)
    for trial in (*slow.trials, *slow.repeats, slow.passive, slow.abc):
        assert trial is not None
        assert trial.outcome.final_current_a == 0.0
        assert not trial.outcome.amplifier_enabled_at_exit


def test_stop_during_a_daemon_run_ends_the_sweep_safely_with_the_partial_table() -> None:
    config = _sim_config()
    runs = {"ticks": 0}

    def hook(tick: int) -> None:
        runs["ticks"] += 1
        # Stop in the middle of the fourth run (passive, abc, 0 ms, then 20 ms).
        if runs["ticks"] == 3 * 3000 + 1500:
            runner.stop.set("SIGINT")

    runner = DaemonRunner(pause_s=0.0, handle_signals=False, tick_hook=hook)
    with runner:
        result = calibrate_delay(
            config,
            [0.0, 0.02, 0.04],
            runner=runner,
            settle_s=1.0,
            measure_s=2.0,
            refine_step_s=0.0,
            probe_s=0.0,
        )
    assert not result.complete and result.stopped_by == "SIGINT"
    assert [t.tau_s for t in result.trials] == [0.0, 0.02]
    interrupted = result.trials[1]
    assert interrupted.outcome.stopped_by == "SIGINT" and interrupted.score == math.inf
    assert result.tau_s == 0.0  # chosen among the complete runs only
    for trial in (*result.trials, result.passive, result.abc):
        assert trial is not None and trial.outcome.final_current_a == 0.0


def test_stop_during_the_identification_trial_ends_safely_with_no_sweep_and_no_delay() -> None:
    config = _sim_config()

    def hook(tick: int) -> None:
        if tick == 2500:  # in the middle of the pattern (1 s at 0 A, then 3 s)
            runner.stop.set("SIGINT")

    runner = DaemonRunner(pause_s=0.0, handle_signals=False, tick_hook=hook)
    with runner:
        result = calibrate_delay(
            config, [0.0, 0.02], runner=runner, probe_s=3.0, probe_settle_s=1.0, **FAST
        )
    assert not result.complete and result.stopped_by == "SIGINT"
    assert result.probe is not None and result.probe.stopped_by == "SIGINT"
    assert result.probe.final_current_a == 0.0 and not result.probe.amplifier_enabled_at_exit
    assert result.delay is None and result.delay_error is not None
    assert result.passive is None and not result.trials  # nothing ran after the stop
    assert result.tau_s is None


# -- writing tau_c into a config -----------------------------------------------------


def set_tau_in_yaml(text: str, tau_s: float) -> str:
    """The edit ``calibrate-delay --write-config`` makes (seatctl.commands.calibrate_delay)."""
    return edit_yaml_text(
        text,
        {"controller.tau_c_s": float(format_tau(tau_s))},
        where="c.yaml",
        added_comment="measured by seatctl calibrate-delay",
    )


def test_tau_is_formatted_without_float_noise() -> None:
    assert format_tau(0.043000000000000003) == "0.043"
    assert format_tau(0.04) == "0.040"
    assert format_tau(0.0) == "0.000"
    assert format_tau(0.0425) == "0.0425"


def test_packaged_config_changes_only_on_the_tau_line() -> None:
    text = default_config_path().read_text(encoding="utf-8")
    edited = set_tau_in_yaml(text, 0.043)
    old_lines, new_lines = text.splitlines(), edited.splitlines()
    assert len(old_lines) == len(new_lines)
    changed = [(a, b) for a, b in zip(old_lines, new_lines, strict=True) if a != b]
    assert len(changed) == 1
    old, new = changed[0]
    key, _, rest = old.partition(":")
    assert key == "  tau_c_s"
    _value, hash_, comment = rest.partition("#")
    assert new.startswith("  tau_c_s: 0.043")
    if hash_:  # the comment survives, in its column
        assert new.endswith("#" + comment) and new.index("#") == old.index("#")
    assert yaml.safe_load(edited)["controller"]["tau_c_s"] == 0.043


def test_value_is_replaced_with_its_comment_in_place() -> None:
    text = "controller:\n  name: abcc\n  tau_c_s: 0.04    # the paper's value\n  k1: 10\n"
    edited = set_tau_in_yaml(text, 0.052)
    assert edited == "controller:\n  name: abcc\n  tau_c_s: 0.052   # the paper's value\n  k1: 10\n"


def test_key_is_added_to_a_controller_block_without_it() -> None:
    text = (
        "# rig config\nplant:\n    mass_kg: 70   # driver\ncontroller:\n    name: abcc\n"
        "    # gains\n    k1: 12\n\n# next section\nwatchdog:\n    i_max_a: 1.5\n"
    )
    edited = set_tau_in_yaml(text, 0.038)
    assert any(line.startswith("    tau_c_s: 0.038") for line in edited.splitlines())
    assert edited.index("tau_c_s") < edited.index("# next section")
    for line in text.splitlines():
        assert line in edited.splitlines()  # nothing else lost or changed
    parsed = yaml.safe_load(edited)
    assert parsed["controller"] == {"name": "abcc", "k1": 12, "tau_c_s": 0.038}
    assert parsed["watchdog"] == {"i_max_a": 1.5}


def test_controller_block_is_appended_to_a_minimal_file(tmp_path: Path) -> None:
    for text in ("plant:\n  mass_kg: 80\n", "plant:\n  mass_kg: 80", "", "# empty\n"):
        edited = set_tau_in_yaml(text, 0.045)
        assert edited.startswith(text)
        parsed = yaml.safe_load(edited)
        assert parsed["controller"] == {"tau_c_s": 0.045}
        path = tmp_path / "c.yaml"
        path.write_text(edited, encoding="utf-8")
        assert load_config(path).controller.tau_c_s == 0.045


def test_null_controller_and_crlf_files_are_edited_in_their_own_style() -> None:
    edited = set_tau_in_yaml("controller:   # defaults\nplant: {}\n", 0.03)
    assert yaml.safe_load(edited)["controller"] == {"tau_c_s": 0.03}
    assert "# defaults" in edited
    crlf = "controller:\r\n  name: abcc\r\n  tau_c_s: 0.040\r\n"
    assert set_tau_in_yaml(crlf, 0.05) == "controller:\r\n  name: abcc\r\n  tau_c_s: 0.05\r\n"


def test_a_file_ruamel_cannot_reproduce_is_refused_naming_it() -> None:
    # Mixed indentation: a round trip would re-indent lines the edit does not touch.
    text = "plant:\n  mass_kg: 70\ncontroller:\n    name: abcc\n"
    with pytest.raises(UsageError, match=r"c\.yaml: cannot edit this file"):
        set_tau_in_yaml(text, 0.04)


def test_nested_tau_keys_elsewhere_are_left_alone() -> None:
    text = "extra:\n  tau_c_s: 1\ncontroller:\n  name: abcc\n"
    parsed = yaml.safe_load(set_tau_in_yaml(text, 0.02))
    assert parsed["extra"] == {"tau_c_s": 1}
    assert parsed["controller"]["tau_c_s"] == 0.02


def test_flow_style_controller_is_edited_in_flow_style() -> None:
    # The hand-written editor refused flow style; ruamel.yaml keeps it.
    edited = set_tau_in_yaml("controller: {name: abcc, tau_c_s: 0.04}  # rig\n", 0.05)
    assert edited == "controller: {name: abcc, tau_c_s: 0.05}  # rig\n"


def test_compensated_delay_inverts_the_prediction_phase_advance() -> None:
    # Carry v = cos(w t) ahead as v + tau a and measure the phase lead by a fit.
    w = 2 * math.pi * 2.0
    t = np.linspace(0.0, 1.0, 10001)
    tau = 0.05
    predicted = np.cos(w * t) + tau * (-w * np.sin(w * t))
    (a, b), *_ = np.linalg.lstsq(np.column_stack([np.cos(w * t), np.sin(w * t)]), predicted,
                                 rcond=None)  # fmt: skip
    lead_s = math.atan2(-b, a) / w
    assert compensated_delay_s(tau, 2.0) == pytest.approx(lead_s, rel=1e-9)
    assert compensated_delay_s(1e-6, 2.0) == pytest.approx(1e-6, rel=1e-6)
