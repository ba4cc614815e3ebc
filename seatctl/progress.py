"""A tiny text progress bar on stderr, with rate and ETA, for long offline commands.

Interactive users want to see that a fit or a campaign is moving; logs and pipes do not
want carriage-return noise, so the bar stays quiet when its stream is not a terminal
unless ``force`` is set. It never touches stdout, where results and JSON go.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from types import TracebackType
from typing import TextIO


def _format_duration(seconds: float) -> str:
    if not seconds < 360000.0:  # also catches inf and NaN
        return "--:--"
    whole = round(seconds)
    minutes, secs = divmod(whole, 60)
    hours, minutes = divmod(minutes, 60)
    return f"{hours}:{minutes:02d}:{secs:02d}" if hours else f"{minutes:02d}:{secs:02d}"


class Progress:
    """Progress of ``total`` work items, drawn as ``label [####----] 3/8 1.2/s ETA 00:04``.

    Parameters
    ----------
    total
        Number of items expected (``None`` or 0: unknown, shows count and rate only).
    label
        Short text in front of the bar.
    stream
        Where to draw (default ``sys.stderr``).
    force
        Draw even when ``stream`` is not a TTY (tests, CI logs that want it).
    width
        Bar width in characters.
    min_interval_s
        Redraw at most this often, so a tight loop does not spend its time printing.
    clock
        Monotonic time source in seconds (injectable for tests).

    Examples
    --------
    >>> with Progress(3, "fit", force=False) as bar:
    ...     for _ in range(3):
    ...         bar.update()
    """

    def __init__(
        self,
        total: int | None,
        label: str = "",
        *,
        stream: TextIO | None = None,
        force: bool = False,
        width: int = 24,
        min_interval_s: float = 0.1,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.total = total if total and total > 0 else None
        self.label = label
        self.stream = sys.stderr if stream is None else stream
        isatty = getattr(self.stream, "isatty", None)
        self.enabled = force or bool(isatty is not None and isatty())
        self.width = max(1, width)
        self.min_interval_s = min_interval_s
        self.clock = clock
        self.count = 0
        self.closed = False
        self._start = clock()
        self._last_draw = -float("inf")
        self._last_len = 0

    @property
    def elapsed_s(self) -> float:
        """Seconds since the bar was created."""
        return self.clock() - self._start

    @property
    def rate(self) -> float:
        """Items per second so far (0 before the first item)."""
        elapsed = self.elapsed_s
        return self.count / elapsed if elapsed > 0.0 else 0.0

    @property
    def eta_s(self) -> float:
        """Estimated seconds to completion (inf when unknown)."""
        rate = self.rate
        if self.total is None or rate <= 0.0:
            return float("inf")
        return max(0.0, (self.total - self.count) / rate)

    def render(self) -> str:
        """The bar's current text, without the carriage return."""
        head = f"{self.label} " if self.label else ""
        rate = f"{self.rate:.3g}/s"
        if self.total is None:
            return f"{head}{self.count} {rate} {_format_duration(self.elapsed_s)}"
        fraction = min(1.0, self.count / self.total)
        filled = round(fraction * self.width)
        bar = "#" * filled + "-" * (self.width - filled)
        return f"{head}[{bar}] {self.count}/{self.total} {rate} ETA {_format_duration(self.eta_s)}"

    def _draw(self, *, final: bool = False) -> None:
        if not self.enabled:
            return
        now = self.clock()
        if not final and now - self._last_draw < self.min_interval_s:
            return
        self._last_draw = now
        text = self.render()
        # Pad over the previous line: a shorter redraw would leave its tail visible.
        pad = " " * max(0, self._last_len - len(text))
        self._last_len = len(text)
        self.stream.write(f"\r{text}{pad}" + ("\n" if final else ""))
        self.stream.flush()

    def update(self, n: int = 1) -> None:
        """Record ``n`` more finished items and redraw if due."""
        if self.closed:
            return
        self.count += n
        self._draw(final=False)

    def close(self) -> None:
        """Draw the final state and end the line; further updates are ignored."""
        if self.closed:
            return
        self._draw(final=True)
        self.closed = True

    def __enter__(self) -> Progress:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
