"""``vision-guidance results`` (``make results``): the docs' tables from cached cells.

A cell is one policy (with its options) on one mission and config over a fixed block of seeds.
Its summary (``PolicyResult.summary``: medians, CIs, ranges, rates) is stored in
``docs/data/cells/`` under a key that hashes what it depends on: the env id and config, the
policy and its options, the seeds and episodes, and the sources it runs (``source_hash``: the
package's env, filter and law code and the evaluation harness, without docstrings, comments
and blank lines, and a trained agent's run folder; not the docs, not the git commit, so a docs
or docstring edit invalidates nothing; a file only some laws run, ``OWN_SOURCES``, enters only
their cells' keys). A run computes only the cells whose file is missing or whose key is
stale.

Each cell runs in chunks of ``CHUNK`` episodes (one native batch each: env ``j`` of the chunk
starting at episode ``s`` is the single env's episode of seed ``seed + s + j``). A finished
chunk's per-episode metrics are kept in ``results/cache/cells/`` (not committed) until its cell
is whole, so an interrupted run resumes at the next missing chunk, and since the chunks are
fixed, it stores the same numbers however it was interrupted. ``backend="processes"`` runs
the chunks in a pool of local processes, ``backend="ray"`` as Ray tasks
(``train.sweep.ray_map``, the sweep's backend).

The tables themselves are defined in ``train/tables.py`` (``BLOCKS``: each block's cells and
its rendering). ``render`` writes each block between its markers wherever a page carries them
(README.md and ``docs/**/*.md``); ``tests/test_docs.py`` fails when a rendered block differs
from the committed text or when a committed cell's key is stale. Deterministic fields (costs,
misses, rates, CIs) decide; the timing and provenance carried in each cell (decision time,
wall time, machine) never enter the key or the tables.
"""

from __future__ import annotations

import ast
import hashlib
import io
import json
import re
import shutil
import time
import tokenize
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from train.chunks import ChunkStore

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "docs" / "data" / "cells"
"""Where the cells' summaries are committed (one JSON file per cell)."""

CACHE = ROOT / "results" / "cache" / "cells"
"""Where the finished chunks of unfinished cells wait (git-ignored)."""

SOURCES = (
    "vision_guidance_env",
    "policies",
    "train/evaluate.py",
    "train/rollout.py",
)
"""What a cell runs: every file under these paths (relative to the repository) enters its
``source_hash`` (the laws' weights in ``policies/data`` too), but ``OWN_SOURCES``."""

_MSA = ("msa", "msa20", "msa_net", "msa-margin", "msa20-margin", "msa_net-margin")
OWN_SOURCES = {
    "policies/multistep.py": _MSA,
    "policies/multistep_jit.py": _MSA,
    "policies/amortised.py": ("msa_net", "msa_net-margin"),
    "policies/data": ("msa_net", "msa_net-margin"),
}
"""Files that only some laws run: they enter the keys of those laws' cells (and of every
trained agent's) and no other's, so a change to the multi-step planner leaves the other laws'
cells current. Shared code belongs here only if no other law can reach it."""

OWN_FILTER_SOURCES = {
    "vision_guidance_env/filters/bank.py": "bank",
    "vision_guidance_env/filters/_bank_jit.py": "bank",
}
"""Files that only the cells of one ``filter`` run (the filter's own code; the registry in
``filters/__init__.py`` only names its class): they enter those cells' keys (and every trained
agent's) and no other's, so a change to the range bank leaves the other filters' cells
current."""

EPISODES = 1000
"""Episodes of a docs cell unless it says otherwise (seeds ``seed .. seed + episodes - 1``)."""

CHUNK = 250
"""Episodes per chunk: the unit of work, of resumption and of a Ray task."""

BACKENDS = ("serial", "processes", "ray")
"""Where the chunks run: one after the other in this process, in a pool of local processes
(``num_cpus`` of them, default every core), or as Ray tasks (``train.sweep.ray_map``)."""


def _freeze(value: Any) -> Any:
    """A config or option value as a hashable one (lists as tuples)."""
    if isinstance(value, (list, tuple)):
        return tuple(_freeze(v) for v in value)
    return value


def _thaw(value: Any) -> Any:
    """A frozen value as the env takes it (tuples as lists)."""
    if isinstance(value, tuple):
        return [_thaw(v) for v in value]
    return value


def _slug(text: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "-" for c in text)


