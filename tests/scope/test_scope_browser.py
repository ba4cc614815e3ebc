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
from typing import Any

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
#: Wraps the page's frame handler to note what the page itself does not keep: the scope
#: server's pace (the longest gap between the send times of consecutive frames; it sends
#: one every 40 ms when it is on the CPU), the page's own (the longest lag of a frame on
#: arrival), the scope's count of frames it dropped for a page that did not keep up, and
#: (once ``watchLatch`` is set) when a frame first showed the watchdog latched, with that
#: frame's lag and gap. These are what the timing-tight checks below are gated on.
PACE_HOOK = """
const hook = {maxGapS: 0, maxLagS: 0, prevSentS: null, framesDropped: 0,
              watchLatch: false, latchedAt: null, latchedLagS: null, latchedGapS: null};
window.paceHook = hook;
const handle = onFrame;
onFrame = (frame) => {
  const nowS = Date.now() / 1000;
  let gapS = null;
  if (frame.sent_unix_s) {
    if (hook.prevSentS !== null) {
      gapS = frame.sent_unix_s - hook.prevSentS;
      hook.maxGapS = Math.max(hook.maxGapS, gapS);
    }
    hook.prevSentS = frame.sent_unix_s;
    hook.maxLagS = Math.max(hook.maxLagS, nowS - frame.sent_unix_s);
  }
  if (frame.health) hook.framesDropped = frame.health.frames_dropped ?? 0;
  handle(frame);
  if (hook.watchLatch && hook.latchedAt === null && frame.sent_unix_s
      && (frame.watchdog || "").startsWith("latched")) {
    hook.latchedAt = Date.now();
    hook.latchedLagS = nowS - frame.sent_unix_s;
    hook.latchedGapS = gapS;
  }
};
"""
#: A scope and a page that kept their pace: no gap between frames, and no lag of a frame
#: on arrival, longer than this [s] (frames are 40 ms apart).
PACED_S = 0.25
#: Display-side hang guards [s]: a 2 s pause of any of daemon, scope, chromium or this
#: test, with room to spare; the tight bounds apply where the pace was kept.
HANG_GUARD_S = 5.0


def _pace(driver: Any) -> dict[str, Any]:
    """The hook's notes (see :data:`PACE_HOOK`)."""
    notes: dict[str, Any] = driver.execute_script("return paceHook")
    return notes


def _paced(notes: dict[str, Any]) -> bool:
    """Scope and page kept their pace."""
    return bool(notes["maxGapS"] < PACED_S and notes["maxLagS"] < PACED_S)


