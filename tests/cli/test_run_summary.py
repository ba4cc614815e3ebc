"""``seatctl run --backend sim --duration 10``: real time, exit 0, the summary (issue 4).

Also the launch-to-first-tick figure: the test notes CLOCK_MONOTONIC just before it
starts the process and the daemon reports, on the same clock, when its first control tick
wrote; the daemon's own ``startup_s`` (from the kernel's record of when the process was
created) must agree. The VM is shared and noisy, so only a generous bound is asserted;
the measured figure is printed (``pytest -s``) for the README.
"""

from __future__ import annotations

import subprocess
import time

import pytest
from seatctl_children import child_env, json_payload, seatctl_command

TEN_S = ["run", "--backend", "sim", "--duration", "10"]


@pytest.mark.slow
@pytest.mark.usefixtures("warm_caches")
def test_ten_second_run_prints_the_summary_and_exits_0() -> None:
    started = time.monotonic()
    done = subprocess.run(
        [*seatctl_command(), *TEN_S],
        env=child_env(),
        capture_output=True,
        text=True,
        timeout=120,
    )
    wall_s = time.monotonic() - started
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert lines[0].startswith(
        "seatctl run: abcc on sim (real clock), 10000 ticks, stopped by "
        "duration, final current 0.000 A, amplifier disabled"
    )
    for expected in (
        "metrics:",
        "  fw_rms",
        "  vdv",
        "  seat",
        "timing (this machine):",
        "  wake ",
        "  compute ",
        "  overruns ",
        "watchdog trips: nonfinite 0",
    ):
        assert any(line.startswith(expected) for line in lines), (expected, done.stdout)
    # Absolute deadlines: 10000 periods cannot pass in less than 10 s of real time.
    assert 9.9 < wall_s < 90.0


@pytest.mark.slow
@pytest.mark.usefixtures("warm_caches")
def test_ten_second_run_json_counts_10000_ticks_and_first_tick_comes_quickly() -> None:
    launched = time.monotonic()
    done = subprocess.run(
        [*seatctl_command(), *TEN_S, "--json"],
        env=child_env(),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    payload = json_payload(done.stdout)
    assert payload["ticks"] == 10000
    assert payload["stopped_by"] == "duration"
    assert payload["clock"] == "real"
    assert payload["final_current_a"] == 0.0
    assert payload["amplifier_enabled_at_exit"] is False
    for key in (
        "fw_rms",
        "vdv",
        "mtvv",
        "crest",
        "rms_rd",
        "acc_pp",
        "rd_pp",
        "acc_peak",
        "seat",
        "i_mean",
    ):
        assert isinstance(payload[key], float), key

    to_activated_s = payload["activated_monotonic_s"] - launched
    to_first_tick_s = payload["first_tick_monotonic_s"] - launched
    print(
        f"\nlaunch to activated {to_activated_s:.3f} s, to first tick {to_first_tick_s:.3f} s,"
        f" daemon's own startup_s {payload['startup_s']:.3f} s"
    )
    assert 0.0 < to_activated_s < to_first_tick_s < 10.0
    # The process was created after `launched` and /proc counts in 10 ms ticks.
    assert 0.0 < payload["startup_s"] <= to_first_tick_s + 0.02
    assert payload["startup_s"] > to_first_tick_s - 1.0
