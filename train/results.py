"""``vision-guidance results`` (``make results``): the docs' tables from cached cells.

A cell is one policy on one mission and config over a fixed block of seeds. Its summary
(``PolicyResult.summary``: medians, CIs, ranges, rates) is stored in ``docs/data/cells/`` under a
key that hashes what it depends on: the env id and config, the policy spec, the seeds and
episodes, and the sources it runs (``source_hash``: the package's env, filter and law code and
the evaluation harness, as syntax trees without docstrings, and a trained agent's run folder;
not the docs, not the git commit, so a docs or docstring edit invalidates nothing). A run
computes only the cells whose file is missing or whose key is stale; the cells are
independent, so an interrupted run resumes at the next missing cell, with the same numbers
(each cell is one fixed batch of its episodes).

``render`` writes the tables the docs show from the committed cells, between markers in
README.md and the docs pages; ``tests/test_docs.py`` fails when a rendered block differs from
the committed text or when a committed cell's key is stale. Deterministic fields (costs,
misses, rates, CIs) decide; the timing and provenance carried in each cell (decision time,
wall time, machine, command) never enter the key or the tables' comparison.
"""

from __future__ import annotations

import ast
import hashlib
import io
import json
import platform
import re
import time
import tokenize
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "docs" / "data" / "cells"
"""Where the cells' summaries are committed (one JSON file per cell)."""

SOURCES = (
    "vision_guidance_env",
    "policies",
    "train/evaluate.py",
    "train/rollout.py",
)
"""What a cell runs: every file under these paths (relative to the repository) enters its
``source_hash`` (the laws' weights in ``policies/data`` too)."""

EPISODES = 200
"""Episodes of every docs cell (seeds ``SEED .. SEED + EPISODES - 1``)."""

SEED = 0


@dataclass(frozen=True)
class Cell:
    """One policy on one mission and config over ``episodes`` seeds from ``seed``."""

    env_id: str
    config: tuple[tuple[str, Any], ...]
    policy: str
    episodes: int = EPISODES
    seed: int = SEED

    @property
    def name(self) -> str:
        """The cell's file stem: mission, config and policy."""
        from train.files import result_stem

        spec = self.policy
        if spec.startswith("ppo:"):
            path = Path(spec[4:])
            spec = f"ppo-{path.parent.name}-{path.name}"
        slug = "".join(c if c.isalnum() or c in "-_." else "-" for c in spec)
        return f"{result_stem(self.env_id, dict(self.config))}__{slug}"

    def key(self, sources: str) -> str:
        """The hash of everything the cell's numbers depend on (``sources``: ``source_hash``)."""
        h = hashlib.sha256()
        h.update(json.dumps([self.env_id, list(self.config), self.policy]).encode())
        h.update(f"{self.episodes}:{self.seed}:{sources}".encode())
        if self.policy.startswith("ppo:"):
            h.update(_files_hash([ROOT / self.policy[4:]]).encode())
        return h.hexdigest()[:16]


def _code(path: Path) -> bytes:
    """What of a file its results depend on: a Python file's lines without its docstrings
    (every statement that is a bare string), comments, trailing spaces and blank lines, which
    change no number (the same on every Python version); any other file's bytes."""
    if path.suffix != ".py":
        return path.read_bytes()
    source = path.read_text()
    lines = source.splitlines()
    for node in ast.walk(ast.parse(source)):
        if (
            isinstance(node, ast.Expr)
            and isinstance(node.value, ast.Constant)
            and isinstance(node.value.value, str)
            and node.end_lineno is not None
        ):
            first = lines[node.lineno - 1].encode()
            last = lines[node.end_lineno - 1].encode()
            alone = not first[: node.col_offset].strip() and not last[
                node.end_col_offset or 0 :
            ].strip(b" ;")
            if alone:  # a statement of its own lines (not after code on its first line)
                for i in range(node.lineno - 1, node.end_lineno):
                    lines[i] = ""
    comments = [
        tok.start
        for tok in tokenize.generate_tokens(io.StringIO(source).readline)
        if tok.type == tokenize.COMMENT
    ]
    for row, col in comments:
        if lines[row - 1]:  # not already blanked with a docstring
            lines[row - 1] = lines[row - 1][:col]
    kept = [line.rstrip() for line in lines if line.strip()]
    return "\n".join(kept).encode()


def _files_hash(paths: Iterable[Path]) -> str:
    h = hashlib.sha256()
    for root in paths:
        files = sorted(root.rglob("*")) if root.is_dir() else [root]
        for f in files:
            if f.is_file() and "__pycache__" not in f.parts and f.suffix != ".pyc":
                h.update(str(f.relative_to(ROOT)).encode())
                h.update(_code(f))
    return h.hexdigest()


def source_hash() -> str:
    """The hash of the sources every cell runs (``SOURCES``)."""
    return _files_hash(ROOT / s for s in SOURCES)[:16]


def docs_cells() -> list[Cell]:
    """Every cell the docs render: the demo's on each mission and scenario."""
    from train.demo import DEMO_ENVS, SCENARIOS, demo_policies, env_kwargs_of

    cells = []
    for env_id in DEMO_ENVS:
        for scenario in SCENARIOS:
            config = tuple(sorted(env_kwargs_of(scenario).items()))
            for spec in demo_policies(env_id, full=False):
                if spec.startswith("ppo:"):  # a repository-relative folder: the same key anywhere
                    spec = "ppo:" + str(Path(spec[4:]).resolve().relative_to(ROOT))
                cells.append(Cell(env_id, config, spec))
    return cells


