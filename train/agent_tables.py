"""The Training page's tables, from the shipped agents' run folders in ``agents/``.

Each run folder ``agents/<Mission>/ppo-<agent>_seed<S>`` (``train.parsing.run_folder``) holds
what ``vision-guidance train`` recorded: ``config.json`` (the resolved hyperparameters),
``meta.json`` (the env-steps trained, the wall time [s], the machine), ``evaluations.csv``
(the learning curve: the agent's, EO's and OSA's median J on the checkpoint-selection seeds at
every evaluation) and ``final_eval.json`` (the kept checkpoint's, EO's and OSA's median J on
the final seeds of both scenarios). The blocks, rendered between a page's markers by
``vision-guidance results --render`` like those of ``train/tables.py`` (they read no cell):

- ``agents/hyperparameters``: per mission and agent kind, the settings its seeds trained with;
- ``agents/training``: per run, the env-steps, the wall time, the evaluations and the step of
  the kept checkpoint (the evaluation of lowest median J) with its selection median J;
- ``agents/final-eval``: per run, the final evaluation's median J against EO's and OSA's on
  the same seeds, per scenario.
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Any

from train.results import ROOT

if TYPE_CHECKING:
    from train.tables import Block

AGENTS_DIR = ROOT / "agents"
"""Where the shipped agents' run folders are (one folder per mission)."""

RUN_FILES = ("config.json", "meta.json", "evaluations.csv", "final_eval.json")
"""The files of a run folder the tables read."""

SCENARIOS = ("paper", "random")
"""The scenarios of the final evaluation, in table order."""


@dataclass(frozen=True)
class Run:
    """One training run's records (a run folder's ``RUN_FILES``).

    Attributes:
        path: the run folder.
        env_id: the mission's env id.
        agent: the agent kind (``plain``, ``residual``, ``residual-cc``).
        seed: the training seed.
        hyperparams: ``config.json``'s resolved hyperparameters.
        meta: ``meta.json`` (``timesteps``, ``wall_time_s`` [s] when recorded).
        curve: ``evaluations.csv``'s rows as ``(timesteps, agent's, EO's, OSA's median J)``.
        final: ``final_eval.json``'s entry per scenario (``seeds``, ``median_cost``,
            ``eo_median_cost``, ``osa_median_cost``).
    """

    path: Path
    env_id: str
    agent: str
    seed: int
    hyperparams: dict[str, Any]
    meta: dict[str, Any]
    curve: list[tuple[int, float, float, float]]
    final: dict[str, dict[str, Any]]

    @property
    def mission(self) -> str:
        """The mission's name as the folders spell it (``Rendezvous-v0``)."""
        return self.env_id.split("/")[-1]

    @property
    def selected(self) -> tuple[int, float]:
        """``(env-steps, median J)`` of the kept checkpoint: the first evaluation of lowest
        median J (training keeps a checkpoint only when its median J is strictly lower)."""
        best = min(self.curve, key=lambda row: row[1])
        return best[0], best[1]


def _read_json(path: Path) -> dict[str, Any]:
    try:
        data: dict[str, Any] = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON ({exc})") from None
    return data


def _require(data: dict[str, Any], keys: tuple[str, ...], path: Path) -> None:
    missing = [k for k in keys if k not in data]
    if missing:
        raise ValueError(f"{path}: lacks {missing}")


def read_run(path: Path) -> Run:
    """The records of the run folder ``path``, checked.

    Raises:
        ValueError: naming the folder and the file that is missing or lacks a field, or a
            kept checkpoint whose median J in ``evaluations.csv`` differs from ``meta.json``'s.
    """
    missing = [name for name in RUN_FILES if not (path / name).is_file()]
    if missing:
        raise ValueError(f"run folder {path} lacks {', '.join(missing)}")
    config = _read_json(path / "config.json")
    _require(config, ("env_id", "agent", "seed", "hyperparams"), path / "config.json")
    meta = _read_json(path / "meta.json")
    _require(meta, ("timesteps",), path / "meta.json")
    final = _read_json(path / "final_eval.json")
    _require(final, SCENARIOS, path / "final_eval.json")
    for scenario in SCENARIOS:
        _require(
            final[scenario],
            ("seeds", "median_cost", "eo_median_cost", "osa_median_cost"),
            path / "final_eval.json",
        )
    columns = ("timesteps", "median_cost", "eo_median_cost", "osa_median_cost")
    with (path / "evaluations.csv").open(newline="") as fh:
        reader = csv.DictReader(fh)
        absent = [c for c in columns if c not in (reader.fieldnames or [])]
        if absent:
            raise ValueError(f"{path / 'evaluations.csv'}: lacks the column(s) {absent}")
        curve = [
            (int(float(row["timesteps"])), float(row["median_cost"]),
             float(row["eo_median_cost"]), float(row["osa_median_cost"]))
            for row in reader
        ]  # fmt: skip
    if not curve:
        raise ValueError(f"{path / 'evaluations.csv'}: no evaluation")
    run = Run(
        path, config["env_id"], config["agent"], int(config["seed"]), config["hyperparams"],
        meta, curve, {s: final[s] for s in SCENARIOS},
    )  # fmt: skip
    recorded = meta.get("best_eval_median_cost")
    if recorded is not None and abs(run.selected[1] - float(recorded)) > 1e-9 * (
        1.0 + abs(float(recorded))
    ):
        raise ValueError(
            f"run folder {path}: the lowest median J of evaluations.csv ({run.selected[1]}) is "
            f"not meta.json's best_eval_median_cost ({recorded})"
        )
    return run