def test_live_page_shows_samples_at_once_and_the_summarys_fw_rms(tmp_path: Path) -> None:
    sock = tmp_path / "telemetry.sock"
    scope = Scope(["--socket", str(sock)])
    try:
        with browser() as driver:
            driver.get(scope.url)
            wait_for(lambda: page_stats(driver)["mode"] == "live", 30, "the page to load")
            driver.execute_script(PACE_HOOK)
            status = driver.find_element("css selector", "#status").text
            assert "waiting" in status, status  # no daemon yet, and the page says so
            daemon = Child(run_args(sock, "--duration", "12"))
            try:
                daemon.wait_activated()
                wait_for(lambda: page_stats(driver)["samples"] > 0, 30, "the first samples")
                # When the page itself took its first samples (its own clock), not when this
                # test next polled it.
                first_ms = driver.execute_script(
                    "return performance.timeOrigin + scopeStats.firstSampleMs"
                )
                first_sample_after_s = first_ms / 1e3 - daemon.activated_unix_s
                summary = daemon.summary()
            finally:
                daemon.kill()
            wait_for(lambda: "waiting" in driver.find_element("css selector", "#status").text,
                     10, "the page to see the daemon stop")  # fmt: skip
            stats = page_stats(driver)
            notes = _pace(driver)
            chart_t = driver.execute_script("return scopeCharts.acc.data[0]")
            save_screenshot(driver, tmp_path / "scope-live.png")
            page_fw = metric(driver, "fw_rms")
            page_seat = metric(driver, "seat")
            page_i_mean = metric(driver, "i_mean")
    finally:
        scope.stop()
    paced = _paced(notes)
    stalled_s = summary["timing"]["longest_stall_s"]
    print(f"first sample on the page {first_sample_after_s * 1e3:.0f} ms after 'activated'; "
          f"{stats['framesDrawn']} frames drawn; scope's longest frame gap "
          f"{notes['maxGapS'] * 1e3:.0f} ms, page's longest lag {notes['maxLagS'] * 1e3:.0f} ms, "
          f"{notes['framesDropped']} frames dropped, daemon's longest stall "
          f"{stalled_s * 1e3:.0f} ms")  # fmt: skip
    # Samples at once: within a second where scope and page kept their pace (plus the
    # daemon's longest stall, which may have held back its first rows); on any host, no
    # hang. (The scope's pace before its first frame is not measured: its connection
    # attempts every 40 ms send nothing.)
    assert first_sample_after_s < HANG_GUARD_S
    if paced:
        assert first_sample_after_s < 1.0 + stalled_s
    # 12 s at 200 samples/s reached the page; the chart holds the last 10 s of them. The
    # scope drops frames, by design, for a page that falls behind (a starved chromium):
    # all of them arrive only where it dropped none, and most of them on any host.
    assert stats["samples"] >= 0.5 * 12 * 200
    if notes["framesDropped"] == 0:
        assert stats["samples"] >= 0.9 * 12 * 200
    assert 9.0 < chart_t[-1] - chart_t[0] <= 10.0
    # The page redraws as frames come: several times a second on any host, and >= 20
    # frames/s for most of the run where scope and page kept their pace.
    assert stats["framesDrawn"] >= 3 * 8
    if paced:
        assert stats["framesDrawn"] >= 20 * 8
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
            driver.execute_script(PACE_HOOK)
            wait_for(lambda: page_stats(driver)["samples"] > 400, 30, "2 s of samples")
            # (A busy VM may have tripped it on a stall already: wait for the re-arm.)
            wait_for(lambda: watchdog_text(driver).startswith("armed"), 30, "an armed watchdog")
            trips_before = len(page_stats(driver)["trips"])
            # From here the hook notes, on the page's clock, the first frame that shows the
            # watchdog latched, with that frame's lag and its gap to the frame before.
            driver.execute_script("paceHook.watchLatch = true;")
            os.kill(fake.pid, signal.SIGSTOP)  # the target's sensor stream stops
            # Stamped once the stream is stopped: a test descheduled between the stamp and
            # the stop cannot lengthen the latency measured from here.
            stopped_unix_ms = time.time() * 1e3
            try:
                wait_for(lambda: _pace(driver)["latchedAt"] is not None, 10, "the trip on the page")
                notes = _pace(driver)
                shown_after_ms = notes["latchedAt"] - stopped_unix_ms

                def stale_shown() -> bool:
                    # (A stall trip of a descheduled loop may come first, or between.)
                    reasons = [r for _, r in page_stats(driver)["trips"][trips_before:]]
                    return "stale" in reasons and watchdog_text(driver).startswith("latched stale")

                wait_for(stale_shown, 10, "the stale trip in the trip log")
                text = watchdog_text(driver)
                trips = page_stats(driver)["trips"][trips_before:]
                save_screenshot(driver, tmp_path / "scope-trip.png")
            finally:
                os.kill(fake.pid, signal.SIGCONT)
    finally:
        daemon.proc.send_signal(signal.SIGTERM)
        daemon.finish()
        scope.stop()
        fake.terminate()
        fake.wait(10)
    reasons = [reason for _, reason in trips]
    print(f"trip shown on the page {shown_after_ms:.0f} ms after the stream stopped; trips "
          f"{reasons}; that frame's lag {notes['latchedLagS'] * 1e3:.0f} ms, gap "
          f"{(notes['latchedGapS'] or 0.0) * 1e3:.0f} ms")  # fmt: skip
    # The stopped stream is a stale trip, shown as such. A loop descheduled for 10 ms
    # (stall_periods) at that moment trips on its stall first and on the stale data just
    # after; nothing else may trip.
    assert text.startswith("latched stale"), text
    assert set(reasons) <= {"stale", "stall"}, reasons
    assert shown_after_ms < HANG_GUARD_S * 1e3
    gap_s = notes["latchedGapS"]
    if reasons[0] == "stale" and notes["latchedLagS"] < 0.05 and gap_s is not None and gap_s < 0.08:
        # Loop (no stall trip first), scope (frames 40 ms apart) and page (that frame's lag)
        # kept their pace through the trip: it is shown within 200 ms of the stop.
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
            driver.execute_script(PACE_HOOK)
            daemon.wait_activated()
            wait_for(lambda: page_stats(driver)["samples"] > 0, 30, "the first samples")
            start = page_stats(driver)
            # The hook's pace notes cover the measured minute only.
            driver.execute_script("paceHook.maxGapS = 0; paceHook.maxLagS = 0;")
            dropped_before = _pace(driver)["framesDropped"]
            t0 = time.monotonic()
            while time.monotonic() - t0 < 60.0:
                time.sleep(5.0)
                stats = page_stats(driver)
                # Backlog = how far the page's newest sample is behind the daemon's time.
                lags.append(stats["lagS"])
                points = len(driver.execute_script("return scopeCharts.acc.data[0]"))
                assert points <= 10 * 200 + 20
            end = page_stats(driver)
            notes = _pace(driver)
            save_screenshot(driver, tmp_path / "scope-60s.png")
    finally:
        daemon.kill()
        scope.stop()
    elapsed_s = time.monotonic() - t0
    rate = (end["samples"] - start["samples"]) / elapsed_s
    fps = (end["framesDrawn"] - start["framesDrawn"]) / elapsed_s
    # The daemon's own pace: run time it covered (its ticks) per second of the minute.
    daemon_pace = (end["lastT"] - start["lastT"]) / elapsed_s
    dropped = notes["framesDropped"] - dropped_before
    print(f"60 s: {rate:.0f} samples/s, {fps:.1f} frames/s, lags {[round(v, 3) for v in lags]} s; "
          f"daemon pace {daemon_pace:.2f}, scope's longest frame gap {notes['maxGapS']:.3f} s, "
          f"page's longest lag {notes['maxLagS']:.3f} s, {dropped} frames dropped")  # fmt: skip
    # No growing backlog: the page's newest frame is as fresh at the end as at the start.
    # A pause of the scope or chromium at one reading makes that one lag high; a page
    # that cannot keep up makes every later one high.
    assert min(lags[-3:]) <= min(lags[:3]) + 0.5, lags
    # On any host the page took the stream and redrew several times a second.
    assert rate > 20
    assert fps >= 2
    if _paced(notes) and dropped == 0 and daemon_pace > 0.9:
        # Daemon, scope and page kept their pace all minute: the full stream arrived
        # (200 samples/s) and was drawn at >= 15 frames/s.
        assert rate > 150
        assert fps >= 20 * 0.75
