"""Issue 12, items 1, 11 and 13a, replayed end to end against the real daemon.

- A dropped decimal point in ``backend.amplifier.offset_v`` (-0.15 -> -15, or -10.5) made
  the far end apply 2.5 A (0.25 A) whatever was commanded: now ``seatctl run``,
  ``seatctl fake-target`` and ``seatctl calibrate-delay`` refuse it with exit 2 before
  anything is energised, and with a valid offset 0 A is 0 A at the fake.
- The CAN board's status frame on a wrong identifier: the daemon ran enabled at up to 2 A
  without a single status decoded. Now a missing or stale status trips the watchdog and
  the far end holds 0 A, at start-up and mid-run.
- A far end that stops hearing the host (its heartbeat timed out, E/S off) while the host
  drives E/S high is a fault, on every transport.
- While the watchdog is latched E/S is low at the far end, not only 0 A, on every
  transport, and high again once it re-arms.
- After a safe stop the fake's last ``applied`` line is the stop's explicit disable.

Each daemon is a real ``seatctl run`` process. The fakes run in this process (so a test
can break them on cue) and reach the daemon over real loopback UDP, a real pty, or
python-can's virtual bus served over socketcand on loopback. What reached the "hardware"
is read from the fake's own log, never from the host.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import can
import pytest
from seatctl_children import child_env, free_udp_port, loopback_link_args, running_fake_target

from drivers.fakes.can_board import FakeCanBoard
from drivers.fakes.far_end import EventLog, FarEnd
from drivers.fakes.serial_board import FakeSerialBoard
from drivers.fakes.socketcand import SocketcandServer
from drivers.fakes.target import FakeTarget
from seatctl.config import load_config
from seatctl.runtime.backends import context_for

REPO = Path(__file__).resolve().parent.parent.parent
CONFIGS = REPO / "configs"
RIG = {kind: CONFIGS / f"rig-{kind}.yaml" for kind in ("udp", "can", "serial")}
COMMAND_A = 1.5
ZERO_TOLERANCE_A = 1e-3
#: Far-end status bits that the CAN board never puts on 0x101's identifier.
WRONG_STATUS_ID = 0x181
# A constant current makes "armed" (1.5 A) and "latched" (0 A) plain in the fake's log. A
# host read waits up to 20 ms for the far end's frame, and a sample is stale at 20 ms: on
# this shared VM a descheduled fake then costs a late tick, not a stale-sensor trip that
# would blur what is tested.
CASE = ["--set", "controller.name=passive", "--set", f"controller.passive_current_a={COMMAND_A}",
        "--set", "runtime.input_timeout_s=0.02", "--set", "watchdog.stale_age_s=0.02"]  # fmt: skip


def _seatctl(*args: str) -> list[str]:
    return [sys.executable, "-m", "seatctl.cli", *args]


# -- item 1: the offset that put 2.5 A on the coil ----------------------------------------


@pytest.mark.parametrize(("offset_v", "makes"), [("-15", "2.5 A"), ("-10.5", "0.25 A")])
@pytest.mark.parametrize("command", ["run", "fake-target", "calibrate-delay"])
def test_an_offset_beyond_the_dac_is_refused_before_anything_is_energised(
    command: str, offset_v: str, makes: str
) -> None:
    args = ["--config", str(RIG["udp"]), "--set", f"backend.amplifier.offset_v={offset_v}"]
    if command == "run":
        args += ["--backend", "udp", "--duration", "1"]
    elif command == "fake-target":
        args += ["--duration", "1"]
    else:
        args += ["--backend", "udp"]
    out = subprocess.run(_seatctl(command, *args), cwd=REPO, env=child_env(), capture_output=True,
                         text=True, timeout=120)  # fmt: skip
    assert out.returncode == 2, out.stderr[-2000:]
    # The message names the key, the DAC range the keys give, and the current it made.
    assert "backend.amplifier.offset_v" in out.stderr
    assert "-10..10 V" in out.stderr and makes in out.stderr
    # Refused at config load: no link was opened, so nothing can have been enabled.
    assert "udp_open" not in out.stderr and "listening on" not in out.stderr


@dataclass
class _Commissioning:
    events: list[dict[str, Any]]
    summary: dict[str, Any]
    stop_t: float


@pytest.fixture(scope="module")
def udp_commissioning(tmp_path_factory: pytest.TempPathFactory) -> _Commissioning:
    """README commissioning step 2 with a measured, non-zero offset: ``seatctl
    fake-target`` and ``seatctl run`` as two processes, 1.5 A, then the safe stop."""
    tmp = tmp_path_factory.mktemp("commissioning")
    link = ["--config", str(RIG["udp"]), "--set", "backend.amplifier.offset_v=0.37",
            *loopback_link_args()]  # fmt: skip
    status = tmp / "fake.jsonl"
    with running_fake_target(link, status):
        run = subprocess.run(_seatctl("run", *link, "--backend", "udp", *CASE,
                                      "--duration", "1.5", "--json"),
                             cwd=REPO, env=child_env(), capture_output=True, text=True,
                             timeout=300)  # fmt: skip
        stop_t = time.monotonic()
        assert run.returncode == 0, run.stderr[-3000:]
        time.sleep(0.3)  # well past the far end's 50 ms heartbeat
    events = [json.loads(line) for line in status.read_text().splitlines()]
    return _Commissioning(events, json.loads(run.stdout), stop_t)


def test_with_a_valid_offset_zero_amps_is_zero_at_the_fake(
    udp_commissioning: _Commissioning,
) -> None:
    applied = [e for e in udp_commissioning.events if e["event"] == "applied"]
    assert any(abs(e["current_a"] - COMMAND_A) <= ZERO_TOLERANCE_A for e in applied), applied
    for e in applied:
        # Every applied current is the commanded 1.5 A or 0 A, each within 1 mA: through a
        # 0.37 V offset, float32 on the wire and the fake's own stage model.
        near = min(abs(e["current_a"] - COMMAND_A), abs(e["current_a"]))
        assert near <= ZERO_TOLERANCE_A, e
    assert udp_commissioning.events[-1]["max_applied_a"] <= COMMAND_A + ZERO_TOLERANCE_A


def test_after_a_safe_stop_the_fakes_last_applied_line_is_the_disable(
    udp_commissioning: _Commissioning,
) -> None:
    events = udp_commissioning.events
    applied = [e for e in events if e["event"] == "applied"]
    last = applied[-1]
    assert last["cause"] == "disabled" and abs(last["current_a"]) <= ZERO_TOLERANCE_A, applied[-3:]
    # The heartbeat still timed out after the host fell silent; it changed nothing applied.
    timeouts = [e for e in events if e["event"] == "heartbeat_timeout"]
    assert timeouts and timeouts[-1]["t"] > last["t"]
    payload = udp_commissioning.summary
    assert payload["final_current_a"] == 0.0 and not payload["amplifier_enabled_at_exit"]


# -- items 11 and 13a on every transport: the far end in this process, the daemon not ------


@dataclass
class _Rig:
    kind: str
    fake: Any
    far: FarEnd
    log: EventLog
    args: list[str]


@contextmanager
def _fake_far_end(kind: str, *fake_overrides: str) -> Iterator[_Rig]:
    """Start the fake of ``kind`` in a thread; yields it with the daemon's arguments."""
    log = EventLog()
    cleanup: list[Callable[[], None]] = []
    fake: Any
    if kind == "udp":
        host_port, target_port = free_udp_port(), free_udp_port()
        sets = [f"backend.udp.bind=127.0.0.1:{host_port}",
                f"backend.udp.peer=127.0.0.1:{target_port}"]  # fmt: skip
        config = load_config(RIG["udp"], [*sets, *fake_overrides])
        fake = FakeTarget(
            context_for(FakeTarget, config),
            ("127.0.0.1", target_port),
            ("127.0.0.1", host_port),
            log,
        )
    elif kind == "can":
        channel = f"adv-amp-{uuid.uuid4().hex[:8]}"
        on_bus = ["backend.can.interface=virtual", f"backend.can.channel={channel}"]
        config = load_config(RIG["can"], [*on_bus, *fake_overrides])
        bus = can.Bus(interface="virtual", channel=channel)
        cleanup.append(bus.shutdown)
        fake = FakeCanBoard(context_for(FakeCanBoard, config), bus, log)
        server = SocketcandServer(channel)
        server.start()
        cleanup.insert(0, server.stop)
        sets = ["backend.can.interface=socketcand", f"backend.can.channel={channel}",
                f"backend.can.port={server.port}"]  # fmt: skip
    else:
        fake = FakeSerialBoard(
            context_for(FakeSerialBoard, load_config(RIG["serial"], list(fake_overrides))), log
        )
        sets = [f"backend.serial.port={fake.port_path}"]
    args = ["--config", str(RIG[kind])]
    for item in sets:
        args += ["--set", item]
    fake.start()
    try:
        yield _Rig(kind, fake, fake.far, log, args)
    finally:
        fake.stop()
        for step in cleanup:
            step()


