"""rl-baselines3-zoo: our hyperparameters in zoo keys, the checkpoint selection as a zoo
callback, and our run folders exported in zoo's layout.

- ``zoo_hyperparams(env_id, agent)`` is ``train/hyperparams/ppo.yml``'s block for the agent in
  zoo keys: the cost-to-go shaping, the residual-on-EO action and the observation features as
  ``env_wrapper`` entries (in ``train.ppo``'s order), ``normalize`` with its reward clip,
  ``env_kwargs`` with the training scenario and ``callback`` with ``MedianCostCallback``.
  ``python -m train.zoo hyperparams`` writes ``train/hyperparams/zoo/ppo.yml`` (residual
  agents) and ``ppo_plain.yml`` (plain agents) from it; a test checks that the shipped files
  are what it writes, so ``ppo.yml`` stays the one definition.
- ``MedianCostCallback`` is the selection ``vision-guidance train`` does: every ``eval_freq``
  env steps, the median J of the current agent on ``episodes`` fixed seeds (10000..) of the
  native batched env, the best checkpoint kept as ``median_best_model.zip`` and
  ``median_best_vecnormalize.pkl`` in the zoo run folder, the curve in ``median_evaluations.csv``.
- ``export_run(run_dir, log_folder)`` writes a run of ``vision-guidance train`` (a shipped
  agent) as a zoo run folder, which ``python -m rl_zoo3.enjoy`` runs.

Zoo runs are read back as agents by ``policies.zoo`` (``--policy ppo:logs/ppo/<Env>_1``).
Needs the ``zoo`` extra (``pip install "vision-guidance[zoo]"``) to train or enjoy with zoo;
this module itself needs only the ``train`` extra.
"""

from __future__ import annotations

import argparse
import csv
import json
import shutil
import sys
from pathlib import Path
from typing import Any

import numpy as np

try:
    from stable_baselines3.common.callbacks import BaseCallback
except ImportError:  # the train extra is missing: one line for the command, an error on import
    if __name__ == "__main__":
        raise SystemExit(
            'error: python -m train.zoo needs the train extra: pip install "torch==2.13.0" '
            '"vision-guidance[train]" (rl_zoo3.train and enjoy: "vision-guidance[zoo]")'
        ) from None
    raise

import vision_guidance_env
from policies.residual import RESIDUAL_AGENTS, RESIDUAL_LAWS
from policies.zoo import (
    FEATURES_WRAPPER,
    MEDIAN_BEST_MODEL,
    MEDIAN_BEST_STATS,
    RESIDUAL_WRAPPER,
    SHAPING_WRAPPER,
    params_folder,
)
from train.files import atomic_open, atomic_save, atomic_write_text

ZOO_DIR = Path(__file__).resolve().parent / "hyperparams" / "zoo"
ZOO_FILES = {"ppo.yml": "residual", "ppo_plain.yml": "plain"}
"""The zoo-format files (in ``train/hyperparams/zoo/``) and the agent of each."""

ZOO_PASSED = (
    "n_timesteps", "n_envs", "policy", "n_steps", "batch_size", "n_epochs", "gamma",
    "gae_lambda", "learning_rate", "clip_range", "ent_coef", "vf_coef", "max_grad_norm",
    "policy_kwargs", "use_sde", "sde_sample_freq",
)  # fmt: skip
"""Keys of our blocks that zoo reads as they are."""

CALLBACK = "train.zoo.MedianCostCallback"


def zoo_hyperparams(env_id: str, agent: str) -> dict[str, Any]:
    """``ppo.yml``'s resolved block for ``env_id`` and ``agent`` in zoo keys (``zoo_keys``)."""
    from train.ppo import load_hyperparams

    return zoo_keys(load_hyperparams(env_id, agent), agent)


def zoo_keys(hp: dict[str, Any], agent: str, training: bool = True) -> dict[str, Any]:
    """A resolved hyperparameter block of ours (``ppo.yml``'s, or a run's ``config.json``)
    for ``agent`` in zoo keys (see the module docstring). Keys with no zoo meaning
    (``final_episodes``; ``vec_env``: zoo runs single envs in its VecEnv) are dropped;
    ``training=False`` (an exported agent, to act) drops the training-only shaping and the
    callback too, so that ``rl_zoo3.enjoy`` reports the env's own return, -J."""
    out = {k: hp[k] for k in ZOO_PASSED if k in hp}
    out["n_timesteps"] = float(out["n_timesteps"])
    if hp.get("normalize", True):
        out["normalize"] = {
            "norm_obs": True, "norm_reward": True, "clip_reward": float(hp.get("clip_reward", 1e5))
        }  # fmt: skip
    out["env_kwargs"] = {"scenario": hp.get("scenario", "random")}
    wrappers: list[Any] = []
    if training and hp.get("shaping", False):
        wrappers.append(SHAPING_WRAPPER)
    if agent in RESIDUAL_LAWS:
        scale = float(hp.get("residual_scale", 0.25))
        wrappers.append({RESIDUAL_WRAPPER: {"scale": scale, "law": RESIDUAL_LAWS[agent]}})
    if hp.get("features", False):
        wrappers.append(FEATURES_WRAPPER)
    if wrappers:
        out["env_wrapper"] = wrappers
    if training:
        out["callback"] = [
            {CALLBACK: {"eval_freq": int(hp["eval_freq"]), "episodes": int(hp["eval_episodes"])}}
        ]
    return out