def load(cell: Cell) -> dict[str, Any] | None:
    """The committed record of ``cell`` (``None`` if it has none)."""
    path = DATA / f"{cell.name}.json"
    if not path.exists():
        return None
    record: dict[str, Any] = json.loads(path.read_text())
    return record


def stale(cells: Sequence[Cell], sources: str | None = None) -> list[Cell]:
    """The cells whose record is missing or was computed under another key."""
    sources = source_hash() if sources is None else sources
    out = []
    for cell in cells:
        record = load(cell)
        if record is None or record.get("key") != cell.key(sources):
            out.append(cell)
    return out


def compute(
    cells: Sequence[Cell],
    log: Callable[[str], None] = print,
    progress: Callable[[float, str], Any] | None = None,
) -> int:
    """Compute and store every missing or stale cell of ``cells``; the number computed."""
    from train.evaluate import evaluate
    from train.files import atomic_write_text

    sources = source_hash()
    todo = stale(cells, sources)
    log(f"{len(cells) - len(todo)} of {len(cells)} cells current; computing {len(todo)}")
    if not todo:
        return 0
    DATA.mkdir(parents=True, exist_ok=True)
    total = float(sum(c.episodes for c in todo))
    from train.progress import progress as default_progress

    bar = (progress or default_progress)(total, "results")
    with bar as update:
        for cell in todo:
            t0 = time.perf_counter()
            spec = cell.policy
            if spec.startswith("ppo:"):
                spec = "ppo:" + str(ROOT / spec[4:])
            (result,) = evaluate(
                cell.env_id, [spec], cell.episodes, cell.seed, dict(cell.config), update
            )
            summary = result.summary()
            summary["policy"] = cell.policy
            record = {
                "key": cell.key(sources),
                "cell": {
                    "env_id": cell.env_id, "config": dict(cell.config), "policy": cell.policy,
                    "episodes": cell.episodes, "seeds": [cell.seed, cell.seed + cell.episodes - 1],
                },
                "summary": summary,
                "provenance": {  # carried, never compared
                    "wall_s": time.perf_counter() - t0,
                    "machine": f"{platform.machine()}, Python {platform.python_version()}",
                },
            }  # fmt: skip
            atomic_write_text(DATA / f"{cell.name}.json", json.dumps(record, indent=1) + "\n")
    return len(todo)


# --------------------------------------------------------------------------------------------
# rendering
# --------------------------------------------------------------------------------------------
MARK = "<!-- generated: {name} (vision-guidance results --render) -->"
END = "<!-- end: {name} -->"


def headline_tables(cells: Sequence[Cell]) -> str:
    """The headline tables (markdown) of the docs cells: per mission, each policy's median J
    [95 % CI] per scenario (the obstacle mission: J_t + J_c and the share of runs nearer an
    obstacle than d_min)."""
    from train.demo import Cell as DemoCell
    from train.demo import headline, markdown_rows

    groups: dict[tuple[str, tuple[tuple[str, Any], ...]], list[Any]] = {}
    for cell in cells:
        record = load(cell)
        if record is None:
            raise ValueError(f"no record of cell {cell.name}: run `make results`")
        groups.setdefault((cell.env_id, cell.config), []).append(_Stored(record["summary"]))
    demo_cells = []
    for (env_id, config), results in groups.items():
        scenario = dict(config).get("scenario", "paper")
        demo_cells.append(DemoCell(env_id, scenario, results))
    parts = []
    for title, header, rows in headline(demo_cells):
        first = cells[0]
        seeds = f"seeds {first.seed}-{first.seed + first.episodes - 1}"
        parts.append(f"**{title.split(' (')[0]}** ({seeds}): median [95 % CI]\n")
        parts.append(markdown_rows(header, rows) + "\n")
    return "\n".join(parts).rstrip() + "\n"


class _Stored:
    """A stored summary in the place of a ``PolicyResult`` (``name``, ``summary()``)."""

    def __init__(self, summary: dict[str, Any]) -> None:
        self.name = summary["policy"]
        self._summary = summary

    def summary(self) -> dict[str, Any]:
        return self._summary


RENDERED = {"README.md": ("headline",), "docs/index.md": ("headline",)}
"""The generated blocks of each file (relative to the repository)."""


def blocks() -> dict[str, str]:
    """Each generated block's text by name."""
    return {"headline": headline_tables(docs_cells())}


def render_text(text: str, names: Sequence[str], rendered: dict[str, str]) -> str:
    """``text`` with each named block replaced by its rendering (markers kept)."""
    for name in names:
        start, end = MARK.format(name=name), END.format(name=name)
        pattern = re.compile(re.escape(start) + r".*?" + re.escape(end), re.S)
        if not pattern.search(text):
            raise ValueError(f"no {start!r} ... {end!r} block")
        block = f"{start}\n{rendered[name]}{end}"
        text = pattern.sub(block.replace("\\", "\\\\"), text)  # the block as literal text
    return text


def render(check: bool = False) -> list[str]:
    """Write the generated blocks into ``RENDERED``'s files (``check``: write nothing); the
    files that differ(ed) from their rendering."""
    rendered = blocks()
    changed = []
    for rel, names in RENDERED.items():
        path = ROOT / rel
        text = path.read_text()
        new = render_text(text, names, rendered)
        if new != text:
            changed.append(rel)
            if not check:
                path.write_text(new)
    return changed
