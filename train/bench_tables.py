"""The benchmarks' records (``docs/data/bench/``) and their tables for the docs.

Each benchmark script (``benchmarks/*.py``) run with ``--record PATH`` writes what it printed as
a JSON record (``write_record``): its tables (each a header and rows of the printed text, and
the lines printed after it), with the run's provenance: the machine (``train.files.machine``),
the load average at its start and end (``os.getloadavg``: 1, 5 and 15 minutes), the date (UTC),
the command line, the package versions loaded, the commit and the run's wall time [s].

``blocks`` makes a generated block of each record (``train.tables.Block``, rendered by
``vision-guidance results --render``): ``bench/STEM`` (the record ``STEM.json``: its provenance
line, its setup and every table) and ``bench/STEM/KEY`` (the provenance line and one table).
The timings are carried as printed and never compared; the docs' test compares a page's block
with its rendering, so a page is stale when its record changes.
"""

from __future__ import annotations

import json
import os
import shlex
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from train.tables import Block

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "docs" / "data" / "bench"
"""Where the benchmarks' records are committed (one JSON file per script and run)."""

FORMAT = 1
"""The records' format version."""

REQUIRED = (
    "format",
    "script",
    "command",
    "setup",
    "provenance.machine",
    "provenance.load_average.start",
    "provenance.load_average.end",
    "provenance.date",
    "provenance.wall_s",
    "provenance.versions",
    "tables",
)
"""The fields every record has (dotted: nested)."""

TABLE_REQUIRED = ("key", "columns", "rows")
"""The fields every table of a record has."""

VERSIONED = ("numpy", "gymnasium", "torch", "stable_baselines3", "ray")
"""The libraries whose version a record states when the run loaded them."""


@dataclass(frozen=True)
class Table:
    """One printed table: its ``key`` (unique in its record; the block ``bench/STEM/KEY``), its
    ``columns`` and ``rows`` (the printed cells' text), an optional ``title`` printed before it
    and ``notes`` (lines printed after it)."""

    key: str
    columns: list[str]
    rows: list[list[str]]
    title: str = ""
    notes: list[str] = field(default_factory=list)

    def markdown(self) -> str:
        """The table as the script prints it (header, rule, rows; no trailing newline)."""
        lines = ["| " + " | ".join(self.columns) + " |", "|" + "---|" * len(self.columns)]
        lines += ["| " + " | ".join(row) + " |" for row in self.rows]
        return "\n".join(lines)

    @classmethod
    def from_markdown(cls, key: str, text: str, title: str = "") -> Table:
        """A table from markdown text (a header line, a rule, a line per row)."""
        lines = [ln.strip() for ln in text.strip().splitlines()]

        def cells(line: str) -> list[str]:
            return [c.strip() for c in line.strip("|").split("|")]

        return cls(key, cells(lines[0]), [cells(ln) for ln in lines[2:]], title)


def _commit() -> dict[str, Any]:
    """The commit the run's code is at and the source files changed from it (``None`` outside
    a git checkout)."""

    def git(*args: str) -> str:
        return subprocess.run(
            ["git", *args], cwd=ROOT, capture_output=True, text=True, check=True
        ).stdout.rstrip()  # not the first status line's leading space

    try:
        head = git("rev-parse", "--short=12", "HEAD")
        changed = git(
            "status", "--porcelain", "--", "vision_guidance_env", "policies", "train", "benchmarks"
        )
    except (OSError, subprocess.CalledProcessError):
        return {"commit": None, "changed": []}
    return {"commit": head, "changed": [ln[3:] for ln in changed.splitlines()]}


def _versions() -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    out = {"python": sys.version.split()[0]}
    try:
        out["vision-guidance"] = version("vision-guidance")
    except PackageNotFoundError:
        pass
    for name in VERSIONED:
        module = sys.modules.get(name)
        if module is not None and hasattr(module, "__version__"):
            out[name] = str(module.__version__)
    return out


class Recorder:
    """The provenance of one benchmark run: made at its start (the load average then), and
    ``write`` at its end."""

    def __init__(self, script: str, argv: Sequence[str] | None) -> None:
        """``script``: the file name under ``benchmarks/``; ``argv``: its arguments
        (``None``: ``sys.argv[1:]``)."""
        self.script = script
        args = list(sys.argv[1:] if argv is None else argv)
        self.command = shlex.join(["python", f"benchmarks/{script}", *args])
        self.load_start = list(os.getloadavg())
        self.started = time.perf_counter()
        self.date = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
        self.code = _commit()  # the code as the run starts

    def write(self, path: str | Path, setup: str, tables: Sequence[Table]) -> None:
        """Write the record of the run to ``path`` (JSON, whole or not at all): ``setup``,
        one line of the run's settings, and its ``tables``."""
        from train.files import atomic_write_text, machine

        keys = [t.key for t in tables]
        if len(set(keys)) != len(keys):
            raise ValueError(f"table keys must be unique, got {keys}")
        record = {
            "format": FORMAT,
            "script": self.script,
            "command": self.command,
            "setup": setup,
            "provenance": {
                "machine": machine(),
                "load_average": {"start": self.load_start, "end": list(os.getloadavg())},
                "date": self.date,
                "wall_s": time.perf_counter() - self.started,
                "versions": _versions(),
                **self.code,
            },
            "tables": [
                {"key": t.key, "title": t.title, "columns": t.columns, "rows": t.rows,
                 "notes": t.notes}
                for t in tables
            ],
        }  # fmt: skip
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(path, json.dumps(record, indent=1) + "\n")


