"""Every transport end to end against its fake: what reaches the "hardware", thermal
shutdown, and the far-end heartbeat after a host is killed with SIGKILL."""

from __future__ import annotations

import os
import select
import signal
import subprocess
import time
from typing import Any

import can
import pytest
from drivers_support import (
    HEARTBEAT_SLACK_S,
    HOST_WRITER,
    PYTHON,
    REPO,
    free_udp_port,
    rig_config,
    running_link,
)

from drivers.fakes.can_board import FakeCanBoard
from drivers.fakes.far_end import HEARTBEAT_TIMEOUT_S, EventLog
from drivers.fakes.serial_board import FakeSerialBoard
from drivers.fakes.socketcand import SocketcandServer
from drivers.opa549 import AmplifierPort
from hal import SampleStatus
from seatctl.runtime.backends import context_for

PERIOD_S = 0.001


def test_commanded_current_reaches_the_fake_through_the_amplifier_volts(transport: str) -> None:
    with running_link(transport, channel=f"links-{transport}") as link:
        link.backend.current.enable()
        assert link.loop(0.5, 1.5) > 100
        # Right after a read: the far end's status is fresh and confirms E/S high.
        assert link.backend.sensors.read(0.1) is not None
        status = link.backend.current.status()
        assert status.enabled and not status.fault
        time.sleep(0.01)
        applied = link.log.of("applied")
        # 1.5 A -> 3.0 V at 0.5 A/V on the host, 3.0 V -> 1.5 A in the fake's stage model.
        assert applied and applied[0]["current_a"] == pytest.approx(1.5, abs=1e-3)
        assert applied[0]["cause"] == "command"


def test_no_current_reaches_the_fake_before_enable(transport: str) -> None:
    with running_link(transport, channel=f"noen-{transport}") as link:
        link.loop(0.2, 1.5)
        assert link.far.max_applied_a == 0.0


def test_thermal_flag_from_the_fake_gives_zero_amps_within_one_tick(transport: str) -> None:
    with running_link(transport, channel=f"thermal-{transport}") as link:
        port = link.backend.current
        port.enable()
        link.loop(0.3, 1.0)
        assert link.far.applied_a == pytest.approx(1.0, abs=1e-3)
        link.far.set_thermal(True)
        deadline = time.monotonic() + 5.0
        thermal = int(SampleStatus.AMPLIFIER_THERMAL)
        while time.monotonic() < deadline:
            sample = link.backend.sensors.read(0.01)
            if sample is not None and sample.status & thermal:
                break
        else:
            pytest.fail("no sample carried the thermal flag")
        # The very write that answers the first flagged sample is already 0 A.
        assert port.status().thermal_fault
        port.write(1.0)
        assert isinstance(port, AmplifierPort) and port.last_written_a == 0.0
        link.loop(0.1, 1.0)
        assert link.far.command_a == 0.0 and not link.far.enabled
        assert link.far.applied_a == 0.0


def _wait_ready(proc: subprocess.Popen[bytes], timeout_s: float) -> None:
    assert proc.stdout is not None
    deadline = time.monotonic() + timeout_s
    line = b""
    while time.monotonic() < deadline:
        ready, _, _ = select.select([proc.stdout], [], [], 0.1)
        if ready:
            line += os.read(proc.stdout.fileno(), 100)
            if b"ready" in line:
                return
        if proc.poll() is not None:
            err = proc.stderr.read().decode() if proc.stderr else ""
            pytest.fail(f"host writer exited early ({proc.returncode}): {err[-2000:]}")
    pytest.fail("host writer never became ready")


def _kill_host(overrides: list[str]) -> float:
    """Start the host writer, let it run, SIGKILL it; returns the kill time (monotonic)."""
    proc = subprocess.Popen([PYTHON, str(HOST_WRITER), *overrides], cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)  # fmt: skip
    try:
        _wait_ready(proc, 60.0)
        time.sleep(0.3)
        os.kill(proc.pid, signal.SIGKILL)
        # Stamped once the kill is sent: a test descheduled between a stamp taken before
        # it and the kill would let the host live on past its "kill time".
        t_kill = time.monotonic()
        proc.wait(10.0)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == -signal.SIGKILL
    return t_kill


