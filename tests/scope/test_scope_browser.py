"""The scope's page in a real headless browser, on a real daemon and on a recording.

``seatctl run`` (sim backend, real time, or the UDP backend against ``seatctl
fake-target``) and ``seatctl scope`` run as child processes; the checks read the page's
own DOM (``data-metric``, ``data-watchdog``) and its chart data (``scopeStats``,
``scopeCharts``). Screenshots go to the test's folder (and ``$SEATCTL_SCOPE_SCREENSHOTS``).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
from scope_support import (
    Child,
    Scope,
    browser,
    free_udp_port,
    metric,
    page_stats,
    run_args,
    save_screenshot,
    seatctl_cmd,
    wait_for,
    watchdog_text,
)

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def test_live_page_shows_samples_at_once_and_the_summarys_fw_rms(tmp_path: Path) -> None:
    sock = tmp_path / "telemetry.sock"
    scope = Scope(["--socket", str(sock)])
    try:
        with browser() as driver:
            driver.get(scope.url)
            wait_for(lambda: page_stats(driver)["mode"] == "live", 30, "the page to load")
            status = driver.find_element("css selector", "#status").text
            assert "waiting" in status, status  # no daemon yet, and the page says so
            daemon = Child(run_args(sock, "--duration", "12"))
            try:
                daemon.wait_activated()
                wait_for(lambda: page_stats(driver)["samples"] > 0, 30, "the first samples")
                first_sample_after_s = time.time() - daemon.activated_unix_s
                summary = daemon.summary()
            finally:
                daemon.kill()
            wait_for(lambda: "waiting" in driver.find_element("css selector", "#status").text,
                     10, "the page to see the daemon stop")  # fmt: skip
            stats = page_stats(driver)
            chart_t = driver.execute_script("return scopeCharts.acc.data[0]")
            save_screenshot(driver, tmp_path / "scope-live.png")
            page_fw = metric(driver, "fw_rms")
            page_seat = metric(driver, "seat")
            page_i_mean = metric(driver, "i_mean")
    finally:
        scope.stop()
    print(f"first sample on the page {first_sample_after_s * 1e3:.0f} ms after 'activated'")
    assert first_sample_after_s < 1.0
    # 12 s at 200 samples/s reached the page; the chart holds the last 10 s of them.
    assert stats["samples"] >= 0.9 * 12 * 200
    assert 9.0 < chart_t[-1] - chart_t[0] <= 10.0
    assert stats["framesDrawn"] >= 20 * 8  # >= 20 frames/s for most of the run
    # Same window (fresh samples after metrics.skip_s), same code: the page shows 4 digits.
    assert page_fw == pytest.approx(summary["fw_rms"], rel=0.01)
    assert page_seat == pytest.approx(summary["seat"], rel=0.01)
    assert page_i_mean == pytest.approx(summary["i_mean"], rel=0.01)


def test_stopped_sensor_stream_shows_as_a_trip_within_200_ms(tmp_path: Path) -> None:
    sock = tmp_path / "telemetry.sock"
    host_port, target_port = free_udp_port(), free_udp_port()
    link = ["--config", str(CONFIGS / "rig-udp.yaml"),
            "--set", f"backend.udp.bind=127.0.0.1:{host_port}",
            "--set", f"backend.udp.peer=127.0.0.1:{target_port}"]  # fmt: skip
    status = tmp_path / "target.jsonl"
    fake = subprocess.Popen(
        [*seatctl_cmd(), "fake-target", *link, "--status-file", str(status)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    scope = Scope(["--socket", str(sock)])
    daemon = Child(["run", *link, "--backend", "udp", "--duration", "30", "--json",
                    "--set", f"runtime.telemetry_socket={sock}"])  # fmt: skip
    try:
        with browser() as driver:
            driver.get(scope.url)
            daemon.wait_activated()
            wait_for(lambda: page_stats(driver)["samples"] > 400, 30, "2 s of samples")
            # (A busy VM may have tripped it on a stall already: wait for the re-arm.)
            wait_for(lambda: watchdog_text(driver).startswith("armed"), 30, "an armed watchdog")
            trips_before = len(page_stats(driver)["trips"])
            # The page notes, on its own clock, when the watchdog element turns latched.
            driver.execute_script(
                "const el = document.querySelector('[data-watchdog]');"
                "window.latchedAt = null;"
                "new MutationObserver(() => { if (window.latchedAt === null &&"
                " el.textContent.startsWith('latched')) window.latchedAt = Date.now(); })"
                ".observe(el, {childList: true, characterData: true, subtree: true});"
            )
            stopped_unix_ms = time.time() * 1e3
            os.kill(fake.pid, signal.SIGSTOP)  # the target's sensor stream stops
            try:
                wait_for(lambda: driver.execute_script("return window.latchedAt") is not None,
                         10, "the trip on the page")  # fmt: skip
                shown_after_ms = driver.execute_script("return window.latchedAt") - stopped_unix_ms
                text = watchdog_text(driver)
                wait_for(lambda: len(page_stats(driver)["trips"]) > trips_before, 5, "the trip log")
                trips = page_stats(driver)["trips"]
                save_screenshot(driver, tmp_path / "scope-trip.png")
            finally:
                os.kill(fake.pid, signal.SIGCONT)
    finally:
        daemon.proc.send_signal(signal.SIGTERM)
        daemon.finish()
        scope.stop()
        fake.terminate()
        fake.wait(10)
    print(f"trip shown on the page {shown_after_ms:.0f} ms after the stream stopped")
    assert text.startswith("latched stale"), text
    assert trips[trips_before][1] == "stale"
    assert shown_after_ms < 200.0


def test_recording_opens_with_a_time_slider(tmp_path: Path) -> None:
    record = tmp_path / "run.h5"
    args = ["run", "--backend", "sim", "--clock", "virtual", "--duration", "12"]
    args += ["--record", str(record), "--json"]
    made = subprocess.run([*seatctl_cmd(), *args], capture_output=True, text=True, timeout=300)
    assert made.returncode == 0, made.stderr
    summary = json.loads(made.stdout)
    scope = Scope([str(record)])
    try:
        with browser() as driver:
            driver.get(scope.url)
            wait_for(lambda: metric(driver, "t") is not None, 60, "the recording's figures")
            assert metric(driver, "fw_rms") == pytest.approx(summary["fw_rms"], rel=0.01)
            slider = driver.find_element("css selector", "#slider")
            assert float(slider.get_attribute("max")) == pytest.approx(12.0, abs=0.01)
            live, passive = driver.execute_script(
                "return [scopeSpectrum.data[1], scopeSpectrum.data[2]]"
            )
            assert sum(v is not None for v in live) > 10
            assert sum(v is not None for v in passive) > 10  # the model's curve beside it
            driver.execute_script(
                "const s = document.querySelector('#slider'); s.value = 4;"
                "s.dispatchEvent(new Event('input'));"
            )
            wait_for(lambda: abs((metric(driver, "t") or 0) - 4.0) < 0.01, 10, "t = 4 s")
            chart_t = driver.execute_script("return scopeCharts.acc.data[0]")
            save_screenshot(driver, tmp_path / "scope-recording.png")
    finally:
        scope.stop()
    assert chart_t[0] == pytest.approx(0.0, abs=0.01)
    assert chart_t[-1] == pytest.approx(4.0, abs=0.01)


@pytest.mark.slow
def test_page_keeps_up_for_60_s(tmp_path: Path) -> None:
    sock = tmp_path / "telemetry.sock"
    scope = Scope(["--socket", str(sock)])
    daemon = Child(run_args(sock, "--duration", "70"))
    lags: list[float] = []
    try:
        with browser() as driver:
            driver.get(scope.url)
            daemon.wait_activated()
            wait_for(lambda: page_stats(driver)["samples"] > 0, 30, "the first samples")
            start = page_stats(driver)
            t0 = time.monotonic()
            while time.monotonic() - t0 < 60.0:
                time.sleep(5.0)
                stats = page_stats(driver)
                # Backlog = how far the page's newest sample is behind the daemon's time.
                lags.append(stats["lagS"])
                points = len(driver.execute_script("return scopeCharts.acc.data[0]"))
                assert points <= 10 * 200 + 20
            end = page_stats(driver)
            save_screenshot(driver, tmp_path / "scope-60s.png")
    finally:
        daemon.kill()
        scope.stop()
    elapsed_s = time.monotonic() - t0
    rate = (end["samples"] - start["samples"]) / elapsed_s
    fps = (end["framesDrawn"] - start["framesDrawn"]) / elapsed_s
    print(f"60 s: {rate:.0f} samples/s, {fps:.1f} frames/s, frame lag max {max(lags):.3f} s")
    assert rate > 150
    assert fps >= 20 * 0.75
    assert max(lags) < 1.0  # no growing backlog: every frame is fresh