class _Daemon:
    """``seatctl run --json`` in the background; :meth:`result` waits for it."""

    def __init__(self, rig: _Rig, duration_s: float) -> None:
        self.proc = subprocess.Popen(
            _seatctl("run", *rig.args, *CASE, "--duration", str(duration_s), "--json"),
            cwd=REPO, env=child_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )  # fmt: skip

    def result(self, timeout_s: float = 300.0) -> dict[str, Any]:
        try:
            out, err = self.proc.communicate(timeout=timeout_s)
        finally:
            if self.proc.poll() is None:
                self.proc.kill()
                self.proc.wait()
        assert self.proc.returncode == 0, err[-3000:]
        payload: dict[str, Any] = json.loads(out)
        payload["stderr"] = err
        return payload


def _wait_for(
    condition: Callable[[], bool], what: str, daemon: _Daemon, timeout_s: float = 120.0
) -> float:
    deadline = time.monotonic() + timeout_s
    while not condition():
        if daemon.proc.poll() is not None or time.monotonic() > deadline:
            _, err = daemon.proc.communicate(timeout=30)
            pytest.fail(
                f"{what} never happened (daemon rc={daemon.proc.returncode}):\n{err[-3000:]}"
            )
        time.sleep(0.002)
    return time.monotonic()


def _current_flows(log: EventLog) -> Callable[[], bool]:
    def check() -> bool:
        return any(abs(e["current_a"] - COMMAND_A) <= ZERO_TOLERANCE_A for e in log.of("applied"))

    return check


