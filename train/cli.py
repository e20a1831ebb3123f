"""Command line: ``vision-guidance {evaluate, figures, demo, train, imitate, ...}`` (also
``python -m train``)."""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager
from pathlib import Path
from typing import Any

import gymnasium as gym

import vision_guidance_env
from policies import POLICY_NAMES
from train.demo import (
    DEMO_ENVS,  # noqa: E402 - the missions of the demo and the figures
    DEMO_EPISODES,
)
from train.evaluate import BATCH
from train.files import machine, result_stem, results_meta
from train.horizon import DEFAULT_HORIZONS
from train.report import report_lines
from train.sweep import DEFAULT_CHUNK


def _env_kwargs(pairs: list[str]) -> dict[str, Any]:
    """``--env-kwargs key=value`` pairs (values parsed safely); exits naming a bad entry."""
    from train.parsing import parse_assignments

    try:
        return parse_assignments(pairs, "--env-kwargs entry")
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None


_HELD = ExitStack()
"""The output locks of the running command (``_writable_dir``), released when ``main`` ends."""
_COMMAND: list[str] = []
"""The running command's line (``main``), recorded in its output locks."""


def _command_line() -> str:
    return " ".join(["vision-guidance", *(_COMMAND or sys.argv[1:])])


def _writable_dir(path: Path, option: str, lock: bool = True) -> str | None:
    """Make the output folder ``path`` and check that a file can be written in it, before any
    work, then (``lock``) hold its lock until the command ends (``train.files.output_lock``:
    a folder another running command writes is refused, naming it); the error message if not
    (``None`` when it is fine)."""
    import tempfile

    from train.files import OutputLocked, output_lock

    try:
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=path, prefix=".write-check-"):
            pass
    except OSError as exc:
        return f"{option} {str(path)!r} is not a writable folder ({exc.strerror or exc})"
    if lock:
        try:
            _HELD.enter_context(output_lock(path, _command_line()))
        except OutputLocked as exc:
            return str(exc)
    return None


@contextmanager
def _progress(total: float, desc: str) -> Iterator[Any]:
    """Progress of ``total`` units on stderr for the ``with`` block (``train.progress``: a bar
    on a terminal, log lines with an ETA otherwise); yields its ``update``."""
    from train.progress import progress

    with progress(total, desc) as update:
        yield update


def _refuse_existing(paths: list[Path], overwrite: bool) -> str | None:
    """The error of a command about to replace files it wrote before (``None`` when none of
    ``paths`` exists or ``--overwrite`` was given): results are never replaced silently."""
    existing = [str(p) for p in paths if p.exists()]
    if overwrite or not existing:
        return None
    more = f" and {len(existing) - 3} more" if len(existing) > 3 else ""
    return (
        f"{', '.join(existing[:3])}{more} exist(s); pass --overwrite to replace them, or choose "
        "another --out"
    )


def _check_policies(env_id: str, env_kwargs: dict[str, Any], specs: list[str]) -> str | None:
    """Build the env of ``env_kwargs`` and load every policy spec in it, before any episode
    (a bad config or a corrupt agent folder fails here): the error message, or ``None``."""
    from train.evaluate import check_policy_spec, load_policy

    try:
        env = gym.make(env_id, **env_kwargs)
        for spec in specs:
            check_policy_spec(spec, env_id)
            load_policy(spec, env)
        env.close()
    except (ValueError, TypeError, ImportError, gym.error.Error) as exc:
        return f"{env_id}: {exc}"
    return None


RESUME_HELP = (
    "continue an interrupted run from its finished chunks in --out/.chunks: give the same "
    "arguments (chunks of other settings are refused); the numbers are those of an "
    "uninterrupted run"
)


def _resume_store(grid: Any, folder: Path, resume: bool, overwrite: bool) -> tuple[Any, str | None]:
    """The ``ChunkStore`` of ``grid``'s chunks in ``folder`` (``train.chunks``) and the error
    of a run that would lose or ignore an interrupted one's chunks (``None`` when fine): this
    run's chunks are continued with ``resume`` and dropped with ``overwrite`` (refused
    otherwise); with ``resume``, chunks of other settings or code alone are refused (nothing
    of this run to continue, and they are not deleted unasked)."""
    from train.chunks import ChunkStore
    from train.sweep import grid_key

    store = ChunkStore(folder, grid_key(grid))
    stored, others = store.stored(), store.others()
    if stored and not resume and not overwrite:
        return store, (
            f"an interrupted run left {len(stored)} of {len(grid.tasks())} chunks in "
            f"{str(folder)!r}: pass --resume to continue it, or --overwrite to start over"
        )
    if resume and others and not stored:
        return store, (
            f"the {len(others)} chunks in {str(folder)!r} are of a run with other settings or "
            "other code: resume with the interrupted run's arguments, or pass --overwrite "
            "(without --resume) to start over"
        )
    return store, None


def _open_store(store: Any, overwrite: bool) -> None:
    """Prepare ``store`` for the run: emptied with ``overwrite``, else rid of the chunks of
    other settings or code (an earlier interrupted run not resumed; said on stderr)."""
    if overwrite:
        store.clear()
        return
    dropped = store.discard_others()
    if dropped:
        print(
            f"note: {dropped} chunks of another run (other settings or code) in "
            f"{store.folder} discarded",
            file=sys.stderr,
        )
    if store.stored():
        print(f"resuming from {len(store.stored())} finished chunks in {store.folder}",
              file=sys.stderr)  # fmt: skip