def _mission_order(name: str) -> tuple[int, str]:
    from train.demo import DEMO_ENVS

    names = [e.split("/")[-1] for e in DEMO_ENVS]
    return (names.index(name), "") if name in names else (len(names), name)


def _agent_order(agent: str) -> tuple[int, str]:
    from train.ppo import AGENTS

    return (AGENTS.index(agent), "") if agent in AGENTS else (len(AGENTS), agent)


def shipped_runs(root: Path = AGENTS_DIR) -> list[Run]:
    """Every run folder ``root/<Mission>/ppo-<agent>_seed<S>``, read (``read_run``), in mission,
    agent kind and seed order (``root``'s ``ablation/`` and ``zoo/`` are not run folders of
    this layout and are skipped).

    Raises:
        ValueError: ``root`` holds no run folder, or a folder's records are incomplete.
    """
    from train.parsing import run_folder_parts

    folders = [
        p
        for p in sorted(root.glob("*/ppo-*"))
        if p.is_dir() and p.parent.name not in ("ablation", "zoo") and run_folder_parts(p.name)[1]
    ]
    if not folders:
        raise ValueError(f"no run folder <Mission>/ppo-<agent>_seed<S> under {root}")
    runs = [read_run(p) for p in folders]
    return sorted(runs, key=lambda r: (_mission_order(r.mission), _agent_order(r.agent), r.seed))


def _label(run: Run) -> str:
    from policies.residual import RESIDUAL_LAWS

    law = RESIDUAL_LAWS.get(run.agent)
    return f"{run.agent} on {law}" if law else run.agent


def _seeds(seeds: list[int]) -> str:
    return ", ".join(str(s) for s in seeds)


def _value(value: Any) -> str:
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:g}"
    if value is None:
        return "-"
    if isinstance(value, int) and abs(value) >= 10_000:
        return f"{value:,}"
    return str(value)


HYPERPARAMETERS = (
    ("n_timesteps", "steps asked"),
    ("vec_env", "VecEnv"),
    ("n_envs", "envs"),
    ("n_steps", "rollout [steps]"),
    ("batch_size", "minibatch"),
    ("n_epochs", "epochs"),
    ("learning_rate", "learning rate"),
    ("gamma", "gamma"),
    ("gae_lambda", "GAE lambda"),
    ("net_arch", "network"),
    ("log_std_init", "log std init"),
    ("features", "features"),
    ("shaping", "shaping"),
    ("residual_scale", "residual scale [a_max]"),
    ("scenario", "training scenario"),
    ("eval_freq", "evaluation every [steps]"),
    ("eval_episodes", "evaluation episodes"),
)
"""The hyperparameters the table shows (``config.json``'s keys; the network's two from its
``policy_kwargs``) with their column titles."""


def _hyperparameter(run: Run, key: str) -> Any:
    hp = run.hyperparams
    if key in ("net_arch", "log_std_init"):
        return (hp.get("policy_kwargs") or {}).get(key)
    if key == "residual_scale" and run.agent == "plain":
        return None  # the plain agent's action is the acceleration itself
    if key == "vec_env":
        return hp.get("vec_env", "batched")  # train.ppo.VEC_KINDS' default
    if key == "features":
        return bool(hp.get("features", False))
    if key == "shaping":
        return bool(hp.get("shaping", False))
    return hp.get(key)


