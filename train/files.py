"""Output files written whole or not at all: each is written under a temporary name in its
folder and renamed over the target (``os.replace``, atomic on POSIX), so an interrupted
command never leaves a half-written CSV, JSON, figure or model behind."""

from __future__ import annotations

import os
import platform
import sys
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


def machine() -> str:
    """The machine a result ran on: architecture, cores, Python."""
    return f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}"


def result_stem(env_id: str, env_kwargs: dict[str, Any]) -> str:
    """The file stem of one env id and config's results (``evaluate``, ``sweep``)."""
    stem = env_id.split("/")[-1].lower() + "".join(
        f"_{k}-{str(v).replace(', ', '-')}" for k, v in sorted(env_kwargs.items())
    )
    return "".join(c if c.isalnum() or c in "-_." else "" for c in stem)


def results_meta(
    env_id: str, env_kwargs: dict[str, Any], policies: Any, episodes: int, seed: int,
    vectorized: bool, elapsed: float, **extra: Any,
) -> dict[str, Any]:  # fmt: skip
    """The record of one env id and config's results beside its table (``evaluate``,
    ``sweep``): what ran, on which seeds, on which machine, by which command and version."""
    from vision_guidance_env import __version__

    return {
        "env_id": env_id,
        "env_kwargs": env_kwargs,
        "policies": list(policies),
        "episodes": episodes,
        "seeds": [seed, seed + episodes - 1],
        "vectorized": vectorized,
        **extra,
        "machine": machine(),
        "wall_time_s": elapsed,
        "command": " ".join(sys.argv),
        "version": __version__,
    }
