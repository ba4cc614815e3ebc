"""The stderr progress bar (seatctl/progress.py)."""

from __future__ import annotations

import io

from seatctl.progress import Progress


class _Clock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_bar_shows_count_rate_and_eta_from_elapsed_time() -> None:
    clock = _Clock()
    bar = Progress(4, "fit", stream=_Tty(), clock=clock, width=8)
    clock.now = 2.0
    bar.update()
    # 1 item in 2 s: 0.5/s, 3 left -> 6 s.
    assert bar.rate == 0.5
    assert bar.eta_s == 6.0
    assert bar.render() == "fit [##------] 1/4 0.5/s ETA 00:06"


def test_quiet_when_stream_is_not_a_terminal() -> None:
    stream = io.StringIO()
    with Progress(3, "fit", stream=stream, min_interval_s=0.0) as bar:
        bar.update(3)
    assert stream.getvalue() == ""


def test_force_draws_on_a_pipe_and_close_ends_the_line() -> None:
    stream = io.StringIO()
    clock = _Clock()
    with Progress(2, "fit", stream=stream, force=True, clock=clock, min_interval_s=0.0) as bar:
        clock.now = 1.0
        bar.update()
        clock.now = 2.0
        bar.update()
    text = stream.getvalue()
    assert text.startswith("\rfit [")
    assert text.endswith("2/2 1/s ETA 00:00\n")
    bar.update()  # after close: ignored, nothing more written
    assert stream.getvalue() == text


def test_redraws_are_rate_limited() -> None:
    stream = _Tty()
    clock = _Clock()
    bar = Progress(1000, "", stream=stream, clock=clock, min_interval_s=0.5)
    for _ in range(100):
        bar.update()  # clock frozen: only the first update draws
    assert stream.getvalue().count("\r") == 1
    assert bar.count == 100


def test_unknown_total_shows_count_without_eta() -> None:
    clock = _Clock()
    bar = Progress(None, "read", stream=_Tty(), clock=clock)
    clock.now = 65.0
    bar.update(13)
    assert bar.render() == "read 13 0.2/s 01:05"
