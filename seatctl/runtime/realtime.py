"""Real-time process setup for the loop thread: SCHED_FIFO, CPU pinning, mlockall, GC.

Every privilege is optional. A rig without ``LimitRTPRIO`` or ``CAP_IPC_LOCK`` still runs,
only with worse jitter, so each refusal is logged once as a warning with the kernel's
reason and returned to the caller, never raised (docs/design.md 8).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import gc
import os
import resource
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

__all__ = ["apply_realtime", "frozen_gc", "has_capability"]

# <sys/mman.h>
_MCL_CURRENT = 1
_MCL_FUTURE = 2
# <linux/capability.h>
CAP_IPC_LOCK = 14
CAP_SYS_NICE = 23


def has_capability(cap: int) -> bool:
    """Whether the effective capability set of this process holds ``cap``.

    Parameters
    ----------
    cap
        Capability number from ``<linux/capability.h>`` (e.g. ``CAP_IPC_LOCK = 14``).
    """
    try:
        with open("/proc/self/status", encoding="ascii") as status:
            for line in status:
                if line.startswith("CapEff:"):
                    return bool(int(line.split()[1], 16) >> cap & 1)
    except OSError:
        pass
    return False


def _set_fifo(rt_priority: int) -> str | None:
    # On Linux, sched_setscheduler(0, ...) acts on the calling *thread* (the kernel
    # schedules threads; pid 0 means "the caller's TID"), so the loop thread alone
    # becomes FIFO while the recorder's writer thread and the main thread stay
    # SCHED_OTHER and cannot starve it, nor it them beyond its own CPU.
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(rt_priority))
    except OSError as exc:
        soft, _hard = resource.getrlimit(resource.RLIMIT_RTPRIO)
        return (
            f"{exc.strerror} (RLIMIT_RTPRIO={soft}; "
            f"needs LimitRTPRIO>={rt_priority} or CAP_SYS_NICE)"
        )
    return None


def _set_affinity(cpu: int) -> str | None:
    # Also per calling thread on Linux (sched_setaffinity with pid 0).
    try:
        os.sched_setaffinity(0, {cpu})
    except OSError as exc:
        return f"{exc.strerror} (cpu {cpu}; online: {sorted(os.sched_getaffinity(0))})"
    return None


def _lock_memory() -> str | None:
    soft, _hard = resource.getrlimit(resource.RLIMIT_MEMLOCK)
    if soft != resource.RLIM_INFINITY and not has_capability(CAP_IPC_LOCK):
        # With a finite RLIMIT_MEMLOCK, MCL_FUTURE would make a later allocation (numpy,
        # h5py chunk cache) fail once the locked total reaches the limit: a crash in the
        # middle of a run is worse than page faults, so refuse up front.
        return (
            f"RLIMIT_MEMLOCK is {soft} bytes and CAP_IPC_LOCK is missing; set LimitMEMLOCK=infinity"
        )
    libc_name = ctypes.util.find_library("c") or "libc.so.6"
    try:
        libc = ctypes.CDLL(libc_name, use_errno=True)
    except OSError as exc:
        return f"cannot load libc: {exc}"
    if libc.mlockall(_MCL_CURRENT | _MCL_FUTURE) != 0:
        err = ctypes.get_errno()
        return f"mlockall: {os.strerror(err)}"
    return None


def apply_realtime(rt_priority: int, cpu: int, lock_memory: bool, log: Any) -> list[str]:
    """Make the calling thread a real-time loop thread, as far as privileges allow.

    Call it from the thread that runs the loop, once, before the first tick.

    Parameters
    ----------
    rt_priority
        SCHED_FIFO priority 1-99 for the calling thread (``runtime.rt_priority``);
        0 leaves the scheduling policy alone.
    cpu
        CPU to pin the calling thread to (``runtime.cpu``); -1 leaves affinity alone.
    lock_memory
        ``mlockall(MCL_CURRENT | MCL_FUTURE)`` for the whole process
        (``runtime.lock_memory``), so the loop never takes a page fault on swapped-out
        memory. Memory locking is per process, not per thread.
    log
        A structlog logger; one warning per refused setting, one info line at the end.

    Returns
    -------
    list of str
        Names of the refused settings (``"rt_priority"``, ``"cpu"``, ``"lock_memory"``);
        empty when everything asked for was granted.
    """
    refused: list[str] = []
    granted: list[str] = []
    steps: list[tuple[str, bool, Any]] = [
        ("rt_priority", rt_priority > 0, lambda: _set_fifo(rt_priority)),
        ("cpu", cpu >= 0, lambda: _set_affinity(cpu)),
        ("lock_memory", lock_memory, _lock_memory),
    ]
    for name, wanted, apply in steps:
        if not wanted:
            continue
        reason = apply()
        if reason is None:
            granted.append(name)
        else:
            refused.append(name)
            log.warning("realtime setting refused", setting=name, reason=reason)
    if granted or refused:
        log.info(
            "realtime setup",
            rt_priority=rt_priority,
            cpu=cpu,
            lock_memory=lock_memory,
            granted=granted,
            refused=refused,
        )
    return refused


@contextmanager
def frozen_gc() -> Iterator[None]:
    """Keep the cyclic garbage collector out of the loop.

    On entry: one full collection, then ``gc.freeze()`` moves every surviving object to
    the permanent generation (so a later collection would not even scan them) and
    ``gc.disable()`` stops automatic collections, whose pauses reach milliseconds.
    Reference counting still frees acyclic garbage, which is all the hot path makes.
    On exit the objects are unfrozen and collection is re-enabled if it was on before.
    """
    was_enabled = gc.isenabled()
    gc.collect()
    gc.freeze()
    gc.disable()
    try:
        yield
    finally:
        gc.unfreeze()
        if was_enabled:
            gc.enable()
