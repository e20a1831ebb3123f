"""PPO agents (plain and residual-on-EO) trained with Stable-Baselines3 on the random scenario.

The trained agent as a policy is ``policies.trained.TrainedAgent`` (re-exported here).

A run folder holds everything needed to reproduce and reuse it: ``config.yml`` (the resolved
hyperparameters), ``command.txt``, ``meta.json`` (package version, git commit, machine, wall
time), ``best_model.zip`` + ``best_vecnormalize.pkl`` (the checkpoint with the best evaluation
median J), ``evaluations.csv`` (the learning curve, with EO and OSA on the same seeds) and
``final_eval.json``; while it trains, also ``checkpoint.pkl`` (``train(..., resume=True)``
continues from it: see ``write_checkpoint``).
"""

from __future__ import annotations

import csv
import inspect
import io
import json
import math
import pickle
import platform
import random
import subprocess
import sys
import time
from collections.abc import Callable
from functools import partial
from importlib import resources
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import vision_guidance_env
from policies import make_policy
from policies.residual import RESIDUAL_LAWS, ResidualEOWrapper
from policies.trained import FAILED_MARK, TrainedAgent
from train.evaluate import run_batch
from train.files import atomic_open, atomic_save, atomic_write_text
from train.parsing import parse_assignments, run_folder

AGENTS = ("plain", "residual", "residual-cc")
VEC_KINDS = ("batched", "dummy", "subproc")
"""Training VecEnvs: the native batched env (``train.vec_env.BatchedVecEnv``, the default),
or single envs in SB3's ``DummyVecEnv`` / ``SubprocVecEnv``; the same episodes for a seed."""
EVAL_SEED = 10_000  # first seed of the checkpoint-selection episodes (disjoint from training)
FINAL_SEED = 20_000  # first seed of the final evaluation (disjoint from the selection seeds)
FINAL_EPISODES = 100
PPO_KEYS = {
    "n_steps",
    "batch_size",
    "n_epochs",
    "gamma",
    "gae_lambda",
    "learning_rate",
    "clip_range",
    "ent_coef",
    "vf_coef",
    "max_grad_norm",
    "policy_kwargs",
    "use_sde",
    "sde_sample_freq",
}
"""Keys passed on to ``stable_baselines3.PPO``."""
TRAIN_KEYS = PPO_KEYS | {
    "n_timesteps",
    "n_envs",
    "policy",
    "normalize",
    "clip_reward",
    "scenario",
    "residual_scale",
    "eval_freq",
    "eval_episodes",
    "shaping",
    "vec_env",
    "final_episodes",
    "features",
    "checkpoint_freq",
}
"""Every key a hyperparameter block may set."""


TRAIN_MODULES = {"yaml": "pyyaml", "stable_baselines3": "stable-baselines3", "torch": "torch"}
"""What training imports (module: distribution), all in the ``train`` extra."""


def require_train_extra() -> None:
    """Raise ``ImportError`` naming the missing distributions and the extra to install."""
    from importlib.util import find_spec

    missing = [dist for mod, dist in TRAIN_MODULES.items() if find_spec(mod) is None]
    if missing:
        raise ImportError(
            f"training needs {', '.join(missing)}, not installed: "
            'pip install "torch==2.13.0" "vision-guidance[train]"'
        )


