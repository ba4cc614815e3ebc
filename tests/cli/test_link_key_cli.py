"""A bad ``backend.udp.auth_key_file`` stops the daemon and the fake target with exit 2."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest
from seatctl_children import child_env, seatctl_command

KEY = "backend.udp.auth_key_file"


def _key(tmp_path: Path, problem: str) -> Path:
    path = tmp_path / "link.key"
    if problem == "missing":
        return path
    content = {"empty": b"", "short": b"0123456789"}.get(problem, os.urandom(32))
    path.write_bytes(content)
    path.chmod(0o644 if problem == "group_readable" else 0o600)
    return path


@pytest.mark.parametrize("command", ["run", "fake-target"])
@pytest.mark.parametrize(
    ("problem", "says"),
    [
        ("missing", "cannot open the key file: No such file or directory"),
        ("empty", "the key file is empty"),
        ("short", "the key is 10 bytes, too short"),
        ("group_readable", "mode -rw-r--r-- lets group or others read or write it"),
    ],
)
def test_an_unusable_key_file_is_refused_with_exit_2(
    tmp_path: Path, command: str, problem: str, says: str
) -> None:
    path = _key(tmp_path, problem)
    args = [command, "--config", "rig-udp", "--set", f"{KEY}={path}", "--duration", "1"]
    if command == "run":
        args += ["--backend", "udp"]
    out = subprocess.run([*seatctl_command(), *args], env=child_env(), capture_output=True,
                         text=True, timeout=120)  # fmt: skip
    assert out.returncode == 2, out.stderr
    assert KEY in out.stderr and str(path) in out.stderr and says in out.stderr
    assert "Traceback" not in out.stderr
    # Refused before anything was bound or sent: no socket, no safe-setpoint warning.
    assert "udp_open" not in out.stderr and "amplifier_safe" not in out.stderr
