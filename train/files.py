"""Output files written whole or not at all: each is written under a temporary name in its
folder and renamed over the target (``os.replace``, atomic on POSIX), so an interrupted
command never leaves a half-written CSV, JSON, figure or model behind."""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any


def _temporary(path: Path) -> Path:
    """A name beside ``path`` with its suffix (writers that choose the format by it)."""
    return path.with_name(f".{path.stem}.partial-{os.getpid()}{path.suffix}")


@contextmanager
def atomic_open(path: str | Path, mode: str = "w", **kwargs: Any) -> Iterator[IO[Any]]:
    """``open(path, mode)`` whose content appears at ``path`` only when the block ends
    without an exception."""
    path = Path(path)
    tmp = _temporary(path)
    try:
        with open(tmp, mode, **kwargs) as fh:
            yield fh
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def atomic_write_text(path: str | Path, text: str) -> None:
    """``Path.write_text``, whole or not at all."""
    with atomic_open(path, "w") as fh:
        fh.write(text)


def atomic_save(path: str | Path, save: Callable[[Path], Any]) -> None:
    """``save(tmp)`` (a writer that takes a path: ``model.save``, ``fig.savefig``), then the
    rename to ``path``."""
    path = Path(path)
    tmp = _temporary(path)
    try:
        save(tmp)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_study(
    out: Path, name: str, rows: list[dict[str, Any]], meta: dict[str, Any], fig: Any
) -> None:
    """A study's outputs in ``out``: ``name.csv`` (one row per dict), ``name.json`` (``meta``
    with the rows) and ``name.png`` (the matplotlib figure ``fig``, drawn before any file is
    written), each whole or not at all."""
    import csv
    import json

    out.mkdir(parents=True, exist_ok=True)
    with atomic_open(out / f"{name}.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    atomic_write_text(out / f"{name}.json", json.dumps({**meta, "rows": rows}, indent=2) + "\n")
    atomic_save(out / f"{name}.png", lambda tmp: fig.savefig(tmp))