def zoo_file_text(agent: str) -> str:
    """The zoo-format hyperparameter file of ``agent`` for every env (the text
    ``python -m train.zoo hyperparams`` writes)."""
    import yaml

    table = {env_id: zoo_hyperparams(env_id, agent) for env_id in vision_guidance_env.ENV_IDS}
    head = (
        f"# PPO hyperparameters of the {agent} agents in rl-baselines3-zoo's format, written by\n"
        "# `python -m train.zoo hyperparams` from train/hyperparams/ppo.yml (do not edit: edit\n"
        "# ppo.yml and rerun it; a test checks this file). Train with\n"
        "#   python -m rl_zoo3.train --algo ppo --env VisionGuidance/Rendezvous-v0 \\\n"
        "#     --gym-packages vision_guidance_env -conf train/hyperparams/zoo/"
        f"{'ppo.yml' if agent == 'residual' else 'ppo_plain.yml'} \\\n"
        "#     --eval-freq -1 --num-threads 1\n"
    )
    return head + yaml.safe_dump(table, sort_keys=False, default_flow_style=None)


def _monitor_dir(venv: Any) -> Path | None:
    """The folder of the first env's Monitor file (zoo's run folder), or ``None``."""
    envs = getattr(venv, "envs", None)
    while envs is None and hasattr(venv, "venv"):
        venv = venv.venv
        envs = getattr(venv, "envs", None)
    if not envs:
        return None
    env = envs[0]
    while env is not None:
        writer = getattr(env, "results_writer", None)
        if writer is not None:
            return Path(writer.file_handler.name).parent
        env = getattr(env, "env", None)
    return None