def _held_for_50_ms(rig: _Rig) -> Callable[[], bool]:
    """The far end has carried 1.5 A for 50 ms: the host is armed and steady.

    A loaded VM's own pauses can have the host's watchdog holding 0 A at any moment (a
    stall trip and its re-arm); a fault injected then would be judged against the wrong
    state, and a fixed wait after the first 1.5 A says nothing about it.
    """

    def check() -> bool:
        changes = rig.log.of("applied")
        return (
            bool(changes)
            and abs(rig.far.applied_a - COMMAND_A) <= ZERO_TOLERANCE_A
            and time.monotonic() - changes[-1]["t"] > 0.05
        )

    return check


def _applied_after(log: EventLog, t: float) -> list[dict[str, Any]]:
    return [e for e in log.of("applied") if e["t"] >= t]


def _host_answer(after: list[dict[str, Any]]) -> dict[str, Any]:
    """The first change at the far end that the host made, not the far end's heartbeat.

    A host descheduled for more than the far end's 50 ms heartbeat lets the far end drop
    to 0 A on its own first; the host's answer (0 A with E/S low) follows when it runs.
    """
    host = [e for e in after if e["cause"] != "heartbeat"]
    assert host, f"no change at the far end came from the host: {after[:3]}"
    return host[0]


@pytest.mark.slow
def test_can_board_status_on_a_wrong_id_trips_and_holds_zero_amps() -> None:
    with _fake_far_end("can") as rig:
        rig.fake.codec.status_id = WRONG_STATUS_ID  # the board's firmware has the wrong ID
        daemon = _Daemon(rig, duration_s=3.0)
        result = daemon.result()
        time.sleep(0.1)
    # Nothing but 0 A ever reached the coil, and the amplifier was never enabled there.
    assert rig.far.max_applied_a == 0.0, rig.log.of("applied")[:5]
    assert all(e["cause"] != "command" or e["current_a"] == 0.0 for e in rig.log.of("applied"))
    counters = result["backend_counters"]
    print(f"\nwrong status ID: trips {result['watchdog_trips']}, rx_other "
          f"{counters['rx_other']}, rx_status {counters['rx_status']}")  # fmt: skip
    assert counters["rx_status"] == 0 and counters["rx_other"] > 1000
    assert result["watchdog_trips"]["amplifier"] >= 1
    assert counters["amp_status_stale"] == 1  # stale from the start, never recovered
    assert '"amplifier_status_stale"' in result["stderr"]


@pytest.mark.slow
def test_can_board_status_that_stops_mid_run_trips_within_the_timeout() -> None:
    with _fake_far_end("can") as rig:
        daemon = _Daemon(rig, duration_s=4.0)
        _wait_for(_held_for_50_ms(rig), "1.5 A held at the board", daemon)
        t_cut = time.monotonic()
        rig.fake.codec.status_id = WRONG_STATUS_ID
        result = daemon.result()
        time.sleep(0.1)
    after = _applied_after(rig.log, t_cut)
    assert after, "the board kept 1.5 A to the end"
    assert after[0]["current_a"] == 0.0, after[:3]
    # The host's next setpoint after the status went stale: 0 A with E/S low.
    drop = _host_answer(after)
    assert drop["current_a"] == 0.0 and drop["cause"] == "disabled", after[:3]
    assert all(e["current_a"] == 0.0 for e in after), after[:5]  # held until the stop
    latency_s = drop["t"] - t_cut
    # A 10x-loose guard (the figure is printed), moved only by pauses that were measured:
    # the daemon's longest stall, and how late the board (a thread here) ever woke.
    paused_s = result["timing"]["longest_stall_s"] + rig.fake.pacer.max_late_s
    print(f"\nCAN status cut -> 0 A at the board in {latency_s * 1e3:.1f} ms (timeout "
          f"10 ms; fake's own clock; measured pauses {paused_s * 1e3:.1f} ms)")  # fmt: skip
    assert latency_s < 0.5 + paused_s
    assert result["watchdog_trips"]["amplifier"] >= 1
    assert result["backend_counters"]["amp_status_stale"] >= 1


