"""``seatctl fake-target`` + ``seatctl run --backend udp`` as two processes: 30 s of ABC-C
on EM3 in closed loop over loopback UDP, against the virtual-clock run of the same case."""

from __future__ import annotations

import json
import os
import subprocess
import time
from pathlib import Path

import pytest
from drivers_support import PYTHON, REPO, free_udp_port
from seatctl_children import loopback_link_args, running_fake_target

RIG = REPO / "configs" / "rig-udp.yaml"
METRICS = ("fw_rms", "vdv", "rms_rd", "seat", "i_mean")
TOLERANCE = 0.05

# The link is under test, not the VM's scheduler: both processes ask for SCHED_FIFO (a
# refused privilege is logged and ignored), and the host waits up to 20 ms for each
# packet and takes a sample as stale only at 20 ms (a read never waits past that age), so
# a descheduled target costs a late tick rather than a stale-sensor trip.
CASE = ["--set", "controller.name=abcc", "--set", "excitation.name=em3",
        "--set", "excitation.duration_s=30", "--set", "runtime.rt_priority=20"]  # fmt: skip


def _seatctl(*args: str) -> list[str]:
    return [PYTHON, "-m", "seatctl.cli", *args]


def _run_has_backend_option() -> bool:
    out = subprocess.run(_seatctl("run", "--help"), cwd=REPO, capture_output=True, text=True,
                         timeout=120)  # fmt: skip
    return out.returncode == 0 and "--backend" in out.stdout


# The same case on the virtual clock under other sensor-noise draws. On EM3 abcc's lock
# timing is bimodal: noise seed 1 alone moves RMS_rd by -36 % and the mean current by +6 %
# against the derived seed, so a real-time run is judged against the spread of those draws
# (widened by TOLERANCE), not against one draw: the link must perturb the loop no more
# than sensor noise does.
NOISE_SEEDS = (-1, 1, 2, 3, 4, 5)


@pytest.mark.slow
def test_closed_loop_over_udp_matches_the_virtual_clock_simulation(tmp_path: Path) -> None:
    if not _run_has_backend_option():
        pytest.skip("`seatctl run --backend` is not available in this checkout yet")
    band = _virtual_band()
    # This VM has no real-time kernel: if the host or the fake lost slots to the
    # hypervisor, the dynamics were perturbed by the machine, not by the link. Such a run
    # may be repeated once; a miss without lost slots, or a second miss, fails.
    first = _closed_loop_attempt(tmp_path / "first", band)
    if first.ok or not first.lost_slots:
        first.check()
        return
    print(f"\nfirst attempt lost slots ({first.lost_slots}); repeating once")
    _closed_loop_attempt(tmp_path / "second", band).check()


Band = dict[str, tuple[float, float]]


def _virtual_band() -> Band:
    """Each metric's range over the virtual-clock runs of ``NOISE_SEEDS``."""
    runs = []
    for seed in NOISE_SEEDS:
        sim = subprocess.run(
            _seatctl("run", "--config", str(RIG), "--backend", "sim", "--clock", "virtual",
                     "--pacing", "clock", *CASE, "--set", f"sensors.seed={seed}",
                     "--duration", "30", "--json"),
            cwd=REPO, capture_output=True, text=True, timeout=300)  # fmt: skip
        assert sim.returncode == 0, sim.stderr[-3000:]
        runs.append(json.loads(sim.stdout))
    return {k: (min(r[k] for r in runs), max(r[k] for r in runs)) for k in METRICS}


def _outside(value: float, lo: float, hi: float) -> float:
    """Relative distance of ``value`` outside ``[lo, hi]`` (0 inside)."""
    if value < lo:
        return (value - lo) / lo
    if value > hi:
        return (value - hi) / hi
    return 0.0


class _Attempt:
    def __init__(self, errors: dict[str, float], lost_slots: int) -> None:
        self.errors = errors
        self.lost_slots = lost_slots

    @property
    def ok(self) -> bool:
        return all(abs(e) <= TOLERANCE for e in self.errors.values())

    def check(self) -> None:
        for k, e in self.errors.items():
            assert abs(e) <= TOLERANCE, f"{k}: {e * 100:+.2f} % outside the noise draws' range"


def _closed_loop_attempt(tmp_path: Path, band: Band) -> _Attempt:
    tmp_path.mkdir(parents=True, exist_ok=True)
    link = loopback_link_args()
    status = tmp_path / "fake.jsonl"
    fake_args = ["--config", str(RIG), *CASE, *link, "--duration", "300"]
    with running_fake_target(fake_args, status, start_timeout_s=60):
        run = subprocess.run(
            _seatctl("run", "--config", str(RIG), "--backend", "udp", *CASE, *link,
                     "--set", "runtime.input_timeout_s=0.02", "--set", "watchdog.stale_age_s=0.02",
                     "--duration", "30", "--json"),
            cwd=REPO, capture_output=True, text=True, timeout=300)  # fmt: skip
        assert run.returncode == 0, run.stderr[-3000:]
    real = json.loads(run.stdout)
    events = [json.loads(line) for line in status.read_text().splitlines()]
    summary = events[-1]
    assert summary["event"] == "summary"
    assert {"size", "magic", "version", "type", "crc", "sequence", "sender"} <= set(
        summary["rejects"]
    )
    assert not any(summary["rejects"].values()), summary["rejects"]
    # Far-end safety at the end of a normal stop: the daemon's deactivate reached the fake.
    assert real["final_current_a"] == 0.0 and not real["amplifier_enabled_at_exit"]
    assert any(e["event"] == "applied" and e["current_a"] == 0.0 and e["cause"] == "disabled"
               for e in events)  # fmt: skip
    errors = {k: _outside(real[k], *band[k]) for k in METRICS}
    print("\nUDP closed loop vs the virtual clock's noise draws:")
    for k in METRICS:
        lo, hi = band[k]
        print(f"  {k:<8} udp {real[k]:.5g}  virtual {lo:.5g} .. {hi:.5g}  "
              f"outside {errors[k] * 100:+.2f} %")  # fmt: skip
    print(f"  host trips {real['watchdog_trips']}, counters {real['backend_counters']}")
    print(
        f"  fake skipped slots {summary['skipped_slots']}, max late {summary['max_late_s']:.4f} s"
    )
    lost = int(summary["skipped_slots"]) + int(real["backend_counters"].get("rx_superseded", 0))
    return _Attempt(errors, lost)


