"""Monte Carlo sweeps: a grid of env configs x policies x seeds, run as tasks (serial or Ray).

A sweep is ``evaluate`` over every cell of a grid of config values (the cartesian product of
``axes``, each cell on top of the fixed ``base`` config). Its work is split into **tasks**: a
chunk of at most ``chunk`` consecutive episodes of one policy in one cell, run in the native
batched env (``train.evaluate.run_batch``). Episode ``i`` of every cell and policy is the single
env's episode of seed ``seed + i`` (scenario draw and measurement noise), as in ``evaluate``:
each env of a batch draws exactly what a single env reset with its seed draws, so neither the
chunking nor the backend changes a number (tested: a sweep equals ``evaluate`` of each cell,
and the Ray backend equals the serial one, episode by episode, the decision time apart).

Backends: ``"serial"`` runs the tasks one after the other in this process; ``"ray"`` runs each
as a Ray task (``ray.remote``, one CPU each) on a local Ray started with ``num_cpus`` CPUs, or
on the cluster at ``address``, whose nodes need the package installed (the ``ray`` extra:
``pip install "vision-guidance[ray]"``). The merged results are written as ``evaluate`` writes
them, one CSV and JSON per cell (``vision-guidance report`` reads them), and one table of the
whole grid (``sweep.md``, ``sweep.csv``).
"""

from __future__ import annotations

import csv
import itertools
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from train.chunks import ChunkStore, key_of
from train.evaluate import PolicyResult, _fmt, run_chunk, seed_problem
from train.files import atomic_open, atomic_write_text

BACKENDS = ("serial", "ray")
"""Where the tasks run."""

DEFAULT_CHUNK = 1000
"""Episodes per task (one batch of the native env; ``evaluate``'s largest batch). On 2 cores
the example grid of the README ran in 10.4 s with tasks of 1000 episodes and in 17.3 s with
tasks of 250 (serial: 20.7 s): each task builds its env and policy and is dispatched by Ray,
so smaller tasks only pay where there are more cores than tasks."""

RAY_EXTRA = 'the ray backend needs the ray extra: pip install "vision-guidance[ray]"'


def have_module(name: str) -> bool:
    """Whether ``name`` is an installed module, not a bare folder on the path (Ray's session
    folder ``/tmp/ray`` is found as a namespace package ``ray`` from ``/tmp``)."""
    from importlib.util import find_spec

    try:
        spec = find_spec(name)
    except (ImportError, ValueError):  # a parent that is not a package
        return False
    return spec is not None and spec.origin is not None


@dataclass(frozen=True)
class Task:
    """One chunk of episodes: ``episodes`` episodes of ``policy`` in grid cell ``cell``, the
    single env's episodes of seeds ``seed .. seed + episodes - 1``."""

    cell: int
    policy: str
    seed: int
    episodes: int


@dataclass(frozen=True)
class Grid:
    """A sweep: ``env_id``, the ``policies``, ``episodes`` per policy and cell from seed
    ``seed``, the fixed config ``base`` and the ``axes`` (config key -> its values), split in
    tasks of at most ``chunk`` episodes.

    Raises:
        ValueError: an axis is not a non-empty list of values, an axis key is also in
            ``base``, or ``episodes``/``chunk``/``seed`` is out of range.
    """

    env_id: str
    policies: tuple[str, ...]
    episodes: int
    seed: int = 0
    base: dict[str, Any] = field(default_factory=dict)
    axes: dict[str, list[Any]] = field(default_factory=dict)
    chunk: int = DEFAULT_CHUNK

    def __post_init__(self) -> None:
        if self.episodes < 1 or self.chunk < 1 or self.seed < 0:
            raise ValueError(
                f"episodes and chunk must be at least 1 and seed at least 0, got episodes = "
                f"{self.episodes}, chunk = {self.chunk}, seed = {self.seed}"
            )
        problem = seed_problem(self.seed, self.episodes)
        if problem:
            raise ValueError(problem)
        if not self.policies:
            raise ValueError("a sweep needs at least one policy")
        twice = sorted({p for p in self.policies if self.policies.count(p) > 1})
        if twice:
            raise ValueError(f"policy listed twice: {twice}")
        for key, values in self.axes.items():
            if not isinstance(values, list) or not values:
                raise ValueError(
                    f"grid axis {key!r} must be a non-empty list of values, e.g. "
                    f"{key}=[0.5,1,2], got {values!r}"
                )
            if len({repr(v) for v in values}) < len(values):
                raise ValueError(f"grid axis {key!r} lists a value twice: {values!r}")
            if key in self.base:
                raise ValueError(f"{key!r} is both a grid axis and a fixed config key")

    def cells(self) -> list[dict[str, Any]]:
        """The grid's configs in order (the last axis fastest), each ``base`` plus one value
        of every axis; one cell (``base``) without axes."""
        keys = list(self.axes)
        return [
            {**self.base, **dict(zip(keys, values, strict=True))}
            for values in itertools.product(*(self.axes[k] for k in keys))
        ]

    def tasks(self) -> list[Task]:
        """Every chunk of every policy in every cell, in that order."""
        return [
            Task(cell, policy, self.seed + start, min(self.chunk, self.episodes - start))
            for cell in range(len(self.cells()))
            for policy in self.policies
            for start in range(0, self.episodes, self.chunk)
        ]


