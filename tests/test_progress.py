"""Progress of the command line's long steps when the output is not a terminal."""

from __future__ import annotations

import io

import pytest

from train.progress import LogProgress, progress


class Clock:
    """A clock the test advances by hand [s]."""

    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_log_lines_give_the_fraction_done_and_an_eta_from_the_rate_so_far() -> None:
    out, clock = io.StringIO(), Clock()
    log = LogProgress(200, "Rendezvous-v0 paper", out, every=10.0, clock=clock)
    clock.t += 30.0
    log.update(50)  # a quarter in 30 s: 90 s to go
    clock.t += 1.0
    log.update(1)  # neither 10 s since the last line nor a new tenth: no line
    log.update(0.5)
    clock.t += 20.0
    log.update(0.5)  # 20 s later: a line
    log.close()
    lines = out.getvalue().splitlines()
    assert lines[0] == "Rendezvous-v0 paper: 50/200 (25 %), elapsed 0:30, ETA 1:30"
    assert lines[1].startswith("Rendezvous-v0 paper: 52/200 (26 %), elapsed 0:51, ETA 2:")
    assert lines[2] == "Rendezvous-v0 paper: done in 0:51"
    assert len(lines) == 3


def test_a_line_at_each_tenth_even_when_fast() -> None:
    out, clock = io.StringIO(), Clock()
    log = LogProgress(10, "x", out, every=1e9, clock=clock)
    for _ in range(10):
        clock.t += 0.01
        log.update(1)
    assert log.lines == 10
    assert out.getvalue().splitlines()[-1].startswith("x: 10/10 (100 %)")


def test_progress_writes_log_lines_to_a_stream_that_is_not_a_terminal() -> None:
    out = io.StringIO()
    with progress(4, "figures", out) as update:
        for _ in range(4):
            update(1)
    text = out.getvalue()
    assert "figures: 4/4 (100 %)" in text and text.rstrip().endswith(text.rstrip().splitlines()[-1])
    assert "done in" in text.splitlines()[-1]


def test_no_work_is_refused() -> None:
    with pytest.raises(ValueError, match="total must be > 0, got 0"):
        LogProgress(0, "x")