TRANSPORTS = ("udp", "can", "serial")


@pytest.mark.slow
@pytest.mark.parametrize("kind", TRANSPORTS)
def test_a_far_end_that_stops_hearing_the_host_trips_it(kind: str) -> None:
    with _fake_far_end(kind) as rig:
        daemon = _Daemon(rig, duration_s=3.0)
        _wait_for(_current_flows(rig.log), "1.5 A at the far end", daemon)
        time.sleep(0.3)
        # The far end's receive path breaks (a cable half pulled, a wedged firmware task):
        # it keeps sending sensors and status, and its heartbeat drops it to 0 A, E/S off.
        rig.far.command = lambda *args, **kwargs: None  # type: ignore[method-assign]
        result = daemon.result()
    assert rig.log.of("heartbeat_timeout"), "the far end never timed out"
    trips, counters = result["watchdog_trips"], result["backend_counters"]
    print(f"\n{kind}: far end off under E/S high: trips {trips}, "
          f"amp_far_end_off {counters.get('amp_far_end_off')}")  # fmt: skip
    assert trips["amplifier"] >= 1
    assert counters["amp_far_end_off"] >= 1
    assert '"amplifier_far_end_off"' in result["stderr"]


@pytest.mark.slow
@pytest.mark.parametrize("kind", TRANSPORTS)
def test_a_latched_watchdog_drives_es_low_at_the_far_end_until_it_rearms(kind: str) -> None:
    with _fake_far_end(kind) as rig:
        daemon = _Daemon(rig, duration_s=3.0)
        _wait_for(_held_for_50_ms(rig), "1.5 A held at the far end", daemon)
        # Implausible samples (100 m/s^2, beyond the 50 m/s^2 limit): a trip, a latch, and
        # after the fault the 20 clean ticks of the re-arm.
        measure = rig.far.measure
        faulty: list[float] = []  # when the far end measured each implausible sample

        def implausible() -> tuple[float, float, float, float]:
            faulty.append(time.monotonic())
            return (100.0, 0.0, 0.0, 0.0)

        def host_latched_and_saw_the_fault() -> bool:
            # Not a fixed 20 ms, which a far end descheduled with this test may spend
            # sending nothing: the fault stays until the host answered with 0 A and the far
            # end went on sending implausible samples after that answer (the ones queued
            # while the host was stalled are thrown away, these are read).
            changes = rig.log.of("applied")
            if not changes or changes[-1]["current_a"] != 0.0:
                return False
            if changes[-1]["cause"] == "heartbeat":
                return False  # the far end's own drop: the host has not answered yet
            return sum(t > changes[-1]["t"] for t in faulty) >= 5

        t_fault = time.monotonic()
        rig.far.measure = implausible  # type: ignore[method-assign]
        try:
            _wait_for(host_latched_and_saw_the_fault, "0 A on implausible samples", daemon, 30.0)
        finally:
            rig.far.measure = measure  # type: ignore[method-assign]
        result = daemon.result()
    after = _applied_after(rig.log, t_fault)
    assert result["watchdog_trips"]["out_of_range"] >= 1
    assert after and after[0]["current_a"] == 0.0, after[:3]
    # Latched: 0 A with E/S low at the far end, not 0 A with the amplifier left enabled.
    latched = _host_answer(after)
    assert latched["current_a"] == 0.0 and latched["cause"] == "disabled", after[:3]
    rearmed = [e for e in after if abs(e["current_a"] - COMMAND_A) <= ZERO_TOLERANCE_A]
    assert rearmed and rearmed[0]["cause"] == "command", after[:5]
    held_s = rearmed[0]["t"] - latched["t"]
    print(f"\n{kind}: E/S low for {held_s * 1e3:.1f} ms while latched, then 1.5 A again")
    # After the run the safe stop is the last word at the far end.
    assert after[-1]["current_a"] == 0.0 and after[-1]["cause"] == "disabled"