@dataclass(frozen=True)
class Cell:
    """One policy with its ``options`` on one mission and config over ``episodes`` seeds from
    ``seed``. ``config`` and ``options`` are sorted ``(key, value)`` pairs (``Cell.of`` makes
    them from dicts); ``policy`` is a law's name, ``oracle`` or ``ppo:RUN_DIR`` with the folder
    relative to the repository."""

    env_id: str
    config: tuple[tuple[str, Any], ...]
    policy: str
    options: tuple[tuple[str, Any], ...] = ()
    episodes: int = EPISODES
    seed: int = 0

    @classmethod
    def of(
        cls,
        env_id: str,
        config: dict[str, Any] | None,
        policy: str,
        options: dict[str, Any] | None = None,
        episodes: int = EPISODES,
        seed: int = 0,
    ) -> Cell:
        """A cell from dicts (a ``ppo:`` folder made relative to the repository)."""
        if policy.startswith("ppo:"):
            path = Path(policy[4:])
            if path.is_absolute():
                path = path.resolve().relative_to(ROOT)
            policy = f"ppo:{path}"
        return cls(
            env_id,
            tuple(sorted((k, _freeze(v)) for k, v in (config or {}).items())),
            policy,
            tuple(sorted((k, _freeze(v)) for k, v in (options or {}).items())),
            episodes,
            seed,
        )

    @property
    def env_kwargs(self) -> dict[str, Any]:
        """The env config as ``gym.make`` takes it."""
        return {k: _thaw(v) for k, v in self.config}

    @property
    def name(self) -> str:
        """The cell's file stem: mission, config, policy, options, and the seeds when they
        are not the default block."""
        from train.files import result_stem

        spec = self.policy
        if spec.startswith("ppo:"):
            path = Path(spec[4:])
            spec = f"ppo-{path.parent.name}-{path.name}"
        spec += "".join(f"_{k}-{_thaw(v)}" for k, v in self.options)
        if (self.episodes, self.seed) != (EPISODES, 0):
            spec += f"__seeds{self.seed}-{self.seed + self.episodes - 1}"
        return f"{result_stem(self.env_id, self.env_kwargs)}__{_slug(spec)}"

    def key(self, sources: Callable[[str, str], str]) -> str:
        """The hash of everything the cell's numbers depend on (``sources``: the
        ``source_hash`` of a policy and a filter, e.g. a ``Sources``)."""
        h = hashlib.sha256()
        h.update(json.dumps([self.env_id, self.config, self.policy, self.options]).encode())
        code = sources(self.policy, dict(self.config).get("filter", "ekf"))
        h.update(f"{self.episodes}:{self.seed}:{CHUNK}:{code}".encode())
        if self.policy.startswith("ppo:"):
            h.update(folder_hash(ROOT / self.policy[4:]).encode())
        return h.hexdigest()[:16]

    def chunks(self) -> list[tuple[int, int]]:
        """``(first episode, episodes)`` of each chunk."""
        return [(s, min(CHUNK, self.episodes - s)) for s in range(0, self.episodes, CHUNK)]


def _code(path: Path) -> bytes:
    """What of a file its results depend on: a Python file's lines without its docstrings
    (every statement that is a bare string), comments, trailing spaces and blank lines, which
    change no number (the same on every Python version), a string's contents kept whole; any
    other file's bytes."""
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
    verbatim: set[int] = set()  # the lines a string value continues on: kept as they are
    for tok in tokenize.generate_tokens(io.StringIO(source).readline):
        if tok.type == tokenize.COMMENT and lines[tok.start[0] - 1]:
            row, col = tok.start
            lines[row - 1] = lines[row - 1][:col]
        elif tok.type == tokenize.STRING and tok.end[0] > tok.start[0]:
            if lines[tok.start[0] - 1]:  # not a docstring blanked above
                verbatim.update(range(tok.start[0] - 1, tok.end[0] - 1))  # all but its last
    kept = [
        line if i in verbatim else line.rstrip()
        for i, line in enumerate(lines)
        if i in verbatim or line.strip()
    ]
    return "\n".join(kept).encode()


