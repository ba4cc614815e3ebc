"""Real-time setup: real refusals by the kernel, thread-only FIFO, the GC guard.

Privileged calls run in subprocesses so that the test runner itself never becomes a
SCHED_FIFO or memory-locked process.
"""

from __future__ import annotations

import gc
import json
import os
import resource
import shutil
import subprocess
import sys
import threading
from typing import Any

import pytest

from seatctl.runtime.realtime import CAP_IPC_LOCK, CAP_SYS_NICE, apply_realtime, frozen_gc
from seatctl.runtime.realtime import has_capability as _has_cap

# Runs apply_realtime in a fresh thread, then reports what the kernel says about both
# threads. JSON log lines go to stderr.
_PROBE = r"""
import json, os, sys, threading
from seatctl.runtime.log import configure_logging, get_logger
from seatctl.runtime.realtime import apply_realtime
configure_logging("info", force_json=True)
prio, cpu, lock = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3] == "1"
out = {}
def loop_thread():
    out["refused"] = apply_realtime(prio, cpu, lock, get_logger("test"))
    out["thread_policy"] = os.sched_getscheduler(0)
    out["thread_priority"] = os.sched_getparam(0).sched_priority
    out["thread_affinity"] = sorted(os.sched_getaffinity(0))
t = threading.Thread(target=loop_thread)
t.start()
t.join()
out["main_policy"] = os.sched_getscheduler(0)
out["main_affinity"] = sorted(os.sched_getaffinity(0))
with open("/proc/self/status") as f:
    out["vm_lck_kb"] = int(next(l for l in f if l.startswith("VmLck:")).split()[1])
print(json.dumps(out))
"""


class RecordingLog:
    def __init__(self) -> None:
        self.events: list[tuple[str, str, dict[str, Any]]] = []

    def warning(self, event: str, **kw: Any) -> None:
        self.events.append(("warning", event, kw))

    def info(self, event: str, **kw: Any) -> None:
        self.events.append(("info", event, kw))


def _probe(
    prio: int, cpu: int, lock: bool, unprivileged: bool
) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    cmd = [sys.executable, "-c", _PROBE, str(prio), str(cpu), "1" if lock else "0"]
    if unprivileged and os.geteuid() == 0:
        # Root without CAP_SYS_NICE / CAP_IPC_LOCK and with RLIMIT_RTPRIO 0: the
        # position of a service whose unit lacks LimitRTPRIO, refused by the kernel.
        cmd = [
            "setpriv",
            "--inh-caps=-all",
            "--ambient-caps=-all",
            "--bounding-set=-sys_nice,-ipc_lock",
            "prlimit",
            "--rtprio=0",
            "--memlock=65536",
            *cmd,
        ]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=60, check=False)
    assert proc.returncode == 0, proc.stderr  # refusals are never fatal
    logs = [json.loads(line) for line in proc.stderr.splitlines() if line.startswith("{")]
    return json.loads(proc.stdout), logs


def _can_be_unprivileged() -> bool:
    if os.geteuid() == 0:
        return shutil.which("setpriv") is not None and shutil.which("prlimit") is not None
    return (
        resource.getrlimit(resource.RLIMIT_RTPRIO)[0] == 0
        and not _has_cap(CAP_SYS_NICE)
        and not _has_cap(CAP_IPC_LOCK)
    )


@pytest.mark.skipif(not _can_be_unprivileged(), reason="cannot drop real-time privileges here")
def test_refused_privileges_are_returned_and_warned_once_each() -> None:
    result, logs = _probe(50, -1, True, unprivileged=True)
    assert sorted(result["refused"]) == ["lock_memory", "rt_priority"]
    warnings = [e for e in logs if e["level"] == "warning"]
    assert sorted(e["setting"] for e in warnings) == ["lock_memory", "rt_priority"]
    assert all(e["reason"] for e in warnings)
    assert "RLIMIT_MEMLOCK" in next(e for e in warnings if e["setting"] == "lock_memory")["reason"]
    assert result["thread_policy"] == os.SCHED_OTHER
    assert result["vm_lck_kb"] == 0


def _fifo_allowed() -> bool:
    try:
        soft = resource.getrlimit(resource.RLIMIT_RTPRIO)[0]
    except (OSError, ValueError):
        return False
    return _has_cap(CAP_SYS_NICE) or soft == resource.RLIM_INFINITY or soft >= 10


@pytest.mark.skipif(not _fifo_allowed(), reason="SCHED_FIFO not permitted in this environment")
def test_fifo_and_affinity_apply_to_the_calling_thread_only() -> None:
    cpu = max(os.sched_getaffinity(0))
    result, logs = _probe(10, cpu, False, unprivileged=False)
    if "rt_priority" in result["refused"]:
        pytest.skip("kernel refused SCHED_FIFO (container without RT budget)")
    assert result["refused"] == []
    assert result["thread_policy"] == os.SCHED_FIFO
    assert result["thread_priority"] == 10
    assert result["thread_affinity"] == [cpu]
    # The main thread keeps its policy and CPUs: only the loop thread is real-time.
    assert result["main_policy"] == os.SCHED_OTHER
    assert result["main_affinity"] == sorted(os.sched_getaffinity(0))
    assert [e["event"] for e in logs] == ["realtime setup"]


@pytest.mark.skipif(
    not (
        _has_cap(CAP_IPC_LOCK)
        or resource.getrlimit(resource.RLIMIT_MEMLOCK)[0] == resource.RLIM_INFINITY
    ),
    reason="cannot lock memory here",
)
def test_lock_memory_locks_the_process() -> None:
    result, _logs = _probe(0, -1, True, unprivileged=False)
    assert result["refused"] == []
    assert result["vm_lck_kb"] > 0


def test_an_impossible_cpu_is_refused_not_fatal() -> None:
    log = RecordingLog()
    out: list[list[str]] = []
    thread = threading.Thread(target=lambda: out.append(apply_realtime(0, 4095, False, log)))
    thread.start()
    thread.join()
    assert out == [["cpu"]]
    warnings = [e for e in log.events if e[0] == "warning"]
    assert len(warnings) == 1 and warnings[0][2]["setting"] == "cpu"


def test_asking_for_nothing_changes_and_logs_nothing() -> None:
    log = RecordingLog()
    assert apply_realtime(0, -1, False, log) == []
    assert log.events == []


def test_frozen_gc_freezes_disables_and_restores() -> None:
    assert gc.isenabled()
    with frozen_gc():
        assert not gc.isenabled()
        assert gc.get_freeze_count() > 0
    assert gc.isenabled()
    assert gc.get_freeze_count() == 0


def test_frozen_gc_restores_on_exception_and_keeps_a_disabled_gc_disabled() -> None:
    gc.disable()
    try:
        with pytest.raises(RuntimeError), frozen_gc():
            raise RuntimeError("boom")
        assert not gc.isenabled()
        assert gc.get_freeze_count() == 0
    finally:
        gc.enable()
