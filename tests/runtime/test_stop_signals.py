"""Which signals become a safe stop, and what the handler does (issue 12, item 4).

The set of signals is checked against the kernel itself: a child process for every signal
number, with the default disposition, sends the signal to itself, and whether it died
says whether the default action terminates. The end-to-end replays against the real
daemon are in ``tests/adversarial/test_stall_and_signals.py``.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from collections.abc import Iterator

import pytest

from seatctl.runtime.stop_signals import (
    TERMINATING_SIGNALS,
    StopFlag,
    signal_name,
    stop_on_signals,
)

# Forks one child per signal number with the default disposition and reports which died.
_PROBE = r"""
import json, os, signal, time
uncatchable = {signal.SIGKILL, signal.SIGSTOP}
dies = []
for signum in range(1, signal.SIGRTMAX + 1):
    if signum in uncatchable or signum in (32, 33):  # 32, 33: kept by the C library
        continue
    pid = os.fork()
    if pid == 0:
        signal.signal(signum, signal.SIG_DFL)
        signal.pthread_sigmask(signal.SIG_UNBLOCK, [signum])
        os.kill(os.getpid(), signum)
        time.sleep(0.05)
        os._exit(0)
    _, status = os.waitpid(pid, os.WUNTRACED)
    if os.WIFSTOPPED(status):
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
    elif os.WIFSIGNALED(status):
        dies.append(signum)
print(json.dumps(dies))
"""
_SELF_FAULTS = {signal.SIGSEGV, signal.SIGBUS, signal.SIGILL, signal.SIGFPE}


@pytest.fixture
def restored_handlers() -> Iterator[None]:
    before = {s: signal.getsignal(s) for s in TERMINATING_SIGNALS}
    yield
    for s, handler in before.items():
        signal.signal(s, signal.SIG_DFL if handler is None else handler)


def test_every_signal_whose_default_ends_the_process_is_handled() -> None:
    out = subprocess.run(
        [sys.executable, "-c", _PROBE], capture_output=True, text=True, timeout=120, check=True
    )
    dies = set(json.loads(out.stdout))
    assert {signal.SIGHUP, signal.SIGUSR1, signal.SIGTERM} <= dies  # the probe works
    assert signal.SIGCHLD not in dies and signal.SIGWINCH not in dies
    assert set(TERMINATING_SIGNALS) == dies - _SELF_FAULTS, sorted(
        signal_name(s) for s in set(TERMINATING_SIGNALS) ^ (dies - _SELF_FAULTS)
    )


@pytest.mark.usefixtures("restored_handlers")
@pytest.mark.parametrize("sig", [signal.SIGHUP, signal.SIGUSR2, signal.SIGRTMIN + 3])
def test_a_signal_only_records_its_name_and_a_second_changes_nothing(sig: int) -> None:
    flag = StopFlag()
    with stop_on_signals(flag):
        signal.raise_signal(sig)
        signal.raise_signal(signal.SIGINT)  # no KeyboardInterrupt while guarded
        assert flag.reason == signal_name(sig)
    assert signal_name(signal.SIGRTMIN + 3) == "SIGRTMIN+3"


@pytest.mark.usefixtures("restored_handlers")
def test_handlers_are_restored_and_an_ignored_hangup_stays_ignored() -> None:
    signal.signal(signal.SIGHUP, signal.SIG_IGN)
    sigint_before = signal.getsignal(signal.SIGINT)
    flag = StopFlag()
    with stop_on_signals(flag):
        assert signal.getsignal(signal.SIGHUP) is signal.SIG_IGN  # nohup meant it
        assert signal.getsignal(signal.SIGINT) is not sigint_before
        signal.raise_signal(signal.SIGHUP)
    assert not flag
    assert signal.getsignal(signal.SIGINT) is sigint_before


@pytest.mark.usefixtures("restored_handlers")
def test_final_guard_leaves_the_signals_ignored_once_one_asked_for_the_stop() -> None:
    flag = StopFlag()
    with stop_on_signals(flag, final=True):
        os.kill(os.getpid(), signal.SIGTERM)
    assert flag.reason == "SIGTERM"
    # The process is on its way out: a late SIGTERM cannot kill it after the summary.
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_IGN
    calm = StopFlag()
    before = signal.getsignal(signal.SIGUSR1)
    with stop_on_signals(calm, final=True):
        pass
    assert signal.getsignal(signal.SIGUSR1) == before  # no signal: restored as usual