def _files_hash(paths: Iterable[Path], base: Path = ROOT) -> str:
    """The hash of the files under ``paths`` (each a file or a folder): their names relative to
    ``base`` and their ``_code``."""
    h = hashlib.sha256()
    for root in paths:
        files = sorted(root.rglob("*")) if root.is_dir() else [root]
        for f in files:
            if f.is_file() and "__pycache__" not in f.parts and f.suffix != ".pyc":
                h.update(str(f.relative_to(base)).encode())
                h.update(_code(f))
    return h.hexdigest()


AGENT_FILES = ("config.json", "best_model.zip", "best_vecnormalize.pkl")
"""What a trained agent's decisions depend on in its run folder (``policies.trained``): its
config, its model and its normalisation statistics; not its logs, curve or final evaluation."""


def folder_hash(folder: Path) -> str:
    """The hash of a trained agent's run folder, wherever it is: its ``AGENT_FILES`` (names
    relative to the folder), or every file of a folder that has none of them (another
    layout, e.g. an rl-baselines3-zoo run)."""
    folder = Path(folder)
    files = [folder / name for name in AGENT_FILES if (folder / name).is_file()]
    return _files_hash(files or [folder], base=folder)


def _own(path: Path) -> tuple[str, ...] | None:
    """The laws that alone run ``path`` (``OWN_SOURCES``), ``None`` for a shared file."""
    rel = path.relative_to(ROOT).as_posix()
    for own, laws in OWN_SOURCES.items():
        if rel == own or rel.startswith(own + "/"):
            return laws
    return None


def _own_filter(path: Path) -> str | None:
    """The filter whose cells alone run ``path`` (``OWN_FILTER_SOURCES``), ``None`` for a
    shared file."""
    return OWN_FILTER_SOURCES.get(path.relative_to(ROOT).as_posix())


def source_hash(policy: str | None = None, filter_name: str = "ekf") -> str:
    """The hash of the sources a cell of ``policy`` with ``filter_name`` runs: every file of
    ``SOURCES`` but the ``OWN_SOURCES`` of other laws and the ``OWN_FILTER_SOURCES`` of other
    filters (``None`` or a trained agent: every file)."""
    every = policy is None or policy.startswith("ppo:")
    files = []
    for s in SOURCES:
        root = ROOT / s
        for f in sorted(root.rglob("*")) if root.is_dir() else [root]:
            if not f.is_file():  # (a folder would bring back the files left out of it)
                continue
            laws, own_filter = _own(f), _own_filter(f)
            if (laws is None or every or policy in laws) and (
                own_filter is None or every or own_filter == filter_name
            ):
                files.append(f)
    return _files_hash(files)[:16]


class Sources:
    """``source_hash`` of each policy and filter, computed once per set of sources (the
    policies and filters that run the same ``OWN_SOURCES`` and ``OWN_FILTER_SOURCES`` share
    it)."""

    def __init__(self) -> None:
        self._memo: dict[tuple[tuple[str, ...], tuple[str, ...]], str] = {}

    def __call__(self, policy: str, filter_name: str = "ekf") -> str:
        agent = policy.startswith("ppo:")
        group = (
            tuple(own for own, laws in OWN_SOURCES.items() if agent or policy in laws),
            tuple(own for own, f in OWN_FILTER_SOURCES.items() if agent or f == filter_name),
        )
        if group not in self._memo:
            self._memo[group] = source_hash(policy, filter_name)
        return self._memo[group]


def load(cell: Cell) -> dict[str, Any] | None:
    """The committed record of ``cell`` (``None`` if it has none)."""
    path = DATA / f"{cell.name}.json"
    if not path.exists():
        return None
    record: dict[str, Any] = json.loads(path.read_text())
    return record


def summary_of(cell: Cell) -> dict[str, Any]:
    """The committed summary of ``cell``.

    Raises:
        ValueError: the cell has no record (naming the command that makes it).
    """
    record = load(cell)
    if record is None:
        raise ValueError(f"no record of cell {cell.name}: run `make results`")
    summary: dict[str, Any] = record["summary"]
    return summary


def stale(cells: Sequence[Cell], sources: Sources | None = None) -> list[Cell]:
    """The cells whose record is missing or was computed under another key."""
    sources = Sources() if sources is None else sources
    out = []
    for cell in cells:
        record = load(cell)
        if record is None or record.get("key") != cell.key(sources):
            out.append(cell)
    return out


def orphans(cells: Sequence[Cell]) -> list[Path]:
    """The committed records that belong to no cell of ``cells``."""
    names = {f"{c.name}.json" for c in cells}
    return sorted(p for p in DATA.glob("*.json") if p.name not in names)


