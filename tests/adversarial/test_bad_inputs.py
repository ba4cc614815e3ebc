"""Replays of issue 12's careless-user attacks (items 5 and 9) against the real CLI.

Every bad input here ends with exit 2, a message naming the file or the key (and what is
allowed), and no traceback: a config with a key twice, a binary / directory / FIFO /
device / huge file where a YAML file belongs, a status file the fake target cannot write,
force tests a fit cannot use, a recording whose metrics overflow, a gain far outside
anything physical, and the numeric options an adversary would try. Cases that could
hang (a FIFO, a device) or that are about a process (the daemon, the fake target) run
as real ``seatctl`` subprocesses with a timeout; the rest run ``seatctl.cli.main``
in-process, which is the same code without the start-up cost.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from tmpfs_mount import mounted_tmpfs

from seatctl.cli import main

#: A subprocess case that has not finished by then is a hang (the bug a FIFO causes).
HANG_TIMEOUT_S = 120.0


def _seatctl() -> list[str]:
    script = Path(sys.executable).with_name("seatctl")
    return [str(script)] if script.is_file() else [sys.executable, "-m", "seatctl.cli"]


def _env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("NOTIFY_SOCKET", "WATCHDOG_USEC")}
    env.update(extra)
    return env


@dataclass(frozen=True)
class Case:
    """One attack: the arguments (built from the bad files), what the message must name."""

    name: str
    args: Callable[[Path], list[str]]
    names: Callable[[Path], list[str]]
    subprocess: bool = False


def _write_bad_files(d: Path) -> None:
    (d / "binary.yaml").write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(range(256)) * 4)
    (d / "nul.yaml").write_bytes(b"plant:\n  mass_kg: 60\x00\n")
    (d / "folder.yaml").mkdir()
    os.mkfifo(d / "pipe.yaml")
    os.mkfifo(d / "pipe.csv")
    with (d / "huge.yaml").open("wb") as handle:
        handle.truncate(64 << 20)  # sparse: 64 MiB of nothing, no disk used
    (d / "list.yaml").write_text("- 1\n- 2\n")
    (d / "two-watchdogs.yaml").write_text(
        "watchdog:\n  i_max_a: 1.0\nplant:\n  mass_kg: 60\nwatchdog:\n  stale_ticks: 5\n"
    )
    (d / "deep-twice.yaml").write_text("plant:\n  damper:\n    b1: 100\n    k1: 400\n    b1: 9\n")
    (d / "merge.yaml").write_text("base: &b {i_max_a: 1.0}\nwatchdog:\n  <<: *b\n  i_max_a: 2.0\n")
    (d / "params-unknown.yaml").write_text("plant:\n  damper:\n    b1: 100\n    bogus: 3\n")
    (d / "params-huge.yaml").write_text("plant:\n  damper:\n    k1: 1.0e+300\n")
    (d / "params-nan.yaml").write_text("plant:\n  damper:\n    k1: .nan\n")
    (d / "spec-twice.yaml").write_text(
        "name: x\ncontrollers: [abc]\naxes:\n  excitation: [em3]\ncontrollers: [abcc]\n"
    )
    t = np.arange(4000) * 1e-3
    x = 0.008 * np.sin(2 * math.pi * 2.0 * t)
    v = np.gradient(x, t)
    force = 400.0 * np.tanh(30.0 * v) + 1000.0 * v
    _force_csv(d / "force-1e300.csv", t, x * 1e300, force * 1e300)
    _force_csv(d / "force-zero.csv", t, x, np.zeros_like(t))
    _force_csv(d / "force-good.csv", t, x, force)
    _force_csv(d / "force-still.csv", t, np.full_like(t, 0.01), force)
    _force_csv(d / "force-one-row.csv", t[:1], x[:1], force[:1])
    (d / "force-nan.csv").write_text("t,x,force,current\n0,0,0,1\n0.001,nan,1,1\n")
    acc = np.sin(2 * math.pi * 4.0 * t)
    _acc_csv(d / "acc-1e300.csv", t, acc * 1e300)
    _acc_csv(d / "acc-1e160.csv", t, acc * 1e160)
    lines = [f"{ti:.3f},{'inf' if i == 3000 else '0.1'}" for i, ti in enumerate(t)]
    (d / "acc-inf.csv").write_text("t,acc_seat\n" + "\n".join(lines) + "\n")


def _force_csv(path: Path, t: np.ndarray, x: np.ndarray, force: np.ndarray) -> None:
    rows = "".join(f"{a:.17g},{b:.17g},{c:.17g},1\n" for a, b, c in zip(t, x, force, strict=True))
    path.write_text("t,x,force,current\n" + rows)


def _acc_csv(path: Path, t: np.ndarray, acc: np.ndarray) -> None:
    rows = "".join(f"{a:.17g},{b:.17g}\n" for a, b in zip(t, acc, strict=True))
    path.write_text("t,acc_seat\n" + rows)


def _shipped(name: str) -> Path:
    from seatctl.config import packaged_file

    return packaged_file(name)


def _sim(d: Path, config: str) -> list[str]:
    return ["simulate", "--duration", "3", "--config", str(d / config)]


def _file(name: str) -> Callable[[Path], list[str]]:
    return lambda d: [str(d / name)]


CASES: list[Case] = [
    # Item 5: duplicate keys, at any depth, named with both lines.
    Case("config-key-twice", lambda d: _sim(d, "two-watchdogs.yaml"),
         lambda d: ["'watchdog'", "duplicate key (lines 1 and 5)", str(d / "two-watchdogs.yaml")]),
    Case("config-deep-key-twice", lambda d: _sim(d, "deep-twice.yaml"),
         lambda d: ["'plant.damper.b1'", "lines 3 and 5"]),
    Case("config-merge-key", lambda d: _sim(d, "merge.yaml"),
         lambda d: ["'watchdog.<<'", "merge key", "line 3"]),
    Case("override-key-twice", lambda d: ["simulate", "--set", "backend.udp.bind={a: 1, a: 2}"],
         lambda d: ["backend.udp.bind", "duplicate key"]),
    Case("spec-key-twice", lambda d: ["campaign", str(d / "spec-twice.yaml"), "--check"],
         lambda d: ["'controllers'", "lines 2 and 5"]),
    Case("params-key-twice",
         lambda d: ["identify", "check-inverse", "--params", str(d / "deep-twice.yaml")],
         lambda d: ["'plant.damper.b1'", "duplicate key"]),
    # Item 9: files that are not YAML text.
    Case("config-binary", lambda d: _sim(d, "binary.yaml"),
         lambda d: ["'--config'", str(d / "binary.yaml"), "not UTF-8 text"]),
    Case("config-nul-byte", lambda d: _sim(d, "nul.yaml"),
         lambda d: ["'--config'", str(d / "nul.yaml"), "not valid YAML"]),
    Case("config-directory", lambda d: _sim(d, "folder.yaml"),
         lambda d: [str(d / "folder.yaml"), "is a directory"]),
    Case("config-fifo", lambda d: _sim(d, "pipe.yaml"),
         lambda d: [str(d / "pipe.yaml"), "FIFO"], subprocess=True),
    Case("config-device", lambda d: ["simulate", "--config", "/dev/zero"],
         lambda d: ["/dev/zero", "is a device"], subprocess=True),
    Case("config-huge", lambda d: _sim(d, "huge.yaml"),
         lambda d: [str(d / "huge.yaml"), "too large", "at most 1048576 bytes"]),
    Case("config-not-a-mapping", lambda d: _sim(d, "list.yaml"),
         lambda d: [str(d / "list.yaml"), "mapping at the top level"]),
    Case("spec-binary", lambda d: ["campaign", str(d / "binary.yaml")],
         lambda d: [str(d / "binary.yaml"), "not UTF-8 text"]),
    Case("spec-fifo", lambda d: ["tune", str(d / "pipe.yaml")],
         lambda d: [str(d / "pipe.yaml"), "FIFO"], subprocess=True),
    Case("params-binary",
         lambda d: ["identify", "check-inverse", "--params", str(d / "binary.yaml")],
         lambda d: ["'--params'", str(d / "binary.yaml"), "not UTF-8 text"]),
    Case("params-not-a-mapping",
         lambda d: ["identify", "check-inverse", "--params", str(d / "list.yaml")],
         lambda d: ["'--params'", "mapping at the top level"]),
    Case("params-unknown-key",
         lambda d: ["identify", "check-inverse", "--params", str(d / "params-unknown.yaml")],
         lambda d: ["'plant.damper.bogus'", "unknown key"]),
    Case("params-1e300",
         lambda d: ["identify", "check-inverse", "--params", str(d / "params-huge.yaml")],
         lambda d: ["'plant.damper.k1'", "out of range"]),
    Case("params-nan",
         lambda d: ["identify", "check-inverse", "--params", str(d / "params-nan.yaml")],
         lambda d: ["'plant.damper.k1'", "finite"]),
    # Item 9: force tests a fit cannot use.
    Case("damper-1e300", lambda d: ["identify", "damper", str(d / "force-1e300.csv")],
         lambda d: [str(d / "force-1e300.csv"), "column 'x'", "unit"]),
    Case("spring-1e300", lambda d: ["identify", "spring", str(d / "force-1e300.csv")],
         lambda d: [str(d / "force-1e300.csv"), "column 'x'"]),
    Case("damper-zero-force",
         lambda d: ["identify", "damper", str(d / "force-good.csv"), str(d / "force-zero.csv")],
         lambda d: [str(d / "force-zero.csv"), "force is constant"]),
    Case("spring-zero-force", lambda d: ["identify", "spring", str(d / "force-zero.csv")],
         lambda d: [str(d / "force-zero.csv"), "force is constant"]),
    Case("damper-no-motion", lambda d: ["identify", "damper", str(d / "force-still.csv")],
         lambda d: [str(d / "force-still.csv"), "no motion"]),
    Case("damper-one-row", lambda d: ["identify", "damper", str(d / "force-one-row.csv")],
         lambda d: [str(d / "force-one-row.csv"), "need at least"]),
    Case("damper-nan", lambda d: ["identify", "damper", str(d / "force-nan.csv")],
         lambda d: [str(d / "force-nan.csv"), "non-finite"]),
    Case("damper-fifo", lambda d: ["identify", "damper", str(d / "pipe.yaml")],
         lambda d: [str(d / "pipe.yaml"), "FIFO"], subprocess=True),
    Case("damper-current-nan",
         lambda d: ["identify", "damper", str(d / "force-good.csv"), "--velocity-window", "nan"],
         lambda d: ["--velocity-window", "must be from"]),
    Case("check-inverse-frequency-inf",
         lambda d: ["identify", "check-inverse", "--frequency", "inf"],
         lambda d: ["--frequency", "must be from"]),
    Case("check-inverse-i-max-5-a", lambda d: ["identify", "check-inverse", "--i-max", "5"],
         lambda d: ["--i-max", "2"]),
    Case("check-inverse-duration-1e9",
         lambda d: ["identify", "check-inverse", "--duration", "1e9"],
         lambda d: ["--duration", "must be from"]),
    # Item 9: metrics that overflow, and non-finite cells.
    Case("metrics-1e300", lambda d: ["metrics", str(d / "acc-1e300.csv"), "--json"],
         lambda d: [str(d / "acc-1e300.csv"), "column 'acc_seat'", "values too large",
                    "non-finite"]),
    Case("metrics-1e160", lambda d: ["metrics", str(d / "acc-1e160.csv")],
         lambda d: [str(d / "acc-1e160.csv"), "values too large"]),
    Case("metrics-inf-cell", lambda d: ["metrics", str(d / "acc-inf.csv")],
         lambda d: [str(d / "acc-inf.csv"), "line 3002"]),
    Case("metrics-fifo", lambda d: ["metrics", str(d / "pipe.csv")],
         lambda d: [str(d / "pipe.csv"), "not a regular file"], subprocess=True),
    # Item 9: gains without an upper bound, and rates the integrators cannot follow.
    Case("gain-1e308", lambda d: ["simulate", "--set", "controller.k1=1e308"],
         lambda d: ["'controller.k1'", "out of range", "to 10000.0"]),
    Case("gain-above-one-per-tick", lambda d: ["simulate", "--set", "controller.k2=5000"],
         lambda d: ["'controller.k2'", "runtime.period_s"]),
    Case("reference-too-fast", lambda d: ["simulate", "--set", "controller.d1=5000"],
         lambda d: ["'controller'", "reference model", "RK4"]),
    Case("plant-too-stiff", lambda d: ["simulate", "--set", "plant.damper.alpha3=2000"],
         lambda d: ["'plant.substeps'", "raise plant.substeps to"]),
    Case("period-too-long", lambda d: ["simulate", "--set", "runtime.period_s=0.05"],
         lambda d: ["runtime.period_s = 0.05"]),
    Case("fake-target-thermal-nan",
         lambda d: ["fake-target", "--thermal-at", "nan", "--duration", "1"],
         lambda d: ["--thermal-at"]),
    # Item 9: the fake target's status file where it cannot be written.
    Case("status-file-under-proc",
         lambda d: ["fake-target", "--bind", "127.0.0.1:0", "--duration", "1",
                    "--status-file", "/proc/seatctl-status.jsonl"],
         lambda d: ["/proc/seatctl-status.jsonl", "cannot write the status file"],
         subprocess=True),
    Case("status-file-fifo-no-reader",
         lambda d: ["fake-target", "--bind", "127.0.0.1:0", "--duration", "1",
                    "--status-file", str(d / "pipe.yaml")],
         lambda d: [str(d / "pipe.yaml"), "FIFO that nobody reads"], subprocess=True),
    # Found by sweeping every command's file and numeric arguments.
    Case("simulate-plot-under-proc", lambda d: ["simulate", "--plot", "/proc/seatctl-plots"],
         lambda d: ["--plot /proc/seatctl-plots", "cannot write there"]),
    Case("compare-out-under-proc", lambda d: ["compare", "--quick", "--out", "/proc/seatctl-x"],
         lambda d: ["--out /proc/seatctl-x", "cannot write there"]),
    Case("identify-plot-under-proc",
         lambda d: ["identify", "damper", str(d / "force-good.csv"), "--plot", "/proc/seatctl"],
         lambda d: ["--plot /proc/seatctl", "cannot write there"]),
    Case("calibrate-refine-step-nan", lambda d: ["calibrate-delay", "--refine-step", "nan"],
         lambda d: ["--refine-step", "must be from"]),
    Case("calibrate-tau-step-1e-9", lambda d: ["calibrate-delay", "--tau-step", "1e-9"],
         lambda d: ["--tau-step", "at most 500000"], subprocess=True),
    Case("calibrate-write-config-directory",
         lambda d: ["calibrate-delay", "--write-config", str(d / "folder.yaml")],
         lambda d: ["--write-config", "is a directory"]),
    Case("bench-load-above-4-per-cpu",
         lambda d: ["bench", "--latency", "--latency-s", "0.2",
                    "--load", str(4 * (os.cpu_count() or 1) + 1)],
         lambda d: ["--load", "must be from 0 to"]),
    Case("excitation-shorter-than-its-band",
         lambda d: ["simulate", "--set", "excitation.duration_s=0.001"],
         lambda d: ["'excitation.duration_s'", "too short for EM3"]),
    Case("campaign-out-under-proc",
         lambda d: ["campaign", str(_shipped("campaign-example.yaml")), "--out", "/proc/seatctl"],
         lambda d: ["--out /proc/seatctl", "cannot write there"]),
    Case("campaign-workers-0",
         lambda d: ["campaign", str(_shipped("campaign-example.yaml")), "--workers", "0",
                    "--check"],
         lambda d: ["--workers", "must be from 1"]),
    Case("tune-popsize-1e9",
         lambda d: ["tune", str(_shipped("tune-example.yaml")), "--popsize", "1000000000",
                    "--check"],
         lambda d: ["--popsize", "must be from 1 to 1000"]),
    Case("status-file-dev-full",
         lambda d: ["fake-target", "--bind", "127.0.0.1:0", "--duration", "1",
                    "--status-file", "/dev/full"],
         lambda d: ["/dev/full", "No space left"], subprocess=True),
]  # fmt: skip


@pytest.fixture(scope="module")
def bad_files(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("bad-inputs")
    _write_bad_files(d)
    return d


def _run_case(case: Case, d: Path, capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    args = case.args(d)
    if case.subprocess:
        done = subprocess.run(
            [*_seatctl(), *args],
            capture_output=True,
            text=True,
            timeout=HANG_TIMEOUT_S,
            env=_env(),
            stdin=subprocess.DEVNULL,
        )
        return done.returncode, done.stderr
    code = main(args)
    return code, capsys.readouterr().err


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_bad_input_exits_2_naming_the_file_or_key(
    case: Case, bad_files: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, err = _run_case(case, bad_files, capsys)
    assert "Traceback" not in err, err
    assert code == 2, err
    assert "seatctl: error: " in err, err
    for needle in case.names(bad_files):
        assert needle in err, (needle, err)


@pytest.fixture
def read_only_dir(tmp_path: Path) -> Iterator[Path]:
    """A real read-only file system (a tmpfs mounted ``-o ro``): root ignores file modes."""
    with mounted_tmpfs(tmp_path / "ro", "ro,size=64k") as mount_point:
        yield mount_point


def test_fake_target_status_file_on_a_read_only_file_system(read_only_dir: Path) -> None:
    target = read_only_dir / "status.jsonl"
    done = subprocess.run(
        [*_seatctl(), "fake-target", "--bind", "127.0.0.1:0", "--duration", "1",
         "--status-file", str(target)],
        capture_output=True, text=True, timeout=HANG_TIMEOUT_S, env=_env(),
    )  # fmt: skip
    assert "Traceback" not in done.stderr, done.stderr
    assert done.returncode == 2, done.stderr
    assert str(target) in done.stderr and "read-only file system" in done.stderr


def test_the_daemon_refuses_a_config_with_a_second_watchdog_block(
    bad_files: Path, tmp_path: Path
) -> None:
    # Issue 12's replay: this config ran the sim daemon with a 2.0 A limit, the first
    # block's 1.0 A silently dropped. Now nothing is driven at all.
    from drivers.sim import APPLIED_LOG_ENV

    applied = tmp_path / "applied.log"
    done = subprocess.run(
        [*_seatctl(), "run", "--backend", "sim", "--duration", "2",
         "--config", str(bad_files / "two-watchdogs.yaml")],
        capture_output=True, text=True, timeout=HANG_TIMEOUT_S,
        env=_env(**{APPLIED_LOG_ENV: str(applied)}),
    )  # fmt: skip
    assert done.returncode == 2, done.stderr
    assert "'watchdog': duplicate key (lines 1 and 5)" in done.stderr
    assert not applied.exists() or "write" not in applied.read_text()