def run_task(
    env_id: str,
    env_kwargs: dict[str, Any],
    task: Task,
    progress: Callable[[float], Any] | None = None,
) -> list[dict[str, float]]:
    """The episodes of one task (``train.evaluate.run_chunk``): per-episode metrics in seed
    order; ``progress`` is fed the episodes done as fractions while the batch runs."""
    return run_chunk(env_id, env_kwargs, task.policy, task.seed, task.episodes, progress)


def grid_key(grid: Grid) -> str:
    """The key of a grid's chunks in a ``ChunkStore``: the grid (env, policies, seeds, its
    cells' configs in order, chunk size) and the sources its episodes run, a trained agent's
    files too (``train.results``), so no chunk of other code or settings is reused."""
    from train.results import folder_hash, source_hash

    agents = [folder_hash(Path(p[4:])) for p in grid.policies if p.startswith("ppo:")]
    return key_of(
        grid.env_id, grid.policies, grid.episodes, grid.seed, grid.cells(), grid.chunk,
        source_hash(), agents,
    )  # fmt: skip


def _run_serial(
    grid: Grid,
    tasks: Sequence[Task],
    progress: Callable[[float], Any] | None = None,
    finished: Callable[[Task, list[dict[str, float]]], None] | None = None,
) -> list[list[dict[str, float]]]:
    cells = grid.cells()
    out = []
    for task in tasks:
        out.append(run_task(grid.env_id, cells[task.cell], task, progress))
        if finished is not None:
            finished(task, out[-1])
    return out


def ray_map(
    fn: Callable[..., Any],
    args: Sequence[tuple[Any, ...]],
    done: Callable[[int], None] | None = None,
    num_cpus: int | None = None,
    address: str | None = None,
    on_result: Callable[[int, Any], None] | None = None,
) -> list[Any]:
    """``[fn(*a) for a in args]``, each call a Ray task of one CPU, on a local Ray of
    ``num_cpus`` CPUs or the cluster at ``address`` (a Ray the caller started is used as it
    is and left running). ``on_result(i, value)`` and then ``done(i)`` are called as each
    call ``i`` finishes, in the order they finish; the results are returned in ``args`` order.

    Raises:
        ImportError: Ray is not installed (naming the extra).
    """
    if not have_module("ray"):
        raise ImportError(RAY_EXTRA)
    import ray

    started = not ray.is_initialized()
    if started:
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=num_cpus, include_dashboard=False, log_to_driver=False)
    try:
        remote = ray.remote(num_cpus=1)(fn)
        refs = [remote.remote(*a) for a in args]
        index = {ref: i for i, ref in enumerate(refs)}
        out: list[Any] = [None] * len(refs)
        pending = list(refs)
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            for ref in ready:
                i = index[ref]
                out[i] = ray.get(ref)
                if on_result is not None:
                    on_result(i, out[i])
                if done is not None:
                    done(i)
        return out
    finally:
        if started:
            ray.shutdown()


def task_name(grid: Grid, task: Task) -> str:
    """A task's name in a ``ChunkStore``: its cell, policy and first seed."""
    return f"{task.cell:04d}-{grid.policies.index(task.policy):03d}-{task.seed}"