def _finished_as(path: Path, meta: dict[str, Any]) -> bool:
    """Whether the summary JSON at ``path`` records the run ``meta`` describes (the same env,
    config, policies, seeds and mode): a finished part of the run being resumed."""
    try:
        old = json.loads(path.read_text())
    except (OSError, ValueError):
        return False
    keys = ("env_id", "env_kwargs", "policies", "episodes", "seeds", "vectorized")
    return isinstance(old, dict) and all(old.get(k) == meta.get(k) for k in keys)


def _close_store(store: Any) -> None:
    """The run's output is written: its chunks go (and their folder if empty)."""
    store.clear()
    try:
        store.folder.parent.rmdir()
    except OSError:  # other runs' chunks are still there
        pass


def cmd_evaluate(args: argparse.Namespace) -> int:
    """``vision-guidance evaluate``: table on stdout, CSV/JSON under ``--out``; 2 on bad input."""
    from train.evaluate import evaluate, markdown_table, seed_problem, write_results

    env_kwargs = _env_kwargs(args.env_kwargs)
    out_dir = Path(args.out)
    # every check before any episode: env ids, their config, the policies, the output folder
    for env_id in args.env:
        if env_id not in vision_guidance_env.ENV_IDS:
            known = list(vision_guidance_env.ENV_IDS)
            print(f"error: unknown env id {env_id!r}; choose from {known}", file=sys.stderr)
            return 2
        problem = _check_policies(env_id, env_kwargs, args.policy)
        if problem:
            print(f"error: {problem}", file=sys.stderr)
            return 2
    if args.episodes < 1:
        print(f"error: --episodes must be >= 1, got {args.episodes}", file=sys.stderr)
        return 2
    problem = seed_problem(args.seed, args.episodes)
    if problem:
        print(f"error: --{problem}", file=sys.stderr)
        return 2
    if args.chunk < 1:
        print(f"error: --chunk must be at least 1, got {args.chunk}", file=sys.stderr)
        return 2
    if args.resume and not args.vectorized:
        print("error: --resume continues batched runs (chunks); not with --no-vectorized",
              file=sys.stderr)  # fmt: skip
        return 2
    if args.resume and args.overwrite:
        print("error: --resume continues a run and --overwrite starts it over: pass one",
              file=sys.stderr)  # fmt: skip
        return 2
    from train.sweep import Grid, run_sweep, task_name

    grids: dict[str, Any] = {}
    if args.vectorized:
        try:
            for env_id in args.env:
                grids[env_id] = Grid(env_id, tuple(args.policy), args.episodes, args.seed,
                                     env_kwargs, {}, args.chunk)  # fmt: skip
        except ValueError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
    problem = _writable_dir(out_dir, "--out")  # the lock first: a live run is named as such
    if problem:
        print(f"error: {problem}", file=sys.stderr)
        return 2
    stems = {env_id: result_stem(env_id, env_kwargs) for env_id in args.env}
    done: set[str] = set()  # with --resume: the envs whose output this run already wrote
    for env_id, stem in stems.items():
        paths = [out_dir / f"{stem}.{ext}" for ext in ("csv", "json")]
        meta = results_meta(env_id, env_kwargs, args.policy, args.episodes, args.seed,
                            args.vectorized, 0.0)  # fmt: skip
        if args.resume and all(p.exists() for p in paths) and _finished_as(paths[1], meta):
            done.add(env_id)
    if done == set(args.env):
        print(f"error: the outputs of every env exist in {out_dir}: that run finished, nothing "
              "to resume", file=sys.stderr)  # fmt: skip
        return 2
    stores: dict[str, Any] = {}
    for env_id in grids:
        stores[env_id], problem = _resume_store(
            grids[env_id], out_dir / ".chunks" / stems[env_id], args.resume, args.overwrite
        )
        if problem:
            print(f"error: {problem}", file=sys.stderr)
            return 2
    problem = _refuse_existing(
        [out_dir / f"{stems[e]}.{ext}" for e in args.env if e not in done
         for ext in ("csv", "json")],
        args.overwrite,
    )  # fmt: skip
    if problem:
        print(f"error: {problem}", file=sys.stderr)
        return 2
    for env_id in args.env:
        if env_id in done:
            print(f"{env_id}: written by the run being resumed; kept", file=sys.stderr)
            continue
        t0 = time.perf_counter()
        try:
            if args.vectorized:  # chunk by chunk, each kept until the output is written
                grid, store = grids[env_id], stores[env_id]
                _open_store(store, args.overwrite)
                left = sum(t.episodes for t in grid.tasks() if not store.has(task_name(grid, t)))
                with _progress(left, env_id) as update:
                    (results,) = run_sweep(grid, progress=update, store=store)
            else:
                with _progress(args.episodes * len(args.policy), env_id) as update:
                    results = evaluate(
                        env_id, args.policy, args.episodes, args.seed, env_kwargs, update, False
                    )
        except (ValueError, gym.error.Error) as exc:  # after the progress, the last line
            print(f"error: {exc}", file=sys.stderr)
            return 2
        elapsed = time.perf_counter() - t0
        stem = result_stem(env_id, env_kwargs)
        meta = results_meta(
            env_id, env_kwargs, args.policy, args.episodes, args.seed, args.vectorized, elapsed
        )
        where = "batched env" if args.vectorized else "single env"
        seeds = f"{where}, seeds {args.seed}-{args.seed + args.episodes - 1}"
        paths = write_results(results, out_dir, stem, meta)
        if args.vectorized:
            _close_store(stores[env_id])
        print(
            f"\n### {env_id}  ({args.episodes} episodes, {seeds}, "
            f"{env_kwargs or 'default config'}; median [95 % CI] (5-95 %))\n"
        )
        print(markdown_table(results))
        print(f"\n{elapsed:.1f} s on {machine()}; wrote {', '.join(str(p) for p in paths)}")
    return 0