class MedianCostCallback(BaseCallback):
    """Every ``eval_freq`` env steps, the median J of the current agent on ``episodes``
    episodes of seeds ``seed ..`` (the native batched env, in the training env's config); the best
    kept as ``median_best_model.zip`` + ``median_best_vecnormalize.pkl`` in ``save_path``
    (default: zoo's run folder, found from the first env's Monitor file), each evaluation in
    ``median_evaluations.csv``.

    The agent is scored as ``policies.trained.TrainedAgent`` scores it: the features and the
    residual's base law from the training env's wrappers, the observation normalisation of
    the training ``VecNormalize``.
    """

    def __init__(
        self,
        eval_freq: int = 100_000,
        episodes: int = 100,
        seed: int = 10_000,
        save_path: str | None = None,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        if eval_freq < 1 or episodes < 1:
            raise ValueError(
                f"eval_freq and episodes must be at least 1, got {eval_freq} and {episodes}"
            )
        self.eval_freq, self.episodes, self.seed = int(eval_freq), int(episodes), int(seed)
        self.save_path = Path(save_path) if save_path else None
        self.best = np.inf
        self.next_eval = self.eval_freq
        self.ended = False
        self.curve: list[list[Any]] = [["timesteps", "median_cost"]]

    def _init_callback(self) -> None:
        import gymnasium as gym

        from policies.features import ObservationFeatures
        from policies.residual import ResidualEOWrapper

        venv = self.training_env
        if self.save_path is None:
            self.save_path = _monitor_dir(venv)
        if self.save_path is None:
            raise ValueError(
                "MedianCostCallback: no Monitor file to find the run folder from; pass save_path"
            )
        spec = venv.get_attr("spec")[0]
        self.env_id = spec.id.split(":")[-1]
        self.features = bool(venv.env_is_wrapped(ObservationFeatures)[0])
        self.residual = bool(venv.env_is_wrapped(ResidualEOWrapper)[0])
        self.scale = float(venv.get_attr("scale")[0]) if self.residual else 0.25
        self.law = str(venv.get_attr("law")[0]) if self.residual else "eo"
        # the training env's whole config (zoo's env_kwargs or --env-kwargs, e.g. sigma)
        self.config = dict(venv.get_attr("mission")[0].config)
        self.eval_vec = gym.make_vec(
            self.env_id, num_envs=self.episodes, vectorization_mode="vector_entry_point",
            **self.config,
        )  # fmt: skip

    def _on_step(self) -> bool:
        if self.num_timesteps >= self.next_eval:
            self.next_eval += self.eval_freq
            self.evaluate()
        return True

    def _on_training_end(self) -> None:  # the last model, once (zoo calls this twice)
        if not self.ended:
            self.ended = True
            self.evaluate()

    def evaluate(self) -> float:
        """Score the current agent, keep it if it is the best so far; its median J."""
        from stable_baselines3.common.vec_env import VecNormalize

        from policies.trained import TrainedAgent
        from train.evaluate import run_batch

        assert self.save_path is not None
        normalizer = self.model.get_vec_normalize_env()
        agent = TrainedAgent.from_model(
            self.model, normalizer, RESIDUAL_AGENTS[self.law] if self.residual else "plain",
            self.features, self.scale, self.eval_vec,
        )  # fmt: skip
        cost = float(np.median([m["cost"] for m in run_batch(self.eval_vec, agent, self.seed)]))
        self.logger.record("eval/median_cost", cost)
        self.curve.append([self.num_timesteps, cost])
        with atomic_open(self.save_path / "median_evaluations.csv", "w", newline="") as fh:
            csv.writer(fh).writerows(self.curve)
        if cost < self.best:
            self.best = cost
            atomic_save(self.save_path / MEDIAN_BEST_MODEL, self.model.save)
            if isinstance(normalizer, VecNormalize):
                stats = self.save_path / MEDIAN_BEST_STATS
                atomic_save(stats, lambda tmp: normalizer.save(str(tmp)))
        return cost


def export_run(run_dir: str | Path, log_folder: str | Path, exp_id: int = 1) -> Path:
    """Write a run of ``vision-guidance train`` as zoo run ``log_folder/ppo/<Env>_<exp_id>``:
    its best checkpoint as the model ``<Env>.zip``, its statistics as ``vecnormalize.pkl``,
    and ``config.yml`` / ``args.yml`` in zoo's keys (its wrappers, normalisation, env_kwargs),
    so that ``python -m rl_zoo3.enjoy --algo ppo --env ID --gym-packages vision_guidance_env
    -f LOG_FOLDER --exp-id EXP_ID`` runs it. Returns the folder.

    Raises:
        ValueError: not a finished run, or the zoo folder exists already.
    """
    import yaml

    from policies.trained import read_run_config

    run_dir = Path(run_dir)
    config = read_run_config(run_dir)
    env_id, agent = config["env_id"], config["agent"]
    name = env_id.replace("/", "-")
    folder = Path(log_folder) / "ppo" / f"{name}_{exp_id}"
    if folder.exists():
        raise ValueError(f"{folder} exists already: choose another --exp-id or folder")
    hp = zoo_keys(config["hyperparams"], agent, training=False)  # the run's own values
    args = {
        "algo": "ppo", "env": env_id, "seed": config.get("seed"), "env_kwargs": hp["env_kwargs"],
        "gym_packages": ["vision_guidance_env"], "exported_from": str(run_dir),
    }  # fmt: skip
    params = folder / name
    tmp = folder.with_name(folder.name + ".partial")
    shutil.rmtree(tmp, ignore_errors=True)
    try:
        (tmp / name).mkdir(parents=True)
        shutil.copyfile(run_dir / "best_model.zip", tmp / f"{name}.zip")
        if (run_dir / "best_vecnormalize.pkl").is_file():
            shutil.copyfile(run_dir / "best_vecnormalize.pkl", tmp / name / "vecnormalize.pkl")
        atomic_write_text(tmp / name / "config.yml", yaml.safe_dump(hp, sort_keys=True))
        atomic_write_text(tmp / name / "args.yml", yaml.safe_dump(args, sort_keys=True))
        atomic_write_text(tmp / "exported.json", json.dumps({"from": str(run_dir)}, indent=2))
        tmp.rename(folder)  # the folder appears whole or not at all
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    assert params_folder(folder) == params
    return folder


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m train.zoo")
    sub = parser.add_subparsers(dest="command", required=True)
    hy = sub.add_parser("hyperparams", help="write train/hyperparams/zoo/*.yml from ppo.yml")
    hy.add_argument("--out", default=str(ZOO_DIR))
    ex = sub.add_parser("export", help="a run folder of vision-guidance train as a zoo run")
    ex.add_argument("run", help="the run folder (e.g. agents/Rendezvous-v0/ppo-residual_seed2)")
    ex.add_argument("--out", default="logs", help="zoo's log folder (-f of rl_zoo3.enjoy)")
    ex.add_argument("--exp-id", type=int, default=1)
    args = parser.parse_args(argv)
    if args.command == "hyperparams":
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        for filename, agent in ZOO_FILES.items():
            atomic_write_text(out / filename, zoo_file_text(agent))
            print(out / filename)
        return 0
    try:
        print(export_run(args.run, args.out, args.exp_id))
    except (ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
