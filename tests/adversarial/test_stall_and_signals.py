"""Issue 12, items 2 and 4, replayed against the real daemon: a stall, and signals.

**Signals.** Every signal whose default action ends the process (SIGHUP from an ssh
disconnect, SIGUSR1, SIGQUIT, ...) must end in the safe stop: 0 A and the amplifier
disabled (as the sim amplifier itself logged it, ``SEATCTL_SIM_APPLIED_LOG``), the
recording closed, the summary printed, exit 0. Before the fix SIGHUP and SIGUSR1 killed
the daemon with the amplifier enabled at up to 2 A, and two SIGINTs 20 ms apart gave exit
130 and no summary.

**Stall.** ``kill -STOP`` for 2 s, then ``kill -CONT``: before the fix the first command
after the resume carried current computed from a sample about 1.75 s old (UDP) and no trip
was counted. Now the stall latches the watchdog: the first write after it is 0 A, the
samples queued during it are thrown away, and current comes back only after the usual
run of fresh ticks; the summary reports one stall, not thousands of missed slots.
"""

from __future__ import annotations

import json
import signal
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from seatctl_children import (
    REPO,
    AmplifierEvent,
    Daemon,
    child_env,
    loopback_link_args,
    read_applied_log,
    read_json_lines,
    warm_kernels,
)

from drivers.sim import APPLIED_LOG_ENV
from seatctl.io.recording import read_recording
from seatctl.runtime.stop_signals import TERMINATING_SIGNALS, signal_name

#: The passive law at a constant current makes "armed" and "latched" visible as 1 A / 0 A.
PASSIVE = ["--set", "controller.name=passive", "--set", "controller.passive_current_a=1.0"]
#: The signals the review used, kept in the quick suite; the slow test sends every one.
REVIEWED = (signal.SIGHUP, signal.SIGUSR1, signal.SIGQUIT, signal.SIGPIPE)
STALL_S = 2.0
#: The re-arm run is 20 fresh ticks of 1 ms: no real stream delivers them faster than this.
REARM_FLOOR_S = 0.015


@pytest.fixture(scope="module")
def kernels_cached() -> None:
    warm_kernels()


@pytest.fixture
def processes() -> Iterator[list[Daemon]]:
    started: list[Daemon] = []
    yield started
    for process in started:
        process.kill()


def _start_sim(
    tmp_path: Path, processes: list[Daemon], *extra: str, activate: bool = True
) -> tuple[Daemon, Path, Path]:
    record = tmp_path / "run.h5"
    applied = tmp_path / "amplifier.log"
    daemon = Daemon(
        ["run", "--backend", "sim", "--json", "--record", str(record), *PASSIVE, *extra],
        child_env(**{APPLIED_LOG_ENV: str(applied)}),
    )
    processes.append(daemon)
    if activate:
        daemon.wait_activated()
    return daemon, record, applied


def _assert_safe_stop(
    name: str, code: int, out: str, err: str, applied: Path, record: Path | None
) -> dict[str, object]:
    assert code == 0, err[-3000:]
    payload: dict[str, object] = json.loads(out)
    assert payload["stopped_by"] == name
    assert payload["final_current_a"] == 0.0
    assert payload["amplifier_enabled_at_exit"] is False
    events = read_applied_log(applied)
    assert events, "the sim amplifier logged nothing"
    assert events[-1].kind == "safe" and events[-1].enabled is False
    if record is not None:
        recording = read_recording(record)
        assert recording.complete
        assert len(recording) == payload["ticks"]
    return payload


def _wait_ticking(daemon: Daemon, applied: Path) -> None:
    """Until the sim amplifier carried the passive law's 1 A: the loop has ticked.

    "activated" is logged before the first tick, and a fixed wait after it proves nothing
    on a loaded host: a signal that lands before any tick gives a summary with 0 ticks.
    """
    deadline = time.monotonic() + 60.0
    while not any(e.kind == "write" and e.applied_a == 1.0 for e in read_applied_log(applied)):
        assert daemon.proc.poll() is None, "the daemon ended before it ticked"
        assert time.monotonic() < deadline, "the loop never put 1 A on the amplifier"
        time.sleep(0.005)


def _signal_stops_safely(sig: int, tmp_path: Path, processes: list[Daemon]) -> None:
    daemon, record, applied = _start_sim(tmp_path, processes)
    _wait_ticking(daemon, applied)
    daemon.proc.send_signal(sig)
    code, out, err = daemon.finish(timeout_s=30.0)
    payload = _assert_safe_stop(signal_name(sig), code, out, err, applied, record)
    assert int(payload["ticks"]) > 0  # type: ignore[call-overload]


@pytest.mark.usefixtures("kernels_cached")
@pytest.mark.parametrize("sig", REVIEWED, ids=[signal_name(s) for s in REVIEWED])
def test_reviewed_signals_stop_safely(sig: int, tmp_path: Path, processes: list[Daemon]) -> None:
    _signal_stops_safely(sig, tmp_path, processes)