def _ray_options_problem(args: argparse.Namespace) -> str | None:
    """The error of ``--backend``/``--address``/``--num-cpus`` that do not go together."""
    if args.backend != "ray" and args.address:
        return "--address is an option of --backend ray"
    if args.backend == "serial" and args.num_cpus is not None:
        return "--num-cpus is an option of the parallel backends, not of --backend serial"
    if args.address and args.num_cpus is not None:
        return "--num-cpus is for a local Ray, not with --address"
    if args.num_cpus is not None and args.num_cpus < 1:
        return f"--num-cpus must be at least 1, got {args.num_cpus}"
    return None


def cmd_sweep(args: argparse.Namespace) -> int:
    """``vision-guidance sweep``: ``evaluate`` over a grid of configs, as tasks of episode
    chunks run serially or on Ray (train/sweep.py); every check before any work, 2 if one
    fails."""
    from train.evaluate import write_results
    from train.parsing import parse_assignments
    from train.sweep import (
        RAY_EXTRA,
        Grid,
        have_module,
        run_sweep,
        sweep_markdown,
        sweep_rows,
        task_name,
        write_sweep_table,
    )

    if args.env not in vision_guidance_env.ENV_IDS:
        known = list(vision_guidance_env.ENV_IDS)
        print(f"error: unknown env id {args.env!r}; choose from {known}", file=sys.stderr)
        return 2
    try:
        axes = parse_assignments(args.grid, "--grid entry")
        grid = Grid(
            args.env, tuple(args.policy), args.episodes, args.seed,
            _env_kwargs(args.env_kwargs), axes, args.chunk,
        )  # fmt: skip
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    problem = _ray_options_problem(args)
    if problem:
        print(f"error: {problem}", file=sys.stderr)
        return 2
    if args.backend == "ray" and not have_module("ray"):
        print(f"error: {RAY_EXTRA}", file=sys.stderr)
        return 2
    for cell in grid.cells():  # every cell's config and every policy in it, before any episode
        problem = _check_policies(args.env, cell, args.policy)
        if not problem:  # the batched env the tasks run in takes the config too
            try:
                gym.make_vec(
                    args.env, num_envs=1, vectorization_mode="vector_entry_point", **cell
                ).close()
            except (ValueError, TypeError, gym.error.Error) as exc:
                problem = f"{args.env}: {exc}"
        if problem:
            print(f"error: {problem} (cell {cell})", file=sys.stderr)
            return 2
    out_dir = Path(args.out)
    planned = [out_dir / "sweep.csv", out_dir / "sweep.md"] + [
        out_dir / f"{result_stem(grid.env_id, cell)}.{ext}"
        for cell in grid.cells()
        for ext in ("csv", "json")
    ]
    if args.resume and args.overwrite:
        print("error: --resume continues a run and --overwrite starts it over: pass one",
              file=sys.stderr)  # fmt: skip
        return 2
    problem = _writable_dir(out_dir, "--out")  # the lock first: a live run is named as such
    if problem:
        print(f"error: {problem}", file=sys.stderr)
        return 2
    if args.resume and all(p.exists() for p in planned):
        print(f"error: {planned[0]} and the rest exist: that sweep finished, nothing to resume",
              file=sys.stderr)  # fmt: skip
        return 2
    store, problem = _resume_store(grid, out_dir / ".chunks" / "sweep", args.resume,
                                   args.overwrite)  # fmt: skip
    problem = problem or _refuse_existing(planned, args.overwrite)
    if problem:
        print(f"error: {problem}", file=sys.stderr)
        return 2
    _open_store(store, args.overwrite)
    total = sum(t.episodes for t in grid.tasks() if not store.has(task_name(grid, t)))
    t0 = time.perf_counter()
    try:
        with _progress(total, f"sweep ({args.backend})") as update:
            results = run_sweep(grid, args.backend, args.num_cpus, args.address, update, store)
    except Exception as exc:  # noqa: BLE001 - a task's failure (on Ray: RayTaskError)
        cause = getattr(exc, "cause", None) or exc
        text = " ".join(str(cause).split())[:300]
        print(f"error: a sweep task failed ({type(cause).__name__}: {text})", file=sys.stderr)
        return 2
    elapsed = time.perf_counter() - t0
    address = args.address or os.environ.get("RAY_ADDRESS")
    where = f"Ray at {address}" if args.backend == "ray" and address else (
        f"local Ray, {args.num_cpus or 'all'} CPUs" if args.backend == "ray" else "serial"
    )  # fmt: skip
    paths: list[Path] = []
    for cell, cell_results in zip(grid.cells(), results, strict=True):
        meta = results_meta(
            grid.env_id, cell, grid.policies, grid.episodes, grid.seed, True, elapsed,
            sweep={"axes": grid.axes, "base": grid.base, "chunk": grid.chunk, "backend": where},
        )  # fmt: skip
        paths += write_results(cell_results, out_dir, result_stem(grid.env_id, cell), meta)
    rows = sweep_rows(grid, results)
    paths += write_sweep_table(out_dir, grid, rows)
    _close_store(store)
    seeds = f"seeds {grid.seed}-{grid.seed + grid.episodes - 1}"
    print(
        f"\n### {grid.env_id}  ({grid.episodes} episodes per cell and policy, {seeds}, "
        f"{grid.base or 'default config'} plus the grid; median [95 % CI])\n"
    )
    print(sweep_markdown(grid, rows))
    print(
        f"\n{len(grid.tasks())} tasks of at most {grid.chunk} episodes, {where}: {elapsed:.1f} s "
        f"on {machine()}; wrote {len(paths)} files in {out_dir}"
    )
    return 0


