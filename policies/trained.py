"""A trained Stable-Baselines3 agent as a policy on RAW env observations.

``TrainedAgent(run_dir)`` loads a run folder written by ``train.ppo.train``: the PPO model and
its ``VecNormalize`` statistics (loaded with SB3's own ``VecNormalize.load``; the observations
are normalised by ``VecNormalize.normalize_obs``), and, for the residual agent, the EO law it
adds its residual to. It then has the same ``predict()`` as the scripted laws, so one
evaluation harness scores both. Needs the ``train`` extra (stable-baselines3, torch).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

import vision_guidance_env
from policies.features import ObservationFeatures, observation_features
from policies.residual import RESIDUAL_LAWS, base_law, residual_action
from policies.scripted import ScriptedPolicy, mission_of
from policies.zoo import is_zoo_run, read_zoo_run

CHECKPOINTS = ("best", "final")

RUN_CONFIG_KEYS = ("env_id", "agent", "hyperparams")
"""The keys a run's ``config.json`` must have."""


class AgentFolderError(ValueError):
    """A run folder that cannot be loaded as an agent: the message is one line naming the file
    and what is wrong with it."""


FAILED_MARK = "failed.txt"
"""File a run folder gets when its training did not finish (the error's one line; written by
``train.ppo.train``)."""


def read_run_config(run_dir: str | Path, finished: bool = True) -> dict[str, Any]:
    """A run folder's ``config.json``, checked for the keys an agent needs; ``finished``: and
    that its training finished (``meta.json``, written last, and no ``failed.txt``).

    Raises:
        AgentFolderError: the file is missing, not JSON, or lacks a key; the run did not
            finish.
    """
    failed = Path(run_dir) / FAILED_MARK
    if failed.is_file():
        first = failed.read_text().splitlines()[:1] or ["?"]
        raise AgentFolderError(f"{run_dir}: its training did not finish ({failed}: {first[0]})")
    if finished and (Path(run_dir) / "config.json").is_file():
        if not (Path(run_dir) / "meta.json").is_file():
            raise AgentFolderError(
                f"{run_dir}: its training did not finish (no meta.json, which a run writes last)"
            )
    path = Path(run_dir) / "config.json"
    try:
        config = json.loads(path.read_text())
    except FileNotFoundError:
        raise AgentFolderError(f"no trained run in {str(run_dir)!r}: {path} missing") from None
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise AgentFolderError(f"{path}: not a readable JSON file ({exc})") from None
    missing = (
        list(RUN_CONFIG_KEYS)
        if not isinstance(config, dict)
        else [k for k in RUN_CONFIG_KEYS if k not in config]
    )
    if not missing and not (isinstance(config["env_id"], str) and isinstance(config["agent"], str)):
        raise AgentFolderError(f"{path}: env_id and agent must be strings")
    if missing or not isinstance(config.get("hyperparams"), dict):
        raise AgentFolderError(
            f"{path}: not a run's config (missing {missing or ['hyperparams as a mapping']}; "
            f"a run's config has {list(RUN_CONFIG_KEYS)})"
        )
    if config["agent"] not in ("plain", *RESIDUAL_LAWS):
        raise AgentFolderError(
            f"{path}: agent must be one of {['plain', *RESIDUAL_LAWS]}, got {config['agent']!r}"
        )
    return config


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return f"{type(exc).__name__}: {text[:200]}"


def _stats_env(env: gym.Env, features: bool) -> gym.Env:
    """The env of the spaces the saved statistics were taken on (features or raw)."""
    return ObservationFeatures(env) if features else env