@pytest.mark.slow
@pytest.mark.usefixtures("kernels_cached")
@pytest.mark.parametrize(
    "sig",
    [s for s in TERMINATING_SIGNALS if s not in REVIEWED],
    ids=[signal_name(s) for s in TERMINATING_SIGNALS if s not in REVIEWED],
)
def test_every_terminating_signal_stops_safely(
    sig: int, tmp_path: Path, processes: list[Daemon]
) -> None:
    _signal_stops_safely(sig, tmp_path, processes)


def _after_enable(applied: Path) -> list[AmplifierEvent]:
    """The sim amplifier's events after it was enabled (activation's own "safe" precedes
    that)."""
    events = read_applied_log(applied)
    enabled = [i for i, e in enumerate(events) if e.kind == "enable"]
    return events[enabled[0] + 1 :] if enabled else []


@pytest.mark.usefixtures("kernels_cached")
@pytest.mark.parametrize(
    "second", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP], ids=["SIGINT", "SIGTERM", "SIGHUP"]
)
def test_second_signal_during_the_stop_keeps_the_summary(
    second: int, tmp_path: Path, processes: list[Daemon]
) -> None:
    daemon, record, applied = _start_sim(tmp_path, processes)
    _wait_ticking(daemon, applied)
    daemon.proc.send_signal(signal.SIGINT)
    # The second signal must come once the stop is under way, not merely 20 ms later: a
    # daemon off the CPU for those 20 ms has both pending, and Python runs the handlers in
    # ascending signal number, so SIGHUP would be recorded first. The sim amplifier's
    # "safe" (0 A, disabled) is the stop's first step; close, metrics and the summary
    # follow, and they are what a second signal must not interrupt.
    deadline = time.monotonic() + 30.0
    while not any(e.kind == "safe" for e in _after_enable(applied)):
        if daemon.proc.poll() is not None:
            break  # gone already: the checks below say whether it stopped safely
        assert time.monotonic() < deadline, "SIGINT never started the safe stop"
        time.sleep(0.002)
    daemon.proc.send_signal(second)
    time.sleep(0.02)
    daemon.proc.send_signal(second)
    code, out, err = daemon.finish(timeout_s=30.0)
    _assert_safe_stop("SIGINT", code, out, err, applied, record)


@pytest.mark.usefixtures("kernels_cached")
def test_signal_during_activation_stops_before_anything_is_enabled(
    tmp_path: Path, processes: list[Daemon]
) -> None:
    # A 5 s offset window: the signal lands while the sensors are still being zeroed.
    daemon, _record, applied = _start_sim(
        tmp_path, processes, "--set", "estimator.offset_window_s=5", activate=False
    )
    deadline = time.monotonic() + 120
    while not any(e.kind == "write" for e in read_applied_log(applied)):
        assert daemon.proc.poll() is None and time.monotonic() < deadline, "no activation"
        time.sleep(0.01)
    daemon.proc.send_signal(signal.SIGHUP)
    code, out, err = daemon.finish(timeout_s=30.0)
    payload = _assert_safe_stop("SIGHUP", code, out, err, applied, None)
    assert payload["ticks"] == 0
    assert all(e.kind != "enable" for e in read_applied_log(applied))


# -- a stall -------------------------------------------------------------------------


def _stall(daemon: Daemon) -> float:
    """``kill -STOP``, wait, ``kill -CONT``; returns the monotonic time of the resume."""
    daemon.proc.send_signal(signal.SIGSTOP)
    time.sleep(STALL_S)
    resumed = time.monotonic()
    daemon.proc.send_signal(signal.SIGCONT)
    return resumed


def _assert_stall_summary(payload: dict[str, object]) -> None:
    trips = payload["watchdog_trips"]
    timing = payload["timing"]
    assert isinstance(trips, dict) and isinstance(timing, dict)
    # At least the one stall made here: a loaded 2-core VM can add a short one of its own.
    assert trips["stall"] >= 1, trips
    assert timing["stalls"] >= 1, timing
    assert 0.5 * STALL_S < timing["longest_stall_s"] < 10 * STALL_S
    # One stall of about 2 s, not 2000 missed slots or overruns.
    assert timing["missed_slots"] < 0.5 * STALL_S / 0.001, timing
    print(
        f"\nstall: {timing['longest_stall_s']:.3f} s, {timing['stalls']} stall(s), trips {trips}, "
        f"missed slots {timing['missed_slots']}, overruns {timing['overruns']}"
    )


def _sim_current_at(events: list[AmplifierEvent], t_s: float) -> float:
    """What the sim amplifier applied at ``t_s`` (its log holds only the changes)."""
    value = 0.0
    for e in events:
        if e.t_s > t_s:
            break
        value = e.applied_a if e.kind == "write" else 0.0
    return value


