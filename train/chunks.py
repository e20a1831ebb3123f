"""Finished chunks of a long run kept on disk, so an interrupted run continues where it stopped.

A long Monte Carlo run (``evaluate``, ``sweep``, the docs' cells) is split into chunks of a
fixed number of episodes, each one native batch (``train.evaluate.run_batch``): the chunks do
not depend on how the run is interrupted, so a resumed run computes exactly what an
uninterrupted one computes. A ``ChunkStore`` is a folder holding one JSON file per finished
chunk, each file written whole or not at all, under a key of everything the chunks depend on
(what runs, the seeds, the chunk size, the sources): chunks of another key are never read.
"""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path
from typing import Any

from train.files import atomic_write_text


def key_of(*parts: Any) -> str:
    """A 16-hex-digit hash of ``parts`` (JSON-serialisable, e.g. a config and a source hash)."""
    return hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()[:16]


class ChunkStore:
    """The finished chunks of one run in ``folder``, under ``key``.

    ``load(name)`` gives a stored chunk (``None`` if it is not stored under this key),
    ``save(name, value)`` stores one atomically, ``discard_others()`` removes the chunks of
    other keys, ``clear()`` the whole folder (once the run's output is written)."""

    def __init__(self, folder: Path, key: str) -> None:
        self.folder = Path(folder)
        self.key = key

    def _path(self, name: str) -> Path:
        return self.folder / f"{self.key}-{name}.json"

    def has(self, name: str) -> bool:
        return self._path(name).exists()

    def load(self, name: str) -> Any:
        path = self._path(name)
        return json.loads(path.read_text()) if path.exists() else None

    def save(self, name: str, value: Any) -> None:
        self.folder.mkdir(parents=True, exist_ok=True)
        atomic_write_text(self._path(name), json.dumps(value))

    def stored(self) -> list[str]:
        """The names of the chunks stored under this key."""
        prefix = f"{self.key}-"
        return sorted(p.stem[len(prefix) :] for p in self.folder.glob(f"{prefix}*.json"))

    def others(self) -> list[Path]:
        """Chunk files of other keys (an earlier run of other code or settings)."""
        return sorted(p for p in self.folder.glob("*.json") if not p.name.startswith(self.key))

    def discard_others(self) -> int:
        """Remove the chunks of other keys; how many."""
        paths = self.others()
        for path in paths:
            path.unlink()
        return len(paths)

    def clear(self) -> None:
        shutil.rmtree(self.folder, ignore_errors=True)