class TrainedAgent:
    """A trained PPO agent with SB3's ``predict()`` on RAW env observations.

    Applies the observation features if the agent was trained on them (``features`` in its
    hyperparameters, ``policies.features``), then the saved observation normalisation, and,
    for the residual agent, adds the residual to the EO action.

    Args:
        run_dir: a run folder written by ``train.ppo.train``.
        checkpoint: ``"best"`` (the best evaluation) or ``"final"``.
        finished: refuse a run whose training did not finish (``read_run_config``); the
            training's own evaluations load its checkpoints with ``False``.
        env: the env the agent acts in (a vision-guidance env, batched env or mission); the
            observation layout and the residual agent's EO take their static parameters from
            it (default: the env id's default config, the training config).

    Raises:
        FileNotFoundError: the folder has no model of that checkpoint.
        AgentFolderError: ``config.json``, the model or the normalisation statistics cannot
            be read, or the model's observation space is not its env's (one line naming the
            file).
        TypeError: ``env`` is not a vision-guidance env, batched env or mission.
    """

    def __init__(
        self,
        run_dir: str | Path,
        checkpoint: str = "best",
        env: gym.Env | Any = None,
        finished: bool = True,
    ) -> None:
        try:
            from stable_baselines3 import PPO
            from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize
        except ImportError as exc:
            raise ImportError(
                f"a trained agent needs the train extra ({exc.name} is not installed): "
                'pip install "torch==2.13.0" "vision-guidance[train]"'
            ) from None

        import torch

        # one thread in inference as in training: a step's tiny network ran 30x slower with
        # torch's default threads on a busy 2-core machine (125 against 4.3 us a step)
        torch.set_num_threads(1)
        if checkpoint not in CHECKPOINTS:
            raise ValueError(f"checkpoint must be one of {list(CHECKPOINTS)}, got {checkpoint!r}")
        run_dir = Path(run_dir)
        self.config: dict[str, Any]
        stats: Path | None
        if is_zoo_run(run_dir):  # an rl-baselines3-zoo run folder (policies.zoo)
            zoo = read_zoo_run(run_dir, checkpoint)
            self.config, model_path, stats = zoo.config, zoo.model, zoo.stats
        else:
            model_path = run_dir / f"{checkpoint}_model.zip"
            stats = run_dir / f"{checkpoint}_vecnormalize.pkl"
            self.config = read_run_config(run_dir, finished)
        if not model_path.is_file():
            raise FileNotFoundError(f"no trained run in {str(run_dir)!r}: {model_path} missing")
        env_id = self.config["env_id"]
        try:
            vision_guidance_env.mission_class(env_id)
        except ValueError as exc:
            raise AgentFolderError(f"{run_dir / 'config.json'}: {exc}") from None
        try:
            self.model = PPO.load(model_path, device="cpu")
        except Exception as exc:  # noqa: BLE001 - any failure to load is a corrupt file
            raise AgentFolderError(
                f"{model_path}: not a loadable SB3 PPO model ({_one_line(exc)})"
            ) from None
        # the observation features the agent was trained on (policies.features), if any
        self.features = bool(self.config["hyperparams"].get("features", False))
        raw = gym.make(env_id)
        expected = _stats_env(raw, self.features)
        if self.model.observation_space != expected.observation_space:
            raise AgentFolderError(
                f"{model_path}: the model's observation space {self.model.observation_space} "
                f"is not its env's {expected.observation_space} ({env_id}, features="
                f"{self.features})"
            )
        self.normalizer: VecNormalize | None = None
        if self.config["hyperparams"].get("normalize", True) and not (stats and stats.is_file()):
            raise AgentFolderError(
                f"{stats} missing: the agent was trained with normalize=True (its network "
                "expects normalised observations)"
            )
        if stats is not None and stats.exists():
            # SB3 attaches the statistics to a VecEnv of the same spaces; only its
            # observation normalisation is used (no statistics update, no reward scaling)
            venv = DummyVecEnv([lambda: expected])
            try:
                self.normalizer = VecNormalize.load(str(stats), venv)
            except Exception as exc:  # noqa: BLE001 - any failure to load is a corrupt file
                raise AgentFolderError(
                    f"{stats}: not a VecNormalize file of this agent ({_one_line(exc)})"
                ) from None
            finally:
                venv.close()  # only the statistics are used
            self.normalizer.training = False
            self.normalizer.norm_reward = False
        self.agent: str = self.config["agent"]
        scale = self.config["hyperparams"].get("residual_scale", 0.25)
        if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not scale > 0:
            raise AgentFolderError(
                f"{run_dir / 'config.json'}: residual_scale must be a number > 0, got {scale!r}"
            )
        self.residual_scale = float(scale)
        self.name = f"ppo-{self.agent}"
        self.eo: ScriptedPolicy | None = None  # the residual's base law
        # the static parameters of the env it is evaluated in (a_max, sx, the layout, ...),
        # by default the mission's default config (the training config)
        mission = (
            mission_of(env) if env is not None else vision_guidance_env.mission_class(env_id)()
        )
        if mission.spaces()[0] != raw.observation_space:
            raise AgentFolderError(
                f"{run_dir}: trained on {env_id}, whose observation space is not that of the "
                f"{mission.name} env it is asked to act in"
            )
        self.layout = mission.layout
        if self.agent in RESIDUAL_LAWS:
            self.eo = base_law(self.agent, mission)

    @classmethod
    def from_model(
        cls,
        model: Any,
        normalizer: Any,
        agent: str,
        features: bool,
        residual_scale: float,
        env: gym.Env | Any,
    ) -> TrainedAgent:
        """The agent of an in-memory SB3 ``model`` and its ``VecNormalize`` (or ``None``),
        acting as a loaded run does: ``features``, then the observation normalisation (no
        statistics update), then, for a residual ``agent``, its base law (in ``env``'s static
        parameters) plus ``residual_scale`` times the network's action. For scoring a model
        during its training (``train.zoo.MedianCostCallback``)."""
        if agent not in ("plain", *RESIDUAL_LAWS):
            raise ValueError(f"agent must be one of {['plain', *RESIDUAL_LAWS]}, got {agent!r}")
        self = cls.__new__(cls)
        mission = mission_of(env)
        self.config = {
            "mission": mission.name,
            "agent": agent,
            "hyperparams": {"features": features, "residual_scale": residual_scale},
        }
        self.model, self.features, self.agent = model, bool(features), agent
        self.residual_scale, self.name = float(residual_scale), f"ppo-{agent}"
        self.layout = mission.layout
        self.normalizer = None
        if normalizer is not None:  # a copy that never updates its statistics
            import copy

            self.normalizer = copy.copy(normalizer)
            self.normalizer.training = False
            self.normalizer.norm_reward = False
        self.eo = base_law(agent, mission) if agent in RESIDUAL_LAWS else None
        return self

    def normalize(self, obs: NDArray[np.floating]) -> NDArray[np.float32]:
        """The network's input: the features if the agent was trained on them
        (``policies.features``), then the saved VecNormalize observation normalisation
        (``VecNormalize.normalize_obs``)."""
        if self.features:
            obs = observation_features(obs, self.layout)
        if self.normalizer is None:
            return np.asarray(obs, dtype=np.float32)
        return np.asarray(self.normalizer.normalize_obs(obs), dtype=np.float32)

    def predict(
        self,
        observation: NDArray[np.floating],
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[NDArray[np.float32], Any]:
        """SB3 ``predict`` on raw observations ``(n,)`` or ``(B, n)``; returns actions in
        [-1, 1] and ``state`` unchanged."""
        obs = np.asarray(observation, dtype=np.float32)
        action, _ = self.model.predict(self.normalize(obs), deterministic=deterministic)
        action = np.clip(action, -1.0, 1.0)
        if self.eo is not None:
            action = residual_action(self.eo.predict(obs)[0], action, self.residual_scale)
        return np.asarray(action, dtype=np.float32), state