def _plot_extra_missing() -> str | None:
    """The one-line error of a command that draws figures on an install without matplotlib."""
    from importlib.util import find_spec

    if find_spec("matplotlib") is None:
        return 'the figures need matplotlib: pip install "vision-guidance[plot]"'
    return None


def cmd_figures(args: argparse.Namespace) -> int:
    """``vision-guidance figures``: the paper's figures and the shipped agents' learning curves."""
    missing = _plot_extra_missing()
    if missing:
        print(f"error: {missing}", file=sys.stderr)
        return 2
    from train.demo import figure_paths, write_figures
    from train.figures import MISSIONS

    env_kwargs = _env_kwargs(args.env_kwargs)
    for env_id in MISSIONS.values():  # the config of every mission drawn, before any work
        try:
            gym.make(env_id, **env_kwargs).close()
        except (ValueError, TypeError, gym.error.Error) as exc:
            print(f"error: {env_id}: {exc}", file=sys.stderr)
            return 2
    out = Path(args.out)
    problem = _refuse_existing(figure_paths(out), args.overwrite) or _writable_dir(out, "--out")
    if problem:
        print(f"error: {problem}", file=sys.stderr)
        return 2
    paths = write_figures(out, args.seed, **env_kwargs)
    for p in paths:
        print(p)
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    """``vision-guidance demo``: the laws a user compares first, the oracle bound and one
    shipped PPO agent per kind on the three missions and both scenarios, then the figures and
    a report (train/demo.py); ``--full``: every law and every shipped agent. Every check
    (the plot extra, every policy in every cell, the output files) before any episode."""
    from train.demo import (
        DEMO_ENVS as ENVS,
    )
    from train.demo import (
        SCENARIOS,
        demo_policies,
        env_kwargs_of,
        headline,
        planned_outputs,
        run_demo,
        text_table,
    )

    missing = _plot_extra_missing()  # the demo ends with the figures: checked first
    if missing:
        print(f"error: {missing}", file=sys.stderr)
        return 2
    if args.episodes < 1:
        print(f"error: --episodes must be >= 1, got {args.episodes}", file=sys.stderr)
        return 2
    try:
        import stable_baselines3  # noqa: F401

        have_sb3 = True
    except ImportError:
        have_sb3 = False
    for env_id in ENVS:
        specs = demo_policies(env_id, args.full, have_sb3)
        if not any(s.startswith("ppo:") for s in specs):
            print(
                f"note: no shipped PPO agents for {env_id} (needs the train extra and agents/ "
                "of a source checkout); scoring the scripted laws only",
                file=sys.stderr,
            )
        for scenario in SCENARIOS:
            problem = _check_policies(env_id, env_kwargs_of(scenario), specs)
            if problem:
                print(f"error: {problem}", file=sys.stderr)
                return 2
    out = Path(args.out)
    problem = _refuse_existing(planned_outputs(out, ENVS), args.overwrite) or _writable_dir(
        out, "--out"
    )
    if problem:
        print(f"error: {problem}", file=sys.stderr)
        return 2
    meta = {
        "machine": machine(),
        "command": _command_line(),
        "version": vision_guidance_env.__version__,
    }
    from train.progress import progress

    cells, paths = run_demo(
        out, args.episodes, args.seed, args.full, have_sb3,
        log=lambda line: print(line, file=sys.stderr), progress=progress, meta=meta,
    )  # fmt: skip
    for title, header, rows in headline(cells):
        print(f"\n{title}: median [95 % CI]\n")
        print(text_table(header, rows))
    print(f"\nwrote {len(paths)} files in {out}; the report (and report.md beside it):")
    print(out / "report.html")
    return 0


def cmd_results(args: argparse.Namespace) -> int:
    """``vision-guidance results``: compute the docs' missing or stale cells, then render the
    generated tables into README.md and the docs (train/results.py, train/tables.py);
    ``--check``: compute nothing, write nothing, exit 1 naming what is stale."""
    from train import results

    try:
        cells = results.docs_cells()
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.check:
        old = results.stale(cells)
        extra = results.orphans(cells)
        try:
            changed = [] if old else results.render(check=True)
        except ValueError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        for cell in old:
            print(f"stale cell: {cell.name}", file=sys.stderr)
        for path in extra:
            print(f"record of no cell: {path}", file=sys.stderr)
        for rel in changed:
            print(f"stale table in {rel}", file=sys.stderr)
        if old or changed or extra:
            print("run `make results` (vision-guidance results)", file=sys.stderr)
            return 1
        print(f"{len(cells)} cells current; every generated table current")
        return 0
    if args.backend == "ray" and args.render_only:
        print("error: --backend applies to computing cells, not to --render-only", file=sys.stderr)
        return 2
    problem = _ray_options_problem(args)
    if problem:
        print(f"error: {problem}", file=sys.stderr)
        return 2
    problem = _writable_dir(results.DATA, "the cells' folder")  # one writer of the docs
    if problem:
        print(f"error: {problem}", file=sys.stderr)
        return 2
    if not args.render_only:
        t0 = time.perf_counter()
        try:
            n = results.compute(
                cells,
                log=lambda line: print(line, file=sys.stderr),
                backend=args.backend,
                num_cpus=args.num_cpus,
                address=args.address,
            )
        except ImportError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        print(f"computed {n} of {len(cells)} cells in {time.perf_counter() - t0:.1f} s")
    elif results.stale(cells):
        print("error: stale or missing cells; run without --render-only", file=sys.stderr)
        return 2
    try:
        changed = results.render()
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"rendered the tables; changed: {', '.join(changed) or 'nothing'}")
    return 0