Chunk = list[dict[str, float]] | dict[str, Any]
"""A finished chunk: ``{"episodes": [...], "wall_s": its wall time [s]}`` and, for a cell of
a ``diagnostics`` config, ``"nees_steps": NeesSteps.record()``; or (as stored by earlier
versions) the per-episode metrics alone."""


def run_chunk(
    cell: Cell, start: int, n: int, progress: Callable[[float], Any] | None = None
) -> Chunk:
    """Episodes ``start .. start + n - 1`` of ``cell`` in one native batch
    (``train.evaluate.run_chunk``): per-episode metrics in seed order (``index`` counted from
    the cell's first episode) and the chunk's wall time; with the env's ``diagnostics``, the
    per-step NEES sums beside them (``train.evaluate.NeesSteps``)."""
    from train.evaluate import NeesSteps
    from train.evaluate import run_chunk as run

    kwargs = cell.env_kwargs
    spec = cell.policy
    if spec.startswith("ppo:"):
        spec = "ppo:" + str(ROOT / spec[4:])
    steps = NeesSteps() if kwargs.get("diagnostics") else None
    options = {k: _thaw(v) for k, v in cell.options}
    t0 = time.perf_counter()
    episodes = run(cell.env_id, kwargs, spec, cell.seed + start, n, progress, options, steps)
    for ep in episodes:
        ep["index"] = ep.get("index", 0.0) + float(start)
    chunk: dict[str, Any] = {"episodes": episodes, "wall_s": time.perf_counter() - t0}
    if steps is not None:
        chunk["nees_steps"] = steps.record()
    return chunk


def _episodes(chunk: Chunk) -> list[dict[str, float]]:
    return chunk["episodes"] if isinstance(chunk, dict) else chunk


def _store(cell: Cell, key: str) -> ChunkStore:
    """The finished chunks of ``cell`` under ``key`` (named by their first episode)."""
    return ChunkStore(CACHE / cell.name, key)


def compute(
    cells: Sequence[Cell],
    log: Callable[[str], None] = print,
    progress: Callable[[float, str], Any] | None = None,
    backend: str = "serial",
    num_cpus: int | None = None,
    address: str | None = None,
) -> int:
    """Compute and store every missing or stale cell of ``cells`` (chunks already in the
    cache are reused) and remove the records of no cell; the number of cells computed.

    Raises:
        ValueError: an unknown backend.
        ImportError: the ray backend without Ray installed.
    """
    from train.evaluate import PolicyResult
    from train.files import atomic_write_text, machine

    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {list(BACKENDS)}, got {backend!r}")
    sources = Sources()
    todo = stale(cells, sources)
    stores = {cell: _store(cell, cell.key(sources)) for cell in todo}
    for store in stores.values():  # chunks of an earlier key can never be used again
        store.discard_others()
    if CACHE.is_dir():  # and the chunks of a cell that is current or no docs cell
        for folder in CACHE.iterdir():
            if folder.is_dir() and folder.name not in {c.name for c in todo}:
                shutil.rmtree(folder, ignore_errors=True)
    missing = [
        (cell, start, n)
        for cell in todo
        for start, n in cell.chunks()
        if not stores[cell].has(f"{start:07d}")
    ]
    cached = sum(len(c.chunks()) for c in todo) - len(missing)
    log(
        f"{len(cells) - len(todo)} of {len(cells)} cells current; computing {len(todo)} "
        f"({len(missing)} chunks of {CHUNK} episodes to run, {cached} cached)"
    )
    for path in orphans(cells):
        path.unlink()
        log(f"removed {path.name} from {DATA}: no docs cell uses it")
    if not todo:
        return 0
    DATA.mkdir(parents=True, exist_ok=True)

    def store_chunk(cell: Cell, start: int, chunk: Chunk) -> None:
        from train.consistency import merge

        store = stores[cell]
        store.save(f"{start:07d}", chunk)
        names = [f"{s:07d}" for s, _ in cell.chunks()]
        if not all(store.has(name) for name in names):
            return
        chunks = [store.load(name) for name in names]
        result = PolicyResult(cell.policy)
        for part in chunks:
            result.episodes += _episodes(part)
        summary = dict(result.summary())
        summary["policy"] = cell.policy
        if all(isinstance(part, dict) and "nees_steps" in part for part in chunks):
            summary["nees_steps"] = merge([part["nees_steps"] for part in chunks])
        walls = [float(p["wall_s"]) for p in chunks if isinstance(p, dict) and "wall_s" in p]
        if cell.options:
            summary["options"] = {k: _thaw(v) for k, v in cell.options}
        record = {
            "key": store.key,
            "cell": {
                "env_id": cell.env_id, "config": cell.env_kwargs, "policy": cell.policy,
                "options": {k: _thaw(v) for k, v in cell.options}, "episodes": cell.episodes,
                "seeds": [cell.seed, cell.seed + cell.episodes - 1],
            },
            "summary": summary,
            "provenance": {  # carried, never compared: the chunks' wall time, where known
                "wall_s": sum(walls) if len(walls) == len(chunks) else None,
                "machine": machine(),
            },
        }  # fmt: skip
        atomic_write_text(DATA / f"{cell.name}.json", json.dumps(record, indent=1) + "\n")
        store.clear()

    from train.progress import progress as default_progress

    total = float(sum(n for _, _, n in missing))
    for cell in todo:  # cells whose chunks are all cached: stored now
        if all(stores[cell].has(f"{s:07d}") for s, _ in cell.chunks()):
            store_chunk(cell, 0, stores[cell].load(f"{0:07d}"))
    with (progress or default_progress)(total, "results") as update:
        if backend == "ray":
            from train.sweep import ray_map

            def on_result(i: int, episodes: Any) -> None:
                cell, start, n = missing[i]
                store_chunk(cell, start, episodes)
                update(float(n))

            ray_map(run_chunk, missing, None, num_cpus, address, on_result)
        elif backend == "processes":  # this machine's cores, no cluster
            import multiprocessing
            from concurrent.futures import ProcessPoolExecutor, as_completed

            from train.heap import keep_heap

            workers = num_cpus or multiprocessing.cpu_count()
            context = multiprocessing.get_context("spawn")  # a fresh interpreter, as Ray's
            with ProcessPoolExecutor(workers, mp_context=context, initializer=keep_heap) as pool:
                futures = {pool.submit(run_chunk, *task): task for task in missing}
                for future in as_completed(futures):
                    cell, start, n = futures[future]
                    store_chunk(cell, start, future.result())
                    update(float(n))
        else:
            for cell, start, n in missing:
                store_chunk(cell, start, run_chunk(cell, start, n, update))
    return len(todo)


