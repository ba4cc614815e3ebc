"""Start one of the daemon's helper processes (the recorder writer, the telemetry server)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path


def start_helper(module: str, fd: int, *, read_stdout: bool) -> subprocess.Popen[bytes]:
    """Run ``python -m module fd`` as a helper of the daemon, handed the descriptor ``fd``.

    Parameters
    ----------
    module
        The helper's module (``seatctl.runtime.recorder_writer`` ...).
    fd
        The shared-memory descriptor it maps; passed on its command line.
    read_stdout
        Give the caller a pipe from the helper's stdout (its messages to the daemon).

    Returns
    -------
    subprocess.Popen
        The helper, with a pipe to its stdin: it ends when the daemon closes the pipe or
        dies. It runs in its own session, so a Ctrl-C or hang-up at the daemon's terminal
        is the daemon's to handle and cannot end the helper first.
    """
    import seatctl

    env = dict(os.environ)
    # The child must import this very seatctl, however the daemon found it.
    package_root = str(Path(seatctl.__file__).resolve().parents[1])
    env["PYTHONPATH"] = os.pathsep.join(p for p in (package_root, env.get("PYTHONPATH")) if p)
    for name in ("NOTIFY_SOCKET", "WATCHDOG_USEC", "WATCHDOG_PID"):
        env.pop(name, None)  # systemd hears the daemon only
    return subprocess.Popen(
        [sys.executable, "-m", module, str(fd)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE if read_stdout else None,
        pass_fds=(fd,),
        env=env,
        start_new_session=True,
    )
