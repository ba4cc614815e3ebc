"""The scope's systemd unit is independent of the daemon's (``systemd-analyze verify`` of
both units is in test_systemd_unit.py)."""

from __future__ import annotations

from pathlib import Path

UNITS = Path(__file__).resolve().parents[2] / "systemd"
SCOPE_UNIT = UNITS / "seatctl-scope.service"


def _settings(text: str) -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    for raw in text.splitlines():
        line = raw.strip()
        if not line or line.startswith(("#", ";", "[")):
            continue
        key, _, value = line.partition("=")
        out.setdefault(key, []).append(value)
    return out


def test_scope_unit_never_binds_its_fate_to_the_daemons() -> None:
    s = _settings(SCOPE_UNIT.read_text())
    for key in ("Requires", "Requisite", "BindsTo", "PartOf", "Wants", "Conflicts"):
        assert key not in s, key
    assert s["ExecStart"][0].startswith("/usr/local/bin/seatctl scope --bind 127.0.0.1:8470")
    assert "--socket /run/seatctl/telemetry.sock" in s["ExecStart"][0]
    daemon = _settings((UNITS / "seatctl.service").read_text())
    assert daemon["RuntimeDirectory"] == ["seatctl"]  # where the socket lives
    assert "seatctl-scope" not in (UNITS / "seatctl.service").read_text().split("[Service]")[0]
