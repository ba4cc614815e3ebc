"""structlog setup: JSON lines under systemd or off a TTY, console lines on a TTY."""

from __future__ import annotations

import io
import json
import os
from collections.abc import Iterator

import numpy as np
import pytest
import structlog

from seatctl.runtime.log import configure_logging, get_logger, wants_json


@pytest.fixture(autouse=True)
def _restore_logging() -> Iterator[None]:
    # Other tests expect structlog's defaults, not whatever the last test configured.
    yield
    structlog.reset_defaults()


class FakeTty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_pipe_gets_one_json_object_per_event() -> None:
    out = io.StringIO()
    configure_logging("info", stream=out)
    log = get_logger("seatctl.test", run="r1")
    log.info("loop", ticks=5000, wake_p99_s=np.float64(1.2e-5), counts=np.array([1, 2]))
    log.debug("hidden")
    lines = out.getvalue().splitlines()
    assert len(lines) == 1
    event = json.loads(lines[0])
    assert event["event"] == "loop"
    assert event["level"] == "info"
    assert event["logger"] == "seatctl.test"
    assert event["run"] == "r1"
    assert event["wake_p99_s"] == pytest.approx(1.2e-5)
    assert event["counts"] == [1, 2]
    assert "timestamp" in event


def test_tty_gets_readable_console_lines(monkeypatch: pytest.MonkeyPatch) -> None:
    for key in ("INVOCATION_ID", "JOURNAL_STREAM"):
        monkeypatch.delenv(key, raising=False)
    out = FakeTty()
    configure_logging("debug", stream=out)
    get_logger("seatctl.test").warning("realtime setting refused", setting="cpu")
    text = out.getvalue()
    assert "realtime setting refused" in text and "setting" in text
    with pytest.raises(json.JSONDecodeError):
        json.loads(text.splitlines()[0])


@pytest.mark.parametrize("key", ["INVOCATION_ID", "JOURNAL_STREAM"])
def test_systemd_environment_means_json_even_on_a_tty(key: str) -> None:
    assert wants_json(FakeTty(), {key: "8:1234"})
    assert not wants_json(FakeTty(), {})
    assert wants_json(io.StringIO(), {})


def test_systemd_detection_reads_the_process_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("INVOCATION_ID", "0123abcd")
    out = FakeTty()
    configure_logging("info", stream=out)
    get_logger("x").info("ready")
    assert json.loads(out.getvalue())["event"] == "ready"
    assert os.environ["INVOCATION_ID"] == "0123abcd"


def test_force_json_false_overrides_a_pipe() -> None:
    out = io.StringIO()
    configure_logging("info", force_json=False, stream=out)
    get_logger("x").info("hello", a=1)
    assert not out.getvalue().startswith("{")


def test_unknown_level_is_refused() -> None:
    with pytest.raises(ValueError, match="log level"):
        configure_logging("loud")