class _LockstepPort:
    """Ticks the fake target once per host read, so the loop runs in virtual time over
    the real sockets and the real packet format: the link's transparency, without the
    machine's scheduling."""

    def __init__(self, inner: object, fake: object) -> None:
        self.inner = inner
        self.fake = fake
        self.started = False

    def read(self, timeout_s: float) -> object:
        fake = self.fake
        now = time.monotonic()
        fake.receive(now)  # type: ignore[attr-defined]
        if self.started:
            fake.far.advance(now)  # type: ignore[attr-defined]
        self.started = True
        fake.send_sample()  # type: ignore[attr-defined]
        return self.inner.read(0.5)  # type: ignore[attr-defined]


def test_lockstep_loop_over_udp_reproduces_the_virtual_clock_simulation() -> None:
    from drivers.fakes.far_end import EventLog
    from drivers.fakes.target import FakeTarget
    from drivers.udp import UdpBackend
    from seatctl.config import load_config
    from seatctl.runtime.backends import context_for
    from seatctl.runtime.loop import run_daemon

    host_port, target_port = free_udp_port(), free_udp_port()
    case = ["controller.name=abcc", "excitation.name=em3", "excitation.duration_s=10",
            "runtime.clock=virtual"]  # fmt: skip
    config = load_config(RIG, [*case, f"backend.udp.bind=127.0.0.1:{host_port}",
                               f"backend.udp.peer=127.0.0.1:{target_port}"])  # fmt: skip
    fake = FakeTarget(context_for(FakeTarget, config), ("127.0.0.1", target_port),
                      ("127.0.0.1", host_port), EventLog(keep=False))  # fmt: skip
    fake.open()
    backend = UdpBackend.from_context(context_for(UdpBackend, config))
    backend._sensors = _LockstepPort(backend.udp_sensors, fake)  # type: ignore[assignment]
    try:
        udp = run_daemon(config, duration_s=10.0, backend=backend, handle_signals=False)
    finally:
        fake.close()
    sim_config = load_config(RIG, [*case, "backend.name=sim", "runtime.pacing=clock"])
    sim = run_daemon(sim_config, duration_s=10.0, handle_signals=False)
    print("\nUDP lockstep vs virtual clock:")
    for k in METRICS:
        err = (udp.metrics[k] - sim.metrics[k]) / sim.metrics[k]
        print(
            f"  {k:<8} udp {udp.metrics[k]:.6g}  virtual {sim.metrics[k]:.6g}  {err * 100:+.4f} %"
        )
    assert sum(udp.watchdog_trips.values()) == 0
    assert udp.backend_counters["rx_ok"] >= 10_000  # the samples did cross the sockets
    for k in METRICS:
        # float32 on the wire is the only difference: far below any physical effect.
        assert udp.metrics[k] == pytest.approx(sim.metrics[k], rel=0.005), k


def test_fake_target_and_daemon_run_closed_loop_with_a_link_key(tmp_path: Path) -> None:
    """Commissioning with authentication on: both processes read the same key file from
    the same config key, every packet is tagged, none is refused."""
    key_file = tmp_path / "link.key"
    key_file.write_bytes(os.urandom(32))
    key_file.chmod(0o600)
    link = [*loopback_link_args(),
            "--set", f"backend.udp.auth_key_file={key_file}",
            "--set", "runtime.input_timeout_s=0.02"]  # fmt: skip
    status = tmp_path / "fake.jsonl"
    fake_args = ["--config", str(RIG), *link, "--duration", "120"]
    with running_fake_target(fake_args, status, start_timeout_s=60) as fake:
        run = subprocess.run(
            _seatctl("run", "--config", str(RIG), "--backend", "udp", *link, "--duration", "2",
                     "--json"),
            cwd=REPO, capture_output=True, text=True, timeout=300)  # fmt: skip
        assert run.returncode == 0, run.stderr[-3000:]
    assert "authenticated link" in fake.stderr
    result = json.loads(run.stdout)
    counters = result["backend_counters"]
    events = [json.loads(line) for line in status.read_text().splitlines()]
    start, summary = events[0], events[-1]
    applied = [e["current_a"] for e in events if e["event"] == "applied"]
    print(f"\nauthenticated link: host {counters}, trips {result['watchdog_trips']}; "
          f"fake commands {summary['commands']}, rejects {summary['rejects']}, "
          f"max applied {max(applied):.3f} A")  # fmt: skip
    assert start["authenticated"] is True
    assert counters["rx_ok"] > 1500 and counters["reject_auth"] == 0
    assert not any(v for k, v in counters.items() if k.startswith("reject_"))
    assert summary["event"] == "summary" and not any(summary["rejects"].values())
    assert summary["commands"] > 1500 and max(applied) > 0.0
    assert result["final_current_a"] == 0.0 and not result["amplifier_enabled_at_exit"]