def load_hyperparams(
    env_id: str, agent: str = "plain", smoke: bool = False, overrides: list[str] | None = None
) -> dict[str, Any]:
    """Hyperparameters of ``train/hyperparams/ppo.yml`` for ``env_id``, resolved.

    The env's block, then its ``residual:`` block for the residual agent, then ``smoke:`` if
    asked, then ``key=value`` overrides (values parsed with ``ast.literal_eval``, never eval).

    Raises:
        ImportError: the ``train`` extra is not installed (``require_train_extra``).
    """
    require_train_extra()
    import yaml

    if agent not in AGENTS:
        raise ValueError(f"unknown agent {agent!r}; choose from {list(AGENTS)}")
    text = resources.files("train").joinpath("hyperparams/ppo.yml").read_text()
    table = yaml.safe_load(text)
    if env_id not in table:
        raise ValueError(f"unknown env id {env_id!r}; hyperparameters exist for {sorted(table)}")
    block = dict(table[env_id])
    residual = block.pop("residual", {}) or {}
    smoke_block = block.pop("smoke", {}) or {}
    if agent in RESIDUAL_LAWS:  # every residual kind: the residual block
        block.update(residual)
    if smoke:
        block.update(smoke_block)
    unknown = sorted(set(block) - TRAIN_KEYS)
    if unknown:
        raise ValueError(f"unknown hyperparameter(s) {unknown} in ppo.yml for {env_id}")
    for key, value in parse_assignments(overrides or [], "hyperparameter override").items():
        if key not in TRAIN_KEYS:
            raise ValueError(f"unknown hyperparameter {key!r}; allowed: {sorted(TRAIN_KEYS)}")
        block[key] = value
    return block


def make_env(
    env_id: str,
    agent: str,
    scenario: str,
    residual_scale: float,
    shaping: bool = False,
    features: bool = False,
) -> gym.Env:
    """Training env: the mission env, with cost-to-go shaping if asked (training only),
    wrapped for the residual agent, and with the observation features if asked."""
    from stable_baselines3.common.monitor import Monitor

    env: gym.Env = Monitor(gym.make(env_id, scenario=scenario))  # episode stats of the true -J
    for single, _ in _wrapper_stack(agent, residual_scale, shaping, features):
        env = single(env)
    return env


def _wrapper_stack(
    agent: str, residual_scale: float, shaping: bool, features: bool
) -> list[tuple[Callable[[Any], Any], Callable[[Any], Any]]]:
    """The training wrappers in their one order (over the monitored env): the cost-to-go
    shaping, the residual-on-EO action, the observation features; each as its (single env,
    VecEnv) pair, only those asked for."""
    from policies.features import ObservationFeatures
    from train.wrappers import (
        CostToGoShaping,
        VecCostToGoShaping,
        VecObservationFeatures,
        VecResidualEO,
    )

    steps: list[tuple[bool, Callable[[Any], Any], Callable[[Any], Any]]] = [
        (shaping, CostToGoShaping, VecCostToGoShaping),
        (
            agent in RESIDUAL_LAWS,
            partial(ResidualEOWrapper, scale=residual_scale, law=RESIDUAL_LAWS.get(agent, "eo")),
            partial(VecResidualEO, scale=residual_scale, law=RESIDUAL_LAWS.get(agent, "eo")),
        ),
        (features, ObservationFeatures, VecObservationFeatures),
    ]
    return [(single, vec) for on, single, vec in steps if on]


def make_vec_env(
    env_id: str,
    agent: str = "plain",
    n_envs: int = 8,
    seed: int | None = 0,
    scenario: str = "random",
    residual_scale: float = 0.25,
    shaping: bool = False,
    vec_env: str = "batched",
    features: bool = False,
) -> Any:
    """The training VecEnv, seeded (env ``i`` with ``seed + i``): ``VecMonitor`` episode
    statistics of the true -J, then the cost-to-go shaping if asked, then the residual-on-EO
    action for the residual agent, then the observation features if asked
    (``policies.features``). ``vec_env="batched"`` (default) steps the ``n_envs`` envs
    as one array (``BatchedVecEnv`` with ``VecCostToGoShaping`` / ``VecResidualEO``);
    ``"dummy"`` / ``"subproc"`` run ``make_env`` single envs in SB3's ``DummyVecEnv`` /
    ``SubprocVecEnv``. The batched and the dummy VecEnv give the same episodes for the same
    seed (tested); ``subproc`` runs the dummy's single envs in worker processes."""
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv, VecMonitor

    if vec_env not in VEC_KINDS:
        raise ValueError(f"vec_env must be one of {list(VEC_KINDS)}, got {vec_env!r}")
    if not isinstance(n_envs, (int, np.integer)) or n_envs < 1:
        raise ValueError(f"n_envs must be an integer >= 1, got {n_envs!r}")
    if agent not in AGENTS:
        raise ValueError(f"unknown agent {agent!r}; choose from {list(AGENTS)}")
    venv: VecEnv
    if vec_env == "batched":
        from train.vec_env import BatchedVecEnv

        venv = VecMonitor(BatchedVecEnv(env_id, int(n_envs), scenario=scenario))
        for _, vec in _wrapper_stack(agent, residual_scale, shaping, features):
            venv = vec(venv)
    else:
        fns: list[Callable[[], gym.Env]] = [
            partial(make_env, env_id, agent, scenario, residual_scale, shaping, features)
        ] * int(n_envs)
        if vec_env == "subproc":  # spawned workers import the package through make_env
            venv = SubprocVecEnv(fns, start_method="spawn")
        else:
            venv = DummyVecEnv(fns)
    venv.seed(seed)
    return venv


