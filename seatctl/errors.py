"""The application's exception tree; `cli.py` turns these into messages and exit codes."""

from __future__ import annotations

from collections.abc import Iterable


class SeatctlError(Exception):
    """Base of every error seatctl raises on purpose."""


class UsageError(SeatctlError):
    """Bad user input (arguments, files, specs): the CLI exits 2 with the message."""


class ConfigError(UsageError):
    """A configuration key has a bad value or does not exist.

    Parameters
    ----------
    key
        Dotted path of the offending key (``plant.mass_kg``).
    problem
        What is wrong with it.
    allowed
        What would have been accepted (a range, a type, or valid names).
    """

    def __init__(self, key: str, problem: str, allowed: str | Iterable[str] | None = None) -> None:
        self.key = key
        self.problem = problem
        if allowed is None or isinstance(allowed, str):
            self.allowed = allowed
        else:
            self.allowed = ", ".join(sorted(allowed))
        message = f"config key '{key}': {problem}"
        if self.allowed:
            message += f" (allowed: {self.allowed})"
        super().__init__(message)


class InputFileError(UsageError):
    """A data file (CSV, recording) cannot be used; names the file and the problem."""

    def __init__(self, path: str, problem: str) -> None:
        self.path = path
        self.problem = problem
        super().__init__(f"{path}: {problem}")