def _wait_until(condition: Callable[[], bool], what: str, timeout_s: float = 10.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, what
        time.sleep(0.005)


@pytest.mark.usefixtures("kernels_cached")
def test_stall_on_the_sim_backend_latches_zero_amps_until_rearmed(
    tmp_path: Path, processes: list[Daemon]
) -> None:
    daemon, _record, applied = _start_sim(tmp_path, processes)

    def armed_for_50_ms() -> bool:
        events = read_applied_log(applied)
        return _sim_current_at(events, time.monotonic()) == 1.0 and (
            time.monotonic() - events[-1].t_s > 0.05
        )

    _wait_until(armed_for_50_ms, "never armed: is the machine overloaded?")
    resumed = _stall(daemon)

    def rearmed() -> bool:
        return any(
            e.t_s > resumed and e.kind == "write" and e.applied_a == 1.0
            for e in read_applied_log(applied)
        )

    _wait_until(rearmed, "never re-armed after the stall")
    daemon.proc.send_signal(signal.SIGTERM)
    code, out, err = daemon.finish(timeout_s=30.0)
    payload = _assert_safe_stop("SIGTERM", code, out, err, applied, None)
    events = read_applied_log(applied)
    after = [e for e in events if e.t_s > resumed]
    # 1 A before the stop; 0 A from the first write after the resume (the amplifier logs
    # only changes) until the re-arm run of fresh ticks is over.
    assert after[0].kind == "write" and after[0].applied_a == 0.0, after[:3]
    window = [e for e in after if e.t_s <= resumed + REARM_FLOOR_S]
    assert all(e.applied_a == 0.0 for e in window), window
    energised = next(e for e in after if e.kind == "write" and e.applied_a != 0.0)
    print(f"\nsim: 0 A after the resume, 1 A again {energised.t_s - resumed:.4f} s after it")
    assert energised.t_s - resumed >= REARM_FLOOR_S
    _assert_stall_summary(payload)


@pytest.mark.usefixtures("kernels_cached")
def test_stall_on_udp_discards_the_backlog_and_latches_zero_amps(
    tmp_path: Path, processes: list[Daemon]
) -> None:
    config = str(REPO / "configs" / "rig-udp.yaml")
    link = loopback_link_args()
    status = tmp_path / "fake.jsonl"
    fake = Daemon(
        ["fake-target", "--config", config, *PASSIVE, *link, "--status-file", str(status),
         "--duration", "120"],
        child_env(),
    )  # fmt: skip
    processes.append(fake)
    deadline = time.monotonic() + 120
    while not any(e["event"] == "start" for e in read_json_lines(status)):
        assert fake.proc.poll() is None and time.monotonic() < deadline, "fake did not start"
        time.sleep(0.05)
    daemon = Daemon(
        ["run", "--config", config, "--backend", "udp", "--json", *PASSIVE, *link],
        child_env(),
    )
    processes.append(daemon)
    daemon.wait_activated()
    time.sleep(0.5)
    resumed = _stall(daemon)

    def rearmed() -> bool:
        return any(
            e["event"] == "applied" and e["t"] > resumed and e["current_a"] > 0.0
            for e in read_json_lines(status)
        )

    _wait_until(rearmed, "never re-armed after the stall")
    daemon.proc.send_signal(signal.SIGTERM)
    code, out, err = daemon.finish(timeout_s=30.0)
    fake.proc.send_signal(signal.SIGTERM)
    fake.finish(timeout_s=30.0)
    assert code == 0, err[-3000:]
    payload = json.loads(out)
    assert payload["stopped_by"] == "SIGTERM"
    events = [e for e in read_json_lines(status) if e["event"] == "applied"]
    # During the stall the fake's heartbeat dropped to 0 A; after the resume no current
    # may flow before the re-arm run of fresh samples (the old code sent 1 A at once).
    after = [e for e in events if e["t"] > resumed]
    energised = [e for e in after if e["current_a"] > 0.0]
    assert energised, "never re-armed after the stall"
    print(f"\nudp: current again {energised[0]['t'] - resumed:.4f} s after the resume")
    assert energised[0]["t"] - resumed >= REARM_FLOOR_S
    _assert_stall_summary(payload)


@pytest.mark.usefixtures("kernels_cached")
def test_hangup_during_a_real_time_calibration_trial_stops_it_safely(
    tmp_path: Path, processes: list[Daemon]
) -> None:
    # calibrate-delay on a backend runs each trial through the daemon: same guarantee.
    applied = tmp_path / "amplifier.log"
    sweep = Daemon(
        ["calibrate-delay", "--sequential", "--set", "runtime.clock=real",
         "--tau-min", "0", "--tau-max", "0.04", "--tau-step", "0.02", "--refine-step", "0",
         "--settle", "1", "--measure", "2", "--pause", "0.2", "--json"],
        child_env(**{APPLIED_LOG_ENV: str(applied)}),
    )  # fmt: skip
    processes.append(sweep)
    deadline = time.monotonic() + 120
    while not any(e.kind == "enable" for e in read_applied_log(applied)):
        assert sweep.proc.poll() is None and time.monotonic() < deadline, "no trial started"
        time.sleep(0.02)
    time.sleep(0.3)  # inside the first trial, the amplifier enabled
    sweep.proc.send_signal(signal.SIGHUP)
    code, out, err = sweep.finish(timeout_s=60.0)
    assert code == 130, err[-3000:]  # an interrupted sweep, with its partial table
    payload = json.loads(out)
    assert payload["complete"] is False and payload["stopped_by"] == "SIGHUP"
    events = read_applied_log(applied)
    assert events[-1].kind == "safe" and events[-1].enabled is False
