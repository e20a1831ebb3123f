"""Progress of the long steps of the command line: a tqdm bar on a terminal, log lines with the
elapsed time and an ETA when the output is a file or a pipe (a CI log, ``make demo > log``)."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, TextIO

LOG_EVERY_S = 10.0
"""Seconds between two log lines of a step that is not on a terminal (also one at each tenth
of the work)."""


def _clock(seconds: float) -> str:
    """``m:ss`` (``h:mm:ss`` past an hour) of ``seconds``."""
    s = max(int(round(seconds)), 0)
    h, rest = divmod(s, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


class LogProgress:
    """Progress as log lines on ``stream``: at most one every ``every`` seconds or tenth of
    ``total``, each ``desc: done/total (pct), elapsed m:ss, ETA m:ss``, and one at the end.

    Args:
        total: the amount of work (episodes, steps; ``update`` may add fractions).
        desc: the step's name at the start of each line.
        stream: where the lines go (default ``sys.stderr``).
        every: seconds between two lines (``LOG_EVERY_S``).
        clock: the time source [s] (``time.monotonic``; a test passes its own).
    """

    def __init__(
        self,
        total: float,
        desc: str,
        stream: TextIO | None = None,
        every: float = LOG_EVERY_S,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if total <= 0:
            raise ValueError(f"total must be > 0, got {total!r}")
        self.total = float(total)
        self.desc = desc
        self.stream = stream if stream is not None else sys.stderr
        self.every = every
        self.clock = clock
        self.start = clock()
        self.done = 0.0
        self._last_time = self.start
        self._last_tenth = 0
        self.lines = 0

    def line(self) -> str:
        """The current progress line."""
        elapsed = self.clock() - self.start
        frac = min(self.done / self.total, 1.0)
        eta = elapsed * (1.0 - frac) / frac if frac > 0 else float("nan")
        eta_text = _clock(eta) if frac > 0 else "?"
        whole = abs(self.done - round(self.done)) < 1e-9
        done = f"{self.done:.0f}" if whole else f"{self.done:.1f}"
        return (
            f"{self.desc}: {done}/{self.total:.0f} ({100 * frac:.0f} %), "
            f"elapsed {_clock(elapsed)}, ETA {eta_text}"
        )

    def update(self, n: float = 1.0) -> None:
        """Add ``n`` to the work done; write a line when one is due."""
        self.done += n
        now = self.clock()
        tenth = int(10 * min(self.done / self.total, 1.0))
        if now - self._last_time >= self.every or tenth > self._last_tenth:
            self._write()
            self._last_time, self._last_tenth = now, tenth

    def close(self) -> None:
        """The closing line (``done`` in m:ss)."""
        elapsed = self.clock() - self.start
        print(f"{self.desc}: done in {_clock(elapsed)}", file=self.stream, flush=True)
        self.lines += 1

    def _write(self) -> None:
        print(self.line(), file=self.stream, flush=True)
        self.lines += 1


@contextmanager
def progress(total: float, desc: str, stream: TextIO | None = None) -> Iterator[Any]:
    """A progress display of ``total`` units for the ``with`` block; yields its ``update(n)``.

    On a terminal, a tqdm bar (rate and ETA) that disappears however the block ends; otherwise
    log lines (``LogProgress``), closed by a ``done`` line when the block ends normally."""
    stream = stream if stream is not None else sys.stderr
    if stream.isatty():
        from tqdm.auto import tqdm

        bar = tqdm(total=total, desc=desc, file=stream, leave=False)
        try:
            yield bar.update
        finally:
            bar.close()
        return
    log = LogProgress(total, desc, stream)
    yield log.update  # no closing line when the block fails: its error is the last line
    log.close()