def _heartbeat_drop(events: list[dict[str, Any]], t_kill: float, name: str) -> float:
    """Check the fake's own log and return the drop time [s] after the last command."""
    applied = [e for e in events if e["event"] == "applied"]
    assert any(e["current_a"] == pytest.approx(1.5, abs=1e-3) for e in applied), applied[:5]
    timeouts = [e for e in events if e["event"] == "heartbeat_timeout"]
    assert timeouts, "the fake never timed out"
    summaries = [e for e in events if e["event"] == "summary"]
    assert summaries, "the fake wrote no summary"
    # The fake stamps a command and its own drop with the time its pacer woke it: a fake
    # woken late (a thread of this process, or a process on this shared VM) stamps late.
    # Its pacer measured how late it ever woke; that is allowed on top of the slack.
    late_s = float(summaries[-1]["max_late_s"])
    # The timeout that ended the killed host's session (a fake may see other sessions).
    hb = min(timeouts, key=lambda e: abs(e["last_command_t"] - t_kill))
    last_cmd = hb["last_command_t"]
    # The last command is the dead host's (one may be in flight, or wait for a late fake).
    assert last_cmd <= t_kill + 0.1 + late_s
    drops = [e for e in applied if e["t"] >= hb["t"] - 1e-9]
    assert drops and drops[0]["current_a"] == 0.0 and drops[0]["cause"] == "heartbeat"
    # Until the drop the fake held 1.5 A: nothing else reset it (no close() ran). A loaded
    # machine may stall the host for more than the timeout before the kill; the fake then
    # dropped to 0 A as it must (its drop has the timeout's own time stamp), and the held
    # window starts after that drop.
    earlier = [e["t"] for e in timeouts if e["t"] < hb["t"] - 1e-9]
    window_start_s = max([last_cmd - 0.2, *earlier])
    before = [e for e in applied if window_start_s < e["t"] < hb["t"] - 1e-9]
    # The fake logs changes only: the last change before the drop is the 1.5 A it held.
    held = [e for e in applied if e["t"] < hb["t"] - 1e-9][-1]
    assert held["cause"] == "command" and held["current_a"] == pytest.approx(1.5, abs=1e-3)
    assert all(e["current_a"] == pytest.approx(1.5, abs=1e-3) for e in before), before
    drop_s = drops[0]["t"] - last_cmd
    print(f"\n{name}: last command -> 0 A in {drop_s * 1e3:.2f} ms (fake's own clock; "
          f"its pacer woke at most {late_s * 1e3:.1f} ms late)")  # fmt: skip
    assert drop_s >= HEARTBEAT_TIMEOUT_S
    assert drop_s <= HEARTBEAT_TIMEOUT_S + PERIOD_S + HEARTBEAT_SLACK_S + late_s
    return drop_s


def test_kill_9_of_the_host_drops_the_can_board_to_zero_within_50_ms() -> None:
    channel = "kill-can"
    config = rig_config()
    board_bus = can.Bus(interface="virtual", channel=channel)
    log = EventLog()
    board = FakeCanBoard(context_for(FakeCanBoard, config), board_bus, log)
    server = SocketcandServer(channel)
    server.start()
    board.start()
    try:
        t_kill = _kill_host([
            "backend.name=can", "backend.can.interface=socketcand",
            f"backend.can.channel={channel}", f"backend.can.port={server.port}",
        ])  # fmt: skip
        time.sleep(0.3)
    finally:
        board.stop()
        server.stop()
        board_bus.shutdown()
    _heartbeat_drop(log.events, t_kill, "CAN")


def test_kill_9_of_the_host_drops_the_serial_board_to_zero_within_50_ms() -> None:
    log = EventLog()
    board = FakeSerialBoard(context_for(FakeSerialBoard, rig_config()), log)
    board.start()
    try:
        t_kill = _kill_host(["backend.name=serial", f"backend.serial.port={board.port_path}"])
        time.sleep(0.3)
    finally:
        board.stop()
    _heartbeat_drop(log.events, t_kill, "serial")


def test_kill_9_of_the_host_drops_the_fake_target_to_zero_within_50_ms(tmp_path: Any) -> None:
    import json

    host_port, target_port = free_udp_port(), free_udp_port()
    status = tmp_path / "fake.jsonl"
    fake = subprocess.Popen(
        [PYTHON, "-m", "seatctl.cli", "fake-target", "--bind", f"127.0.0.1:{target_port}",
         "--peer", f"127.0.0.1:{host_port}", "--status-file", str(status), "--duration", "120"],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE)  # fmt: skip
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not (
                status.exists() and "start" in status.read_text()):  # fmt: skip
            assert fake.poll() is None, fake.stderr.read().decode() if fake.stderr else ""
            time.sleep(0.05)
        t_kill = _kill_host(["backend.name=udp", f"backend.udp.bind=127.0.0.1:{host_port}",
                             f"backend.udp.peer=127.0.0.1:{target_port}"])  # fmt: skip
        time.sleep(0.3)
        fake.send_signal(signal.SIGTERM)  # a real signal: the fake writes its summary
        assert fake.wait(20.0) == 0
    finally:
        if fake.poll() is None:
            fake.kill()
            fake.wait()
    events = [json.loads(line) for line in status.read_text().splitlines()]
    assert events[-1]["event"] == "summary"
    assert events[-1]["heartbeat_timeouts"] >= 1
    _heartbeat_drop(events, t_kill, "UDP")