def _git_commit() -> str:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            cwd=Path(__file__).resolve().parent,
            timeout=5,
        )
        return out.stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def _median_cost(policy: Any, vec: gym.vector.VectorEnv, seed: int) -> float:
    """Median J of one episode per env of the batch ``vec``, env i seeded ``seed + i`` (the
    single env's episodes of those seeds)."""
    return float(np.median([m["cost"] for m in run_batch(vec, policy, seed)]))


def _batch(env_id: str, n: int, scenario: str) -> gym.vector.VectorEnv:
    return gym.make_vec(
        env_id, num_envs=n, vectorization_mode="vector_entry_point", scenario=scenario
    )


def final_evaluation(
    run_dir: str | Path, episodes: int = FINAL_EPISODES, finished: bool = True
) -> dict[str, Any]:
    """Score a run's best checkpoint, EO and OSA on fixed seeds of both scenarios.

    The episodes of seeds ``FINAL_SEED .. FINAL_SEED + episodes - 1`` (run as one batch of
    the native batched env: the single env's episodes of those seeds), disjoint from the seeds
    that selected the checkpoint (so the number is not a selection maximum); writes and returns
    ``final_eval.json`` (the numbers the tests reproduce for a shipped agent), with the
    package version and git commit that produced them.
    """
    run_dir = Path(run_dir)
    config = json.loads((run_dir / "config.json").read_text())
    env_id = config["env_id"]
    final: dict[str, Any] = {}
    for scen in ("paper", "random"):
        vec = _batch(env_id, episodes, scen)
        agent_policy = TrainedAgent(run_dir, "best", vec.unwrapped, finished=finished)
        final[scen] = {
            "seeds": [FINAL_SEED, FINAL_SEED + episodes - 1],
            "median_cost": _median_cost(agent_policy, vec, FINAL_SEED),
            "eo_median_cost": _median_cost(make_policy("eo", vec), vec, FINAL_SEED),
            "osa_median_cost": _median_cost(make_policy("osa", vec), vec, FINAL_SEED),
        }
        vec.close()
    final["version"] = vision_guidance_env.__version__
    final["git_commit"] = _git_commit()
    atomic_write_text(run_dir / "final_eval.json", json.dumps(final, indent=2))
    return final