def _name(path: Path) -> str:
    try:
        return str(path.relative_to(ROOT))
    except ValueError:
        return str(path)


def load_record(path: str | Path) -> dict[str, Any]:
    """The record at ``path``, checked.

    Raises:
        ValueError: the file is not JSON, or lacks a field (naming the file and the field).
    """
    path = Path(path)
    try:
        record = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{_name(path)}: not a benchmark record (not JSON: {exc})") from exc
    for dotted in REQUIRED:
        value: Any = record
        for part in dotted.split("."):
            if not isinstance(value, dict) or part not in value:
                raise ValueError(f"{_name(path)}: benchmark record without field {dotted!r}")
            value = value[part]
    for i, table in enumerate(record["tables"]):
        for key in TABLE_REQUIRED:
            if not isinstance(table, dict) or key not in table:
                raise ValueError(
                    f"{_name(path)}: benchmark record's table {i} without field {key!r}"
                )
    result: dict[str, Any] = record
    return result


def _load(value: Sequence[float]) -> str:
    return "/".join(f"{v:.2f}" for v in value)


def provenance_line(record: dict[str, Any], path: Path) -> str:
    """One line of what ran, where, when and under what load."""
    p = record["provenance"]
    versions = ", ".join(f"{k} {v}" for k, v in p["versions"].items() if k != "python")
    code = ""
    if p.get("commit"):
        code = f", code at `{p['commit']}`"
        if p.get("changed"):
            code += f" with {len(p['changed'])} changed source file(s)"
    load = p["load_average"]
    return (
        f"*`{record['command']}`, {p['date']}, {p['machine']} ({versions}){code}; load "
        f"average (1/5/15 min) {_load(load['start'])} at the start, {_load(load['end'])} at "
        f"the end; {p['wall_s']:.0f} s (record `{_name(path)}`).*"
    )


def _table(table: dict[str, Any]) -> str:
    t = Table(table["key"], table["columns"], table["rows"], table.get("title", ""),
              table.get("notes", []))  # fmt: skip
    parts = [f"{t.title}\n"] if t.title else []
    parts.append(t.markdown() + "\n")
    if t.notes:
        parts.append("".join(f"- {n}\n" for n in t.notes))
    return "\n".join(parts)


def render(path: Path, key: str | None = None) -> str:
    """The markdown of the record at ``path`` (``key``: of that table only), ending in a
    newline.

    Raises:
        ValueError: the record lacks a field, or has no table ``key``.
    """
    record = load_record(path)
    tables = record["tables"]
    if key is not None:
        tables = [t for t in tables if t["key"] == key]
        if not tables:
            raise ValueError(f"{_name(path)}: no table {key!r}")
    parts = [provenance_line(record, path) + "\n"]
    if key is None and record["setup"]:
        parts.append(record["setup"] + "\n")
    parts += [_table(t) for t in tables]
    return "\n".join(parts)


MARKERS = ("format", "script", "provenance")
"""A JSON file in ``BENCH`` with none of these top-level fields is another tool's (a study's
own record, e.g. ``benchmarks/soak.py``'s), not a benchmark record; one with some of them is
a record, checked in full."""


def _is_record(path: Path) -> bool:
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError:
        return True  # refused when rendered, naming the file
    return not isinstance(data, dict) or any(k in data for k in MARKERS)


def records(folder: Path | None = None) -> list[Path]:
    """The committed benchmark records (``MARKERS``), by name."""
    return sorted(p for p in (folder or BENCH).glob("*.json") if _is_record(p))


def blocks(folder: Path | None = None) -> dict[str, Block]:
    """A generated block of every record in ``folder`` (default ``BENCH``) and of each of its
    tables: ``bench/STEM`` and ``bench/STEM/KEY`` (no cells: ``cells`` returns ``[]``)."""
    from train.tables import Block

    out: dict[str, Block] = {}
    for path in records(folder):
        out[f"bench/{path.stem}"] = Block(lambda: [], partial(render, path))
        try:
            keys = [t["key"] for t in load_record(path)["tables"]]
        except ValueError:
            keys = []  # rendered (and refused, naming the file) when a page asks for it
        for key in keys:
            out[f"bench/{path.stem}/{key}"] = Block(lambda: [], partial(render, path, key))
    return out