def render_hyperparameters(root: Path = AGENTS_DIR) -> str:
    """The hyperparameters of ``HYPERPARAMETERS`` the agents trained with, as a markdown table:
    one column per agent kind and distinct setting, naming the missions and seeds that share
    it."""
    runs: dict[tuple[str, str, tuple[str, ...]], list[int]] = {}
    for run in shipped_runs(root):
        values = tuple(_value(_hyperparameter(run, key)) for key, _ in HYPERPARAMETERS)
        runs.setdefault((run.mission, _label(run), values), []).append(run.seed)
    columns: dict[tuple[str, tuple[str, ...], tuple[int, ...]], list[str]] = {}
    for (mission, label, values), seeds in runs.items():
        columns.setdefault((label, values, tuple(seeds)), []).append(mission)
    header = [
        f"{label}: {', '.join(missions)}; seeds {_seeds(list(seeds))}"
        for (label, _, seeds), missions in columns.items()
    ]
    lines = ["| | " + " | ".join(header) + " |", "|---" * (1 + len(header)) + "|"]
    for i, (_, title) in enumerate(HYPERPARAMETERS):
        lines.append(f"| {title} | " + " | ".join(v[i] for (_, v, _) in columns) + " |")
    head = "Per agent kind, as `config.json` resolved them (the missions that share a setting):\n\n"
    return head + "\n".join(lines) + "\n"


def render_training(root: Path = AGENTS_DIR) -> str:
    """Per run, the env-steps trained, the wall time, the number of evaluations and the kept
    checkpoint (its env-steps and its median J on the selection seeds, with EO's and OSA's
    there), as a markdown table."""
    from train.demo import significant
    from train.ppo import EVAL_SEED

    runs = shipped_runs(root)
    lines = [
        "| mission | agent | seed | env-steps | wall time [s] | evaluations | "
        "kept checkpoint at [env-steps] | its median J | EO | OSA |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    episodes = set()
    for run in runs:
        step, cost = run.selected
        _, _, eo, osa = next(row for row in run.curve if row[0] == step)
        wall = run.meta.get("wall_time_s")
        episodes.add(int(run.hyperparams.get("eval_episodes", 0)))
        lines.append(
            f"| {run.mission} | {_label(run)} | {run.seed} | {int(run.meta['timesteps']):,} | "
            f"{'-' if wall is None else f'{float(wall):.0f}'} | {len(run.curve)} | {step:,} | "
            f"{significant(cost)} | {significant(eo)} | {significant(osa)} |"
        )
    n = episodes.pop() if len(episodes) == 1 else None
    seeds = f"seeds {EVAL_SEED}-{EVAL_SEED + n - 1}" if n else f"seeds from {EVAL_SEED}"
    head = (
        f"Median J on the checkpoint-selection episodes ({seeds}, the random scenario), EO and "
        "OSA on the same seeds; wall time as `meta.json` recorded it (the periodic evaluations "
        "included):\n\n"
    )
    return head + "\n".join(lines) + "\n"


def render_final(root: Path = AGENTS_DIR) -> str:
    """Per run, the final evaluation (``final_eval.json``): the kept checkpoint's median J with
    EO's and OSA's on the same seeds, per scenario, as a markdown table."""
    from train.demo import significant

    runs = shipped_runs(root)
    seeds = {tuple(run.final[s]["seeds"]) for run in runs for s in SCENARIOS}
    header = "| mission | agent | seed | " + " | ".join(
        f"{s}: agent | {s}: EO | {s}: OSA" for s in SCENARIOS
    )
    lines = [header + " |", "|---" * (3 + 3 * len(SCENARIOS)) + "|"]
    for run in runs:
        cells = []
        for s in SCENARIOS:
            f = run.final[s]
            cells += [significant(float(f[k])) for k in
                      ("median_cost", "eo_median_cost", "osa_median_cost")]  # fmt: skip
        lines.append(f"| {run.mission} | {_label(run)} | {run.seed} | " + " | ".join(cells) + " |")
    if len(seeds) == 1:
        first, last = seeds.pop()
        what = f"{last - first + 1} episodes per scenario, seeds {first}-{last}"
    else:
        what = "each run's seeds as its final_eval.json records them"
    head = f"Median J of the kept checkpoint, EO and OSA on the same episodes ({what}):\n\n"
    return head + "\n".join(lines) + "\n"


def blocks(root: Path = AGENTS_DIR) -> dict[str, Block]:
    """The blocks of the module docstring (they read no cell), from the run folders under
    ``root``."""
    from train.tables import Block

    return {
        "agents/hyperparameters": Block(lambda: [], partial(render_hyperparameters, root)),
        "agents/training": Block(lambda: [], partial(render_training, root)),
        "agents/final-eval": Block(lambda: [], partial(render_final, root)),
    }