def cmd_train(args: argparse.Namespace) -> int:
    """``vision-guidance train``: one PPO run; 2 on an unknown algo, env id or hyperparameter."""
    if args.algo != "ppo":
        print(f"error: unknown algo {args.algo!r}; choose from ['ppo']", file=sys.stderr)
        return 2
    if args.env not in vision_guidance_env.ENV_IDS:
        known = list(vision_guidance_env.ENV_IDS)
        print(f"error: unknown env id {args.env!r}; choose from {known}", file=sys.stderr)
        return 2
    from train.files import OutputLocked, output_lock
    from train.parsing import run_folder
    from train.ppo import (
        check_hyperparams,
        checkpoint_every,
        load_hyperparams,
        read_checkpoint,
        require_train_extra,
        resume_problem,
        train,
        whole_rollouts,
    )

    if args.steps is not None and args.steps < 1:
        print(f"error: --steps must be at least 1, got {args.steps}", file=sys.stderr)
        return 2

    try:
        require_train_extra()
        hp = load_hyperparams(args.env, args.agent, args.smoke, args.hyperparams)
        if args.steps is not None:
            hp["n_timesteps"] = args.steps
        check_hyperparams(hp)
    except (ImportError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    run_dir = run_folder(args.out, args.env, args.agent, args.seed)
    problem = _writable_dir(Path(args.out), "--out", lock=False)
    if not problem:  # the run folder's lock first: a live run is named as such, not as resumable
        try:  # held until the command ends; other seeds may train into the same --out
            _HELD.enter_context(output_lock(run_dir, _command_line()))
            problem = resume_problem(run_dir, hp, args.resume)
        except OutputLocked as exc:
            problem = str(exc)
        except ValueError as exc:  # an unreadable checkpoint
            problem = str(exc)
    if problem:
        print(f"error: {problem}", file=sys.stderr)
        return 2
    total = whole_rollouts(hp)
    rollout = f"{hp.get('n_envs', 1)} envs x {hp.get('n_steps', 2048)} steps"
    rounded = "" if total == hp["n_timesteps"] else f" ({hp['n_timesteps']:,} rounded up)"
    every = checkpoint_every(hp)
    saves = (
        "no checkpoints (vec_env=subproc)"
        if hp.get("vec_env") == "subproc"
        else f"a checkpoint every {every:,} env-steps"
    )
    print(
        f"training PPO {args.agent} on {args.env}, seed {args.seed}: {total:,} env-steps"
        f"{rounded}, whole rollouts of {rollout}, {saves}",
        file=sys.stderr,
    )
    try:
        if args.resume:
            step = read_checkpoint(run_dir / "checkpoint.pkl", state=False)["timesteps"]
            print(f"resuming {run_dir} from env-step {step:,}", file=sys.stderr)
        run_dir = train(
            args.env, args.agent, args.seed, hp, args.out, progress_bar=args.progress,
            resume=args.resume,
        )  # fmt: skip
    except (ValueError, TypeError) as exc:  # refused before any training
        print(f"error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    print(final_eval_summary(json.loads((run_dir / "final_eval.json").read_text())))
    print(f"run folder: {run_dir}")
    return 0


def final_eval_summary(final: dict[str, Any]) -> str:
    """The final evaluation of a run (its ``final_eval.json``) as lines: per scenario the
    agent's median J beside EO's and OSA's on the same seeds."""
    from train.evaluate import _fmt

    lines = []
    for scenario in ("paper", "random"):
        entry = final.get(scenario)
        if not isinstance(entry, dict) or "median_cost" not in entry:
            continue
        first, last = entry.get("seeds", ["?", "?"])
        lines.append(
            f"final evaluation, {scenario} scenario (seeds {first}-{last}): median J "
            f"{_fmt(entry['median_cost'])} (EO {_fmt(entry['eo_median_cost'])}, OSA "
            f"{_fmt(entry['osa_median_cost'])})"
        )
    return "\n".join(lines)


def cmd_imitate(args: argparse.Namespace) -> int:
    """``vision-guidance imitate``: the amortised planner by DAgger on msa (train/imitate.py);
    2 on a bad setting or output path, before any work."""
    from train.ppo import require_train_extra

    if args.env not in vision_guidance_env.ENV_IDS:
        known = list(vision_guidance_env.ENV_IDS)
        print(f"error: unknown env id {args.env!r}; choose from {known}", file=sys.stderr)
        return 2
    for name, low in (("iterations", 0), ("envs", 1), ("hidden", 1), ("epochs", 1),
                      ("validation", 1), ("seed", 0)):  # fmt: skip
        if getattr(args, name) < low:
            print(f"error: --{name} must be at least {low}, got {getattr(args, name)}",
                  file=sys.stderr)  # fmt: skip
            return 2
    out = Path(args.out)
    if out.suffix != ".npz":
        print(f"error: --out must name a .npz file, got {str(out)!r}", file=sys.stderr)
        return 2
    try:
        require_train_extra()
        from policies import make_policy

        make_policy("msa", gym.make(args.env))  # the mission must be one msa plans for
    except (ImportError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    problem = _refuse_existing([out, out.with_suffix(".json")], args.overwrite) or _writable_dir(
        out.parent, "--out's folder"
    )
    if problem:
        print(f"error: {problem}", file=sys.stderr)
        return 2
    from train.imitate import imitate

    meta = imitate(
        args.env, out, iterations=args.iterations, n_envs=args.envs, hidden=args.hidden,
        epochs=args.epochs, validation=args.validation, seed=args.seed,
        log=lambda line: print(line, file=sys.stderr),
    )  # fmt: skip
    print(json.dumps(meta, indent=2))
    return 0


STUDY_FILES = {
    "horizon": ("horizon.csv", "horizon.json", "horizon.png"),
    "pareto": ("pareto.csv", "pareto.json", "pareto.png"),
    "consistency": ("consistency.csv", "consistency.json", "consistency.png", "consistency.md"),
}
"""The files each figure study writes in its --out."""


def _study_files(args: argparse.Namespace) -> list[Path]:
    return [Path(args.out) / name for name in STUDY_FILES[args.command]]


def _study_checks(args: argparse.Namespace) -> str | None:
    """The checks of a figure study's command (``horizon``, ``pareto``) before any work: the
    message of the first that fails, or ``None``."""
    if args.episodes < 1 or args.seed < 0:
        return (
            f"--episodes must be at least 1 and --seed at least 0, got {args.episodes} and "
            f"{args.seed}"
        )
    return (
        _plot_extra_missing()
        or _refuse_existing(_study_files(args), args.overwrite)
        or _writable_dir(Path(args.out), "--out")
    )


def cmd_horizon(args: argparse.Namespace) -> int:
    """``vision-guidance horizon``: median J against msa's maneuver horizon (train/horizon.py);
    2 on a bad setting, a missing plot extra or an unwritable --out, before any work."""
    bad = [h for h in args.horizons if h < 1]
    problem = (
        f"--horizons must be whole steps >= 1, got {args.horizons}"
        if bad or not args.horizons
        else _study_checks(args)
    )
    if problem:
        print(f"error: {problem}", file=sys.stderr)
        return 2
    from train.horizon import horizon_study

    horizon_study(
        Path(args.out), args.horizons, args.episodes, args.seed,
        log=lambda line: print(line, file=sys.stderr),
    )  # fmt: skip
    for path in _study_files(args):
        print(path)
    return 0


def cmd_pareto(args: argparse.Namespace) -> int:
    """``vision-guidance pareto``: violation rate against cost on the obstacle mission
    (train/pareto.py); 2 on a bad setting, a missing plot extra or an unwritable --out, before
    any work."""
    names = vision_guidance_env.ObstacleAvoidance.filter_names()
    problem = (
        f"--filter must be one of {list(names)}, got {args.filter!r}"
        if args.filter not in names
        else _study_checks(args)
    )
    if problem:
        print(f"error: {problem}", file=sys.stderr)
        return 2
    from train.pareto import SCENARIOS, markdown, pareto_study

    rows = pareto_study(
        Path(args.out), args.episodes, args.seed,
        log=lambda line: print(line, file=sys.stderr), filter_name=args.filter,
    )  # fmt: skip
    for scenario in SCENARIOS:
        print(f"\n{scenario} scenario, filter {args.filter}:\n\n{markdown(rows, scenario)}")
    print()
    for path in _study_files(args):
        print(path)
    return 0


def cmd_consistency(args: argparse.Namespace) -> int:
    """``vision-guidance consistency``: the filters' average NEES against its chi-square band
    with EO's and OSA's scores (train/consistency.py); 2 on a bad setting, a missing plot
    extra or an unwritable --out, before any work."""
    problem = _study_checks(args)
    if problem:
        print(f"error: {problem}", file=sys.stderr)
        return 2
    from train.consistency import consistency_markdown, consistency_study

    rows = consistency_study(
        Path(args.out), args.episodes, args.seed, log=lambda line: print(line, file=sys.stderr)
    )
    print(consistency_markdown(rows))
    for path in _study_files(args):
        print(path)
    return 0


def cmd_final_eval(args: argparse.Namespace) -> int:
    """``vision-guidance final-eval RUN...``: re-score runs, rewrite their final_eval.json."""
    from policies.trained import TrainedAgent
    from train.ppo import final_evaluation

    # every run loads (config, model, normalisation) and its folder is writable before any
    # episode runs
    for run in args.run:
        path = Path(run)
        try:
            TrainedAgent(path)
        except (FileNotFoundError, ValueError, ImportError) as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        problem = _writable_dir(path, "run folder")
        if problem:
            print(f"error: {problem}", file=sys.stderr)
            return 2
    for run in args.run:
        path = Path(run)
        print(path, json.dumps(final_evaluation(path), indent=2))
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    """Compact markdown tables (median [95 % CI]) from the JSON files ``evaluate`` wrote."""

    paths = sorted(Path(args.results).glob("*.json"))
    if not paths:
        print(f"error: no result JSON files in {args.results!r}", file=sys.stderr)
        return 2
    metas = []
    for path in paths:  # every file read and checked before any table is printed
        try:
            meta = json.loads(path.read_text())
            vision_guidance_env.mission_class(meta["env_id"])
            meta["summary"][0]["policy"]
        except (OSError, ValueError, KeyError, IndexError, TypeError) as exc:
            print(f"error: {path} is not a summary written by evaluate ({exc})", file=sys.stderr)
            return 2
        metas.append((path, meta))
    lines: list[str] = []
    for path, meta in metas:
        try:
            lines.append(
                f"\n`{path.name}`: {meta['env_id']}, {meta['episodes']} episodes, "
                f"{meta['env_kwargs'] or 'default config'}\n"
            )
            lines += report_lines(meta, args.decision)
        except (KeyError, IndexError, TypeError) as exc:
            print(f"error: {path} is not a summary written by evaluate ({exc!r})", file=sys.stderr)
            return 2
        except ValueError as exc:
            print(f"error: {' '.join(str(exc).split())}", file=sys.stderr)
            return 2
    print("\n".join(lines))
    return 0


OVERWRITE_HELP = "replace the output files of an earlier run (refused otherwise)"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="vision-guidance",
        description="Monocular-vision guidance: evaluate the paper's laws and PPO agents, draw the "
        "paper's figures, train agents.",
    )
    parser.add_argument("--version", action="version", version=vision_guidance_env.__version__)
    sub = parser.add_subparsers(dest="command", required=True)

    ev = sub.add_parser("evaluate", help="Monte Carlo comparison of policies on the same seeds")
    ev.add_argument("--env", nargs="+", default=[DEMO_ENVS[0]], help="env id(s)")
    ev.add_argument(
        "--policy",
        nargs="+",
        default=["eo", "osa"],
        help=f"policies: {', '.join(POLICY_NAMES)}, ppo:RUN_DIR, oracle (a bound)",
    )
    ev.add_argument("--episodes", type=int, default=100, help="episodes per policy")
    ev.add_argument("--seed", type=int, default=0, help="first seed")
    ev.add_argument(
        "--env-kwargs", nargs="*", default=[], metavar="KEY=VALUE", help="env config, e.g. dt=0.05"
    )
    ev.add_argument("--out", default="results", help="output folder for CSV/JSON")
    ev.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)
    ev.add_argument(
        "--vectorized",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="run the episodes in the batched env (default) or in single envs (the same "
        "episodes: seeds seed..seed+N-1)",
    )
    ev.add_argument(
        "--chunk", type=int, default=BATCH,
        help="episodes per batch of the native env, the unit a --resume continues from "
        "(default: %(default)s; batched runs only)",
    )  # fmt: skip
    ev.add_argument("--resume", action="store_true", help=RESUME_HELP)
    ev.set_defaults(func=cmd_evaluate)

    sw = sub.add_parser(
        "sweep", help="evaluate over a grid of configs x policies x seeds (serial or on Ray)"
    )
    sw.add_argument("--env", default=DEMO_ENVS[0], help="env id")
    sw.add_argument("--policy", nargs="+", default=["eo", "osa"], help="policies, as evaluate's")
    sw.add_argument(
        "--grid", nargs="*", default=[], metavar="KEY=[V1,V2,...]",
        help="config axes, e.g. sigma=[0.5,1,2] camera=['inertial','gimbal'] (every combination)",
    )  # fmt: skip
    sw.add_argument(
        "--env-kwargs",
        nargs="*",
        default=[],
        metavar="KEY=VALUE",
        help="fixed config of every cell",
    )
    sw.add_argument("--episodes", type=int, default=100, help="episodes per cell and policy")
    sw.add_argument("--seed", type=int, default=0, help="first seed")
    sw.add_argument(
        "--chunk",
        type=int,
        default=DEFAULT_CHUNK,
        help="episodes per task (a batch of the native env)",
    )
    sw.add_argument(
        "--backend", choices=["serial", "ray"], default="serial",
        help="run the tasks in this process or as Ray tasks (the ray extra)",
    )  # fmt: skip
    sw.add_argument(
        "--num-cpus", type=int, default=None, help="CPUs of the local Ray (default: all)"
    )
    sw.add_argument("--address", default=None, help="an existing Ray cluster (ray.init address)")
    sw.add_argument("--out", default="results/sweep", help="output folder")
    sw.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)
    sw.add_argument("--resume", action="store_true", help=RESUME_HELP)
    sw.set_defaults(func=cmd_sweep)

    fig = sub.add_parser("figures", help="the paper's figures from one seeded run of each mission")
    fig.add_argument("--seed", type=int, default=0)
    fig.add_argument("--env-kwargs", nargs="*", default=[], metavar="KEY=VALUE")
    fig.add_argument("--out", default="results/figures")
    fig.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)
    fig.set_defaults(func=cmd_figures)

    tr = sub.add_parser("train", help="train a PPO agent (plain or residual on EO)")
    tr.add_argument("--env", default=DEMO_ENVS[0], help="env id (default: %(default)s)")
    tr.add_argument("--algo", default="ppo", help="the algorithm: ppo (SB3's)")
    tr.add_argument(
        "--agent",
        default="plain",
        choices=["plain", "residual", "residual-cc"],
        help="plain PPO, residual on EO, or residual on eo-cc (the chance-constrained cone)",
    )
    tr.add_argument("--seed", type=int, default=0, help="training seed (default: 0)")
    tr.add_argument(
        "--steps", type=int, default=None,
        help="env-steps to train (n_timesteps; default: train/hyperparams/ppo.yml's), rounded "
        "up to whole rollouts",
    )  # fmt: skip
    tr.add_argument(
        "--hyperparams", nargs="*", default=[], metavar="KEY=VALUE",
        help="override train/hyperparams/ppo.yml, e.g. learning_rate=1e-4 n_envs=64",
    )  # fmt: skip
    tr.add_argument("--smoke", action="store_true", help="the tiny test configuration")
    tr.add_argument("--no-progress", dest="progress", action="store_false",
                    help="no progress bar")  # fmt: skip
    tr.add_argument("--out", default="runs",
                    help="parent of the run folder <out>/<Mission>/ppo-<agent>_seed<S> "
                    "(default: %(default)s)")  # fmt: skip
    tr.add_argument(
        "--resume", action="store_true",
        help="continue the unfinished run of the same arguments from its last checkpoint "
        "(checkpoint.pkl; the run ends as if never interrupted)",
    )  # fmt: skip
    tr.set_defaults(func=cmd_train)

    im = sub.add_parser("imitate", help="the amortised planner msa_net: DAgger on msa's decisions")
    im.add_argument("--env", default=DEMO_ENVS[0])
    im.add_argument("--iterations", type=int, default=4, help="DAgger iterations after the first")
    im.add_argument("--envs", type=int, default=256, help="episodes per iteration")
    im.add_argument("--hidden", type=int, default=64, help="units of each hidden layer")
    im.add_argument("--epochs", type=int, default=40, help="passes over the data per fit")
    im.add_argument("--validation", type=int, default=200, help="validation episodes")
    im.add_argument("--seed", type=int, default=0)
    im.add_argument("--out", required=True, help="the network file (.npz; a .json beside it)")
    im.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)
    im.set_defaults(func=cmd_imitate)

    def study(name: str, what: str, episodes: int, per: str, func: Any) -> Any:
        """A figure study's command: --episodes, --seed, --out results/<name>."""
        parser = sub.add_parser(name, help=f"{what} (a figure)")
        parser.add_argument("--episodes", type=int, default=episodes, help=f"episodes per {per}")
        parser.add_argument("--seed", type=int, default=0, help="first seed")
        parser.add_argument("--out", default=f"results/{name}")
        parser.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)
        parser.set_defaults(func=func)
        return parser

    hz = study("horizon", "median J against msa's maneuver horizon", 200, "scenario and law",
               cmd_horizon)  # fmt: skip
    hz.add_argument("--horizons", type=int, nargs="+", default=list(DEFAULT_HORIZONS))
    pa = study("pareto", "violation rate against cost of the avoidance settings", 1000,
               "scenario and cell", cmd_pareto)  # fmt: skip
    pa.add_argument("--filter", default="ekf", help="the filter of every cell (filter key)")
    study("consistency", "the filters' average NEES against its chi-square band", 1000,
          "mission, scenario, filter and law", cmd_consistency)  # fmt: skip

    fe = sub.add_parser(
        "final-eval", help="re-score trained runs on their fixed seeds (writes final_eval.json)"
    )
    fe.add_argument("run", nargs="+", help="run folder(s)")
    fe.set_defaults(func=cmd_final_eval)

    rep = sub.add_parser("report", help="compact tables from the JSON files of evaluate")
    rep.add_argument("results", nargs="?", default="results")
    rep.add_argument(
        "--decision", action="store_true", help="add the decision time [us per step and env]"
    )
    rep.set_defaults(func=cmd_report)

    res = sub.add_parser("results", help="the docs' tables: compute stale cells, render tables")
    res.add_argument("--check", action="store_true", help="exit 1 if a cell or table is stale")
    res.add_argument("--render-only", action="store_true", help="render from the stored cells")
    res.add_argument(
        "--backend", choices=("serial", "processes", "ray"), default="serial",
        help="where the cells' chunks run: this process, a pool of local processes, or Ray "
        "tasks (the ray extra)",
    )  # fmt: skip
    res.add_argument("--num-cpus", type=int, default=None,
                     help="processes of --backend processes, or CPUs of a local Ray "
                     "(default: every core)")  # fmt: skip
    res.add_argument("--address", default=None,
                     help="address of a running Ray cluster (with --backend ray)")  # fmt: skip
    res.set_defaults(func=cmd_results)

    demo = sub.add_parser(
        "demo",
        help="the main laws, the bound and the agents on the three missions; a report",
    )
    demo.add_argument(
        "--episodes", type=int, default=DEMO_EPISODES, help="episodes per mission, scenario, policy"
    )
    demo.add_argument("--seed", type=int, default=0, help="first seed")
    demo.add_argument(
        "--full", action="store_true", help="every law and every shipped agent (long)"
    )
    demo.add_argument("--out", default="results/demo")
    demo.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)
    demo.set_defaults(func=cmd_demo)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from train.heap import keep_heap

    keep_heap()  # numpy's large temporaries reused, not mapped anew (train/heap.py)
    _COMMAND[:] = sys.argv[1:] if argv is None else argv
    with _HELD:  # the output locks the command took, released however it ends
        return int(args.func(args))


if __name__ == "__main__":
    raise SystemExit(main())