def whole_rollouts(hp: dict[str, Any]) -> int:
    """The env-steps PPO trains for ``n_timesteps``: rounded up to whole rollouts of
    ``n_envs`` x ``n_steps`` (PPO collects whole rollouts; its progress bar then ends at the
    total it shows)."""
    rollout = int(hp.get("n_envs", 1)) * int(hp.get("n_steps", 2048))
    return -(-int(hp["n_timesteps"]) // rollout) * rollout


def check_hyperparams(hp: dict[str, Any]) -> None:
    """The numeric hyperparameters' ranges (``train`` checks them before it builds anything).

    Raises:
        ValueError: naming the hyperparameter, its value and its range.
    """
    for key, least in (
        ("n_timesteps", 1), ("n_envs", 1), ("eval_freq", 1), ("eval_episodes", 1),
        ("final_episodes", 1), ("n_steps", 1), ("batch_size", 2), ("n_epochs", 1),
        ("sde_sample_freq", -1), ("checkpoint_freq", 1),
    ):  # fmt: skip
        if key not in hp and key not in ("n_timesteps", "n_envs", "eval_freq", "eval_episodes"):
            continue
        value = hp.get(key, 1)
        if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < least:
            raise ValueError(f"hyperparameter {key} must be an integer >= {least}, got {value!r}")
    for key, low, high, low_open in (
        ("learning_rate", 0.0, math.inf, True),
        ("gamma", 0.0, 1.0, True),
        ("gae_lambda", 0.0, 1.0, False),
        ("clip_range", 0.0, math.inf, True),
        ("ent_coef", 0.0, math.inf, False),
        ("vf_coef", 0.0, math.inf, False),
        ("max_grad_norm", 0.0, math.inf, True),
        ("clip_reward", 0.0, math.inf, True),
        ("residual_scale", 0.0, math.inf, True),
    ):
        if key not in hp and key not in ("learning_rate", "gamma", "gae_lambda", "clip_range"):
            continue
        value = hp.get(key, high if math.isfinite(high) else 1.0)
        ok = isinstance(value, (int, float, np.number)) and not isinstance(value, bool)
        ok = ok and (low < value if low_open else low <= value) and value <= high
        if not ok:
            bound = "(" if low_open else "["
            raise ValueError(
                f"hyperparameter {key} must be a number in {bound}{low}, {high}], got {value!r}"
            )
    for key, allowed in (
        ("scenario", ("paper", "random")), ("vec_env", VEC_KINDS),
        ("policy", ("MlpPolicy",)),
    ):  # fmt: skip
        if key in hp and hp[key] not in allowed:
            raise ValueError(
                f"hyperparameter {key} must be one of {list(allowed)}, got {hp[key]!r}"
            )
    for key in ("normalize", "shaping", "features", "use_sde"):
        if key in hp and not isinstance(hp[key], bool):
            raise ValueError(f"hyperparameter {key} must be true or false, got {hp[key]!r}")
    if "policy_kwargs" in hp and not isinstance(hp["policy_kwargs"], dict):
        raise ValueError(
            f"hyperparameter policy_kwargs must be a mapping, got {hp['policy_kwargs']!r}"
        )


CHECKPOINT = "checkpoint.pkl"
"""A run's checkpoint while it trains (``write_checkpoint``); removed when the run ends."""
CHECKPOINT_SHARE = 20
"""The default ``checkpoint_freq``: a twentieth of the budget (a resume redoes at most 5 % of
it, or one rollout when a rollout is more)."""


def checkpoint_every(hp: dict[str, Any]) -> int:
    """Env-steps between two checkpoints: ``checkpoint_freq`` (default: the budget over
    ``CHECKPOINT_SHARE``) rounded down to whole rollouts of ``n_envs`` x ``n_steps``, at
    least one rollout (checkpoints are taken between rollouts)."""
    rollout = int(hp.get("n_envs", 1)) * int(hp.get("n_steps", 2048))
    freq = int(hp.get("checkpoint_freq", whole_rollouts(hp) // CHECKPOINT_SHARE))
    return max(rollout, freq // rollout * rollout)


def _rebuild_vec_wrapper(cls: type[Any], state: dict[str, Any]) -> Any:
    """A ``VecEnvWrapper`` of class ``cls`` from its instance dict (``_StatePickler``)."""
    obj = object.__new__(cls)
    obj.__dict__.update(state)
    obj.class_attributes = dict(inspect.getmembers(cls))
    return obj


class _StatePickler(pickle.Pickler):
    """Pickles a VecEnv chain whole: a ``VecEnvWrapper`` by its full instance dict (its
    ``class_attributes``, a dict of class members, do not pickle and are rebuilt), so
    ``VecNormalize`` keeps its running return and the wrapped env that its own pickling
    drops; ``VecMonitor`` its episodes in progress; the batched env its state and RNGs."""

    def reducer_override(self, obj: Any) -> Any:
        from stable_baselines3.common.vec_env import VecEnvWrapper

        if isinstance(obj, VecEnvWrapper):
            state = {k: v for k, v in vars(obj).items() if k != "class_attributes"}
            return _rebuild_vec_wrapper, (type(obj), state)
        return NotImplemented


def _dumps(obj: Any) -> bytes:
    buf = io.BytesIO()
    _StatePickler(buf, protocol=pickle.HIGHEST_PROTOCOL).dump(obj)
    return buf.getvalue()


def write_checkpoint(path: Path, header: dict[str, Any], state: dict[str, Any]) -> None:
    """Write a checkpoint, whole or not at all: a pickle of ``{"header": header, "state":
    bytes}``; the header (JSON-like: the step counter, the budget) reads without building
    anything, the state is the pickle of ``state`` by ``_StatePickler``."""
    blob = {"header": header, "state": _dumps(state)}
    with atomic_open(path, "wb") as fh:
        pickle.dump(blob, fh, protocol=pickle.HIGHEST_PROTOCOL)


def read_checkpoint(path: Path, state: bool = True) -> dict[str, Any]:
    """A checkpoint's header, with its unpickled state under ``"state"`` if asked.

    Raises:
        ValueError: the file is not a checkpoint written by ``write_checkpoint``.
    """
    try:
        with open(path, "rb") as fh:
            blob = pickle.load(fh)
        header = dict(blob["header"])
        if state:
            header["state"] = pickle.loads(blob["state"])
    except (OSError, pickle.UnpicklingError, EOFError, KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"{path} is not a readable training checkpoint ({exc})") from None
    return header


def random_states(model: Any) -> dict[str, Any]:
    """Every random state PPO's training draws from outside its VecEnv: torch's (the
    actions), numpy's (SB3's minibatch permutation), Python's, and with ``use_sde`` the
    exploration noise drawn at a rollout's start."""
    import torch

    states: dict[str, Any] = {
        "torch": torch.get_rng_state(),
        "numpy": np.random.get_state(),  # noqa: NPY002 - SB3 draws from the legacy global RNG
        "random": random.getstate(),
    }
    if model.use_sde:
        dist = model.policy.action_dist
        states["sde"] = {k: getattr(dist, k) for k in ("exploration_mat", "exploration_matrices")}
    return states


def restore_random_states(model: Any, states: dict[str, Any]) -> None:
    """Set the random states ``random_states`` took."""
    import torch

    torch.set_rng_state(states["torch"])
    np.random.set_state(states["numpy"])  # noqa: NPY002 - SB3's legacy global RNG
    random.setstate(states["random"])
    for key, value in states.get("sde", {}).items():
        setattr(model.policy.action_dist, key, value)


def resume_problem(run_dir: Path, hp: dict[str, Any], resume: bool) -> str | None:
    """Why ``train`` with ``resume`` cannot write ``run_dir`` with the hyperparameters
    ``hp`` (``None`` when it can): a resume needs an unfinished run of the same settings
    with a checkpoint; a new run is refused where an unfinished one waits for ``--resume``."""
    checkpoint = run_dir / CHECKPOINT
    meta = run_dir / "meta.json"
    if not resume:
        if checkpoint.is_file() and not meta.is_file():
            step = read_checkpoint(checkpoint, state=False)
            return (
                f"{run_dir} holds an unfinished run (its checkpoint is at env-step "
                f"{step['timesteps']:,} of {step['total']:,}); pass --resume to continue it, "
                "or choose another --out or --seed"
            )
        return None
    if meta.is_file():
        try:
            done = f"{int(json.loads(meta.read_text())['timesteps']):,} env-steps"
        except (OSError, ValueError, KeyError, TypeError):
            done = "its meta.json written"
        return f"{run_dir} holds a finished run ({done}): nothing to resume"
    if hp.get("vec_env") == "subproc":
        return (
            "vec_env=subproc runs keep no checkpoint (their envs live in worker processes): "
            "--resume needs vec_env batched or dummy"
        )
    if not checkpoint.is_file():
        return f"{run_dir} has no checkpoint ({CHECKPOINT}) to resume; start it without --resume"
    try:
        config = json.loads((run_dir / "config.json").read_text())
    except (OSError, ValueError) as exc:
        return f"{run_dir / 'config.json'}: not readable ({exc}); the run cannot be resumed"
    before = config.get("hyperparams", {})
    now = json.loads(json.dumps(hp))  # as config.json holds them (tuples as lists)
    for key in sorted(set(before) | set(now)):
        if before.get(key) != now.get(key):
            return (
                f"--resume continues the run as it was set up: hyperparameter {key} is "
                f"{before.get(key)!r} in {run_dir / 'config.json'}, {now.get(key)!r} here"
            )
    return None


def resumable(run_dir: str | Path) -> bool:
    """Whether ``run_dir`` holds an unfinished run with a checkpoint (``train(...,
    resume=True)`` continues it)."""
    run_dir = Path(run_dir)
    return (run_dir / CHECKPOINT).is_file() and not (run_dir / "meta.json").is_file()


def train(
    env_id: str,
    agent: str = "plain",
    seed: int = 0,
    hyperparams: dict[str, Any] | None = None,
    out_dir: str | Path = "runs",
    progress_bar: bool = True,
    resume: bool = False,
) -> Path:
    """Train one PPO agent; returns its run folder. See the module docstring for its contents.

    Every ``checkpoint_every(hp)`` env-steps, between two rollouts, the run writes
    ``checkpoint.pkl`` (atomically): the model with its optimizer state, the whole training
    VecEnv (``VecNormalize`` statistics, the episodes in progress, the envs' RNGs), the last
    observation, the step counter, the best checkpoint so far, the learning curve and the
    global random states. ``resume=True`` continues an unfinished run from it to the same
    end as the run that was not interrupted (the same parameters and learning curve, bit for
    bit: tested). ``vec_env="subproc"`` runs write no checkpoint.

    Raises:
        ValueError: a bad setting, or a run folder that cannot be written (``resume_problem``:
            an unfinished run without ``resume``; with it, a finished run, no checkpoint or
            other settings).
    """
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecEnv, VecNormalize

    torch.set_num_threads(1)  # the default of 2 threads ran 10x slower on a busy 2-core box
    hp = dict(hyperparams or load_hyperparams(env_id, agent))
    if env_id not in vision_guidance_env.ENV_IDS:
        raise ValueError(
            f"unknown env id {env_id!r}; choose from {list(vision_guidance_env.ENV_IDS)}"
        )
    check_hyperparams(hp)
    run_dir = run_folder(out_dir, env_id, agent, seed)
    problem = resume_problem(run_dir, hp, resume)
    if problem:
        raise ValueError(problem)

    scenario, scale = hp.get("scenario", "random"), float(hp.get("residual_scale", 0.25))
    shaping = bool(hp.get("shaping", False))
    if shaping and float(hp["gamma"]) != 1.0:
        raise ValueError(
            "shaping=True needs gamma=1 (the shaping term is undiscounted), "
            f"got gamma={hp['gamma']}"
        )
    venv: VecEnv
    checkpoint = read_checkpoint(run_dir / CHECKPOINT)["state"] if resume else None
    if checkpoint is not None:  # the VecEnv as it was, the model with its last observation
        venv = checkpoint["venv"]
        model = PPO.load(io.BytesIO(checkpoint["model"]), device="cpu")
        model.set_env(venv, force_reset=False)
        model.tensorboard_log = str(run_dir / "tb")
    else:
        venv = make_vec_env(
            env_id, agent, int(hp["n_envs"]), seed, scenario, scale, shaping,
            hp.get("vec_env", "batched"), bool(hp.get("features", False)),
        )  # fmt: skip
        if hp.get("normalize", True):
            venv = VecNormalize(
                venv,
                norm_obs=True,
                norm_reward=True,
                clip_reward=float(hp.get("clip_reward", 1e5)),
                gamma=hp["gamma"],
            )
        ppo_kwargs = {k: v for k, v in hp.items() if k in PPO_KEYS}
        model = PPO(
            hp.get("policy", "MlpPolicy"),
            venv,
            seed=seed,
            device="cpu",
            verbose=0,
            tensorboard_log=str(run_dir / "tb"),
            **ppo_kwargs,
        )

    eval_vec = _batch(env_id, int(hp["eval_episodes"]), scenario)  # seeds EVAL_SEED + i
    # everything is built: only now the run folder (a bad setting leaves no half folder)
    run_dir.mkdir(parents=True, exist_ok=True)
    # a run into the folder of an earlier one: its marks go (the new run writes its own)
    stale_files = (FAILED_MARK, "meta.json") if resume else (FAILED_MARK, "meta.json", CHECKPOINT)
    for stale in stale_files:  # a new run never continues an earlier run's checkpoint
        (run_dir / stale).unlink(missing_ok=True)
    try:
        return _train_in(
            run_dir, env_id, agent, seed, hp, venv, model, eval_vec, progress_bar, checkpoint
        )
    except BaseException as exc:  # mark the folder of a run that did not finish, then re-raise
        atomic_write_text(
            run_dir / FAILED_MARK,
            f"{type(exc).__name__}: {' '.join(str(exc).split())}\n"
            "(this run did not finish: its checkpoints are not a trained agent)\n",
        )
        raise


def _train_in(
    run_dir: Path, env_id: str, agent: str, seed: int, hp: dict[str, Any], venv: Any,
    model: Any, eval_vec: Any, progress_bar: bool, checkpoint: dict[str, Any] | None,
) -> Path:  # fmt: skip
    """The part of ``train`` that writes into the run folder; ``checkpoint``: the state of
    ``checkpoint.pkl`` to continue from (``None``: a new run)."""
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecNormalize

    config = {"env_id": env_id, "algo": "ppo", "agent": agent, "seed": seed, "hyperparams": hp}
    command = " ".join(sys.argv) + "\n"
    if checkpoint is None:
        atomic_write_text(run_dir / "config.json", json.dumps(config, indent=2))
        import yaml

        atomic_write_text(run_dir / "config.yml", yaml.safe_dump(config, sort_keys=False))
        atomic_write_text(run_dir / "command.txt", command)
        baselines = {
            name: _median_cost(make_policy(name, eval_vec), eval_vec, EVAL_SEED)
            for name in ("eo", "osa")
        }
        curve: list[list[Any]] = [["timesteps", "median_cost", "eo_median_cost", "osa_median_cost"]]
    else:  # the resumed run's command below the first; the curve and the best as they were
        atomic_write_text(run_dir / "command.txt", (run_dir / "command.txt").read_text() + command)
        baselines, curve = checkpoint["baselines"], checkpoint["curve"]
    curve_path = run_dir / "evaluations.csv"
    best_names = ["best_model.zip"] + (
        ["best_vecnormalize.pkl"] if isinstance(venv, VecNormalize) else []
    )
    total = whole_rollouts(hp)
    every = checkpoint_every(hp)
    keeps_checkpoints = hp.get("vec_env", "batched") != "subproc"

    def write_curve() -> None:  # the whole file each time, whole or not at all
        with atomic_open(curve_path, "w", newline="") as fh:
            csv.writer(fh).writerows(curve)

    write_curve()
    t0 = time.perf_counter()
    wall_before = 0.0 if checkpoint is None else float(checkpoint["wall_time_s"])
    resumes: list[int] = [] if checkpoint is None else [*checkpoint["resumes"], model.num_timesteps]

    class EvalAgainstLaws(BaseCallback):
        """Every ``eval_freq`` env steps: median J on fixed seeds; keep the best checkpoint.
        Every ``checkpoint_every(hp)`` env-steps, at the start of a rollout (the model
        updated, the VecEnv between two steps): the run's ``checkpoint.pkl``."""

        def __init__(self) -> None:
            super().__init__()
            self.best = np.inf
            self.next_eval = int(hp["eval_freq"])
            self.next_checkpoint = every
            self.best_files: dict[str, bytes] = {}  # the best checkpoint's files so far
            self.restore: dict[str, Any] | None = None  # random states of a resumed run

        def _on_step(self) -> bool:
            if self.num_timesteps >= self.next_eval:
                self.next_eval += int(hp["eval_freq"])
                self.evaluate()
            return True

        def _on_rollout_start(self) -> None:
            if self.restore is not None:  # a resumed run: the random states of its checkpoint
                restore_random_states(model, self.restore)
                self.restore = None
            elif keeps_checkpoints and self.num_timesteps >= self.next_checkpoint:
                self.next_checkpoint = (self.num_timesteps // every + 1) * every
                self.checkpoint()

        def checkpoint(self) -> None:
            model_bytes = io.BytesIO()
            model.save(model_bytes)  # with the optimizer, the last observation, the counter
            state = {
                "model": model_bytes.getvalue(),
                "venv": venv,
                "random": random_states(model),
                "callback": {
                    "best": self.best,
                    "next_eval": self.next_eval,
                    "next_checkpoint": self.next_checkpoint,
                },
                "best_files": self.best_files,
                "baselines": baselines,
                "curve": curve,
                "wall_time_s": wall_before + time.perf_counter() - t0,
                "resumes": resumes,
            }
            header = {"timesteps": int(model.num_timesteps), "total": total}
            write_checkpoint(run_dir / CHECKPOINT, header, state)

        def evaluate(self) -> None:
            atomic_save(run_dir / "final_model.zip", model.save)
            if isinstance(venv, VecNormalize):
                atomic_save(run_dir / "final_vecnormalize.pkl", lambda tmp: venv.save(str(tmp)))
            agent_now = TrainedAgent(run_dir, "final", eval_vec.unwrapped, finished=False)
            cost = _median_cost(agent_now, eval_vec, EVAL_SEED)
            self.logger.record("eval/median_cost", cost)
            curve.append([model.num_timesteps, cost, baselines["eo"], baselines["osa"]])
            write_curve()
            if cost < self.best:
                self.best = cost
                atomic_save(run_dir / "best_model.zip", model.save)
                if isinstance(venv, VecNormalize):
                    atomic_save(run_dir / "best_vecnormalize.pkl", lambda tmp: venv.save(str(tmp)))
                if keeps_checkpoints:
                    self.best_files = {name: (run_dir / name).read_bytes() for name in best_names}

    callback = EvalAgainstLaws()
    if checkpoint is not None:
        for name, value in checkpoint["callback"].items():
            setattr(callback, name, value)
        callback.best_files = checkpoint["best_files"]
        for name in best_names:  # the best files of the checkpoint (not of the redone steps)
            if name in callback.best_files:
                with atomic_open(run_dir / name, "wb") as fh:
                    fh.write(callback.best_files[name])
            else:
                (run_dir / name).unlink(missing_ok=True)
        callback.restore = checkpoint["random"]
    remaining = total - int(model.num_timesteps)
    if remaining > 0:
        model.learn(
            total_timesteps=remaining if checkpoint is not None else total,
            callback=callback,
            progress_bar=progress_bar,
            reset_num_timesteps=checkpoint is None,
        )
    else:  # resumed after learning ended (in the final evaluation): the logger, the callback
        model._setup_learn(0, callback, reset_num_timesteps=False)
        restore_random_states(model, callback.restore or random_states(model))
    if keeps_checkpoints:  # learning done: a kill in the final evaluation redoes none of it
        callback.checkpoint()
    callback.evaluate()
    wall = wall_before + time.perf_counter() - t0
    final_evaluation(run_dir, int(hp.get("final_episodes", FINAL_EPISODES)), finished=False)
    meta = {
        "version": vision_guidance_env.__version__,
        "git_commit": _git_commit(),
        "machine": f"{platform.machine()}, Python {platform.python_version()}",
        "wall_time_s": wall,
        "timesteps": int(model.num_timesteps),
        "best_eval_median_cost": callback.best,
        "resumed_from": resumes,
    }
    atomic_write_text(run_dir / "meta.json", json.dumps(meta, indent=2))
    (run_dir / CHECKPOINT).unlink(missing_ok=True)
    venv.close()
    eval_vec.close()
    return run_dir
