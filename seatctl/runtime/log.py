"""structlog setup: JSON lines for machines, readable lines for people.

Under systemd (``INVOCATION_ID`` or ``JOURNAL_STREAM`` in the environment) or whenever
stderr is not a terminal, every event is one JSON object per line, which journald
stores as-is and ``journalctl -o cat | jq`` reads back; on a terminal the console
renderer is used. Nothing here runs per tick: the loop keeps counters and logs them
every ``runtime.status_interval_s`` (docs/design.md 8).
"""

from __future__ import annotations

import logging
import os
import sys
from collections.abc import Mapping
from typing import IO, Any, TextIO, cast

import structlog

__all__ = ["configure_logging", "get_logger", "wants_json"]

_LEVELS = {
    "debug": logging.DEBUG,
    "info": logging.INFO,
    "warning": logging.WARNING,
    "error": logging.ERROR,
    "critical": logging.CRITICAL,
}


def wants_json(stream: IO[str], env: Mapping[str, str] | None = None) -> bool:
    """True when logs should be JSON lines: under systemd, or not writing to a TTY.

    Parameters
    ----------
    stream
        Where the logs go.
    env
        Environment to inspect (default ``os.environ``).
    """
    env = os.environ if env is None else env
    if env.get("INVOCATION_ID") or env.get("JOURNAL_STREAM"):
        return True
    isatty = getattr(stream, "isatty", None)
    return not (callable(isatty) and isatty())


def _json_default(value: Any) -> Any:
    # numpy scalars and arrays end up in events (timing figures); make them plain.
    item = getattr(value, "tolist", None)
    if callable(item):
        return item()
    return repr(value)


def configure_logging(
    level: str | int = "info",
    force_json: bool | None = None,
    stream: IO[str] | None = None,
    status_line: bool = False,
) -> None:
    """Configure structlog for the whole process.

    Parameters
    ----------
    level
        Minimum level, a name (``"info"``) or a :mod:`logging` number.
    force_json
        True/False forces JSON or console output; None decides with :func:`wants_json`.
    stream
        Where to write (default ``sys.stderr``, resolved now).
    status_line
        A live status line shares the console (``seatctl run`` on a TTY): the periodic
        ``loop`` event is left to it, and each console line first clears that line.
    """
    if isinstance(level, str):
        try:
            level_number = _LEVELS[level.lower()]
        except KeyError:
            raise ValueError(f"unknown log level {level!r}; use one of {sorted(_LEVELS)}") from None
    else:
        level_number = int(level)
    out = sys.stderr if stream is None else stream
    as_json = wants_json(out) if force_json is None else force_json
    processors: list[Any] = [
        structlog.contextvars.merge_contextvars,
        structlog.processors.add_log_level,
        structlog.processors.TimeStamper(fmt="iso", utc=True),
        structlog.processors.StackInfoRenderer(),
    ]
    if as_json:
        processors += [
            structlog.processors.format_exc_info,
            structlog.processors.JSONRenderer(default=_json_default),
        ]
    else:
        if status_line:
            processors.insert(0, _drop_loop_event)
        processors.append(structlog.dev.ConsoleRenderer(colors=_colour(out)))
        if status_line:
            processors.append(_clear_status_line)
    structlog.configure(
        processors=processors,
        wrapper_class=structlog.make_filtering_bound_logger(level_number),
        logger_factory=structlog.PrintLoggerFactory(file=cast(TextIO, out)),
        # Not cached: a later configure_logging (tests, `--log-level`) must take effect on
        # loggers fetched earlier; nothing logs per tick, so the lookup cost is irrelevant.
        cache_logger_on_first_use=False,
    )


def _drop_loop_event(_logger: Any, _name: str, event: dict[str, Any]) -> dict[str, Any]:
    # The status line shows these figures twice a second; the 5 s line would tear it.
    if event.get("event") == "loop":
        raise structlog.DropEvent
    return event


def _clear_status_line(_logger: Any, _name: str, line: str) -> str:
    return "\r\x1b[K" + line


def _colour(stream: IO[str]) -> bool:
    isatty = getattr(stream, "isatty", None)
    return bool(callable(isatty) and isatty()) and "NO_COLOR" not in os.environ


def get_logger(name: str, **context: Any) -> Any:
    """A structlog logger whose events carry ``logger=name`` and ``context``.

    Parameters
    ----------
    name
        Component name, e.g. ``"seatctl.runtime.recorder"``.
    **context
        Key-value pairs bound into every event.
    """
    return structlog.get_logger(name).bind(logger=name, **context)