def run_sweep(
    grid: Grid,
    backend: str = "serial",
    num_cpus: int | None = None,
    address: str | None = None,
    progress: Callable[[float], Any] | None = None,
    store: ChunkStore | None = None,
) -> list[list[PolicyResult]]:
    """Run every task of ``grid`` on ``backend`` and merge them: for each cell, one
    ``PolicyResult`` per policy (in ``grid.policies`` order) with its episodes in seed order.

    With a ``store`` (``train.chunks``), each finished task is saved there as it ends and the
    tasks already stored are read instead of run (``progress`` counts only the tasks run), so
    a run that was interrupted continues with the same numbers. With Ray already initialised
    by the caller, that session is used (``num_cpus`` and ``address`` then do not apply) and
    left running.

    Raises:
        ValueError: an unknown backend.
        ImportError: the ray backend without Ray installed (naming the extra).
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {list(BACKENDS)}, got {backend!r}")
    tasks = grid.tasks()
    stored = {t: store.load(task_name(grid, t)) for t in tasks} if store is not None else {}
    todo = [t for t in tasks if stored.get(t) is None]

    def finished(task: Task, episodes: list[dict[str, float]]) -> None:
        if store is not None:
            store.save(task_name(grid, task), episodes)

    def finished_on_ray(i: int, episodes: list[dict[str, float]]) -> None:
        finished(todo[i], episodes)
        if progress is not None:  # a Ray task's progress: whole when it ends
            progress(todo[i].episodes)

    if backend == "ray":
        cells = grid.cells()
        args = [(grid.env_id, cells[t.cell], t) for t in todo]
        ran = ray_map(run_task, args, None, num_cpus, address, finished_on_ray)
    else:
        ran = _run_serial(grid, todo, progress, finished)
    by_task = dict(zip(todo, ran, strict=True))
    chunks = [by_task[t] if t in by_task else stored[t] for t in tasks]
    merged = [[PolicyResult(p) for p in grid.policies] for _ in grid.cells()]
    for task, episodes in sorted(
        zip(tasks, chunks, strict=True), key=lambda tc: (tc[0].cell, tc[0].seed)
    ):
        for ep in episodes:  # the episode's index from the first, as evaluate numbers them
            ep["index"] = ep.get("index", 0.0) + float(task.seed - grid.seed)
        merged[task.cell][grid.policies.index(task.policy)].episodes += episodes
    return merged


SWEEP_COLUMNS = ("miss_distance", "cost")
"""The metrics of the sweep table (median [95 % CI]), beside the violation rate if any."""


def sweep_rows(grid: Grid, results: Sequence[Sequence[PolicyResult]]) -> list[dict[str, Any]]:
    """One row per cell and policy: the axis values, the policy, and the median with its
    95 % CI of each ``SWEEP_COLUMNS`` metric (and the violation rate where the mission has
    one)."""
    rows = []
    for cell, cell_results in zip(grid.cells(), results, strict=True):
        for result in cell_results:
            summary = result.summary()
            row: dict[str, Any] = {k: cell[k] for k in grid.axes}
            row["policy"] = result.name
            row["episodes"] = summary["episodes"]
            for key in SWEEP_COLUMNS:
                row[f"{key}_median"] = summary[key]["median"]
                row[f"{key}_ci95_lo"], row[f"{key}_ci95_hi"] = summary[key]["ci95"]
            if "violation_rate" in summary:
                row["violation_rate"] = summary["violation_rate"]
            rows.append(row)
    return rows


def sweep_markdown(grid: Grid, rows: Sequence[dict[str, Any]]) -> str:
    """The sweep table: a row per cell and policy, median [95 % CI] of miss and J."""
    from train.evaluate import short_name
    from train.metrics import METRICS

    has_violation = any("violation_rate" in r for r in rows)
    header = [*grid.axes, "policy", *(METRICS[k] for k in SWEEP_COLUMNS)]
    header += ["violation rate"] if has_violation else []
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for r in rows:
        cells = [str(r[k]) for k in grid.axes] + [short_name(r["policy"])]
        for key in SWEEP_COLUMNS:
            lo, hi = r[f"{key}_ci95_lo"], r[f"{key}_ci95_hi"]
            cells.append(f"{_fmt(r[f'{key}_median'])} [{_fmt(lo)}, {_fmt(hi)}]")
        if has_violation:
            cells.append(f"{r.get('violation_rate', float('nan')):.3f}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def write_sweep_table(out_dir: Path, grid: Grid, rows: Sequence[dict[str, Any]]) -> list[Path]:
    """``sweep.csv`` (one row per cell and policy) and ``sweep.md`` (its table) in
    ``out_dir``, each whole or not at all."""
    out_dir.mkdir(parents=True, exist_ok=True)
    csv_path, md_path = out_dir / "sweep.csv", out_dir / "sweep.md"
    fields = list(dict.fromkeys(k for r in rows for k in r))
    with atomic_open(csv_path, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)
    atomic_write_text(md_path, sweep_markdown(grid, rows) + "\n")
    return [csv_path, md_path]