# --------------------------------------------------------------------------------------------
# rendering
# --------------------------------------------------------------------------------------------
MARK = "<!-- generated: {name} (vision-guidance results --render) -->"
END = "<!-- end: {name} -->"
_MARK_RE = re.compile(r"<!-- generated: (\S+) \(vision-guidance results --render\) -->")


def pages() -> list[Path]:
    """The files that may carry generated blocks: README.md and the docs' pages."""
    return [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]


def docs_cells() -> list[Cell]:
    """Every cell of every block of ``train.tables.BLOCKS``, once each, in block order."""
    from train.tables import BLOCKS

    seen: dict[Cell, None] = {}
    for block in BLOCKS.values():
        for cell in block.cells():
            seen.setdefault(cell, None)
    return list(seen)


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
    """Write every generated block into the pages that carry its markers (``check``: write
    nothing); the files (relative to the repository) that differ(ed) from their rendering.

    Raises:
        ValueError: a page names a block ``train.tables.BLOCKS`` does not define, or a block
            needs a cell that has no record.
    """
    from train.files import atomic_write_text
    from train.tables import BLOCKS

    wanted: dict[Path, list[str]] = {}
    for path in pages():
        names = list(dict.fromkeys(_MARK_RE.findall(path.read_text())))
        unknown = [n for n in names if n not in BLOCKS]
        if unknown:
            raise ValueError(
                f"{path.relative_to(ROOT)}: unknown generated block(s) {unknown}; "
                f"defined: {sorted(BLOCKS)}"
            )
        if names:
            wanted[path] = names
    rendered = {name: BLOCKS[name].render() for names in wanted.values() for name in names}
    new_texts = {path: render_text(path.read_text(), names, rendered)
                 for path, names in wanted.items()}  # fmt: skip
    changed = []
    for path, new in new_texts.items():  # every block rendered before any page is written
        if new != path.read_text():
            changed.append(str(path.relative_to(ROOT)))
            if not check:
                atomic_write_text(path, new)
    return changed
