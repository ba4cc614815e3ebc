"""The fakes' JSON-lines log: what happened reaches the file while the fake runs."""

from __future__ import annotations

import json
import time
from pathlib import Path

from drivers.fakes.far_end import EventLog


def _lines(path: Path) -> list[dict[str, object]]:
    return [json.loads(line) for line in path.read_text(encoding="utf-8").splitlines()]


def test_a_steady_current_after_a_change_reaches_the_file_within_the_interval(
    tmp_path: Path,
) -> None:
    path = tmp_path / "status.jsonl"
    with path.open("w", encoding="utf-8") as stream:
        log = EventLog(stream, flush_interval_s=0.1, keep=False)
        t0 = time.monotonic() + 1.0
        log.emit("applied", t0, current_a=0.0, cause="disabled")
        log.emit("applied", t0 + 0.05, current_a=1.0, cause="command")  # buffered: too soon
        assert [e["current_a"] for e in _lines(path)] == [0.0]
        log.flush_due(t0 + 0.08)  # not yet due
        assert len(_lines(path)) == 1
        # No further event follows (the current stays 1 A), yet the line must arrive.
        log.flush_due(t0 + 0.11)
        assert [e["current_a"] for e in _lines(path)] == [0.0, 1.0]
