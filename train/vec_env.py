"""Stable-Baselines3 ``VecEnv`` over the native batched env (the array twin of the envs).

``BatchedVecEnv(env_id, num_envs, **config)`` runs ``num_envs`` episodes of a vision-guidance
env as one array step (``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")``)
and speaks SB3's VecEnv protocol, so PPO, ``VecNormalize``, ``VecMonitor`` and the other
``VecEnvWrapper`` s use it as they use a ``DummyVecEnv`` of single envs:

- ``reset()`` returns the observations ``(N, n)`` only (``reset_infos`` are empty dicts, also
  after an autoreset); ``step_wait()`` returns ``(obs, rewards, dones, infos)`` with
  ``infos`` a list of ``N`` dicts; an env whose episode ended is reset in the same step, its
  last observation in ``infos[i]["terminal_observation"]``, with
  ``infos[i]["TimeLimit.truncated"]`` and the episode's totals as the single env reports
  them at its end: ``cost``, ``terminal_cost``, ``control_cost``, ``safety_cost``,
  ``miss_distance``, ``estimation_error_norm`` and the mission's end entries (the obstacles'
  ``min_obstacle_distance`` and ``safety_violation``, the moving target's velocity error).
  The single env's per-step entries (``time``, ``nees``, ``estimation_error``, ``measured``,
  ``detected``, ``accel``, ``action_clipped``, ``reward_terms``, the mission's per-step
  diagnostics) are not computed in the batch, and the infos of the other steps are empty.
  Rewards are float64.
- Seeding is SB3's and gymnasium's rule: ``seed(s)`` then ``reset()`` seeds env ``i`` with
  ``s + i``; a reset without a seed continues each env's stream; after its first episode
  env ``i`` goes on with its own stream, as a single env that is reset without a seed.
  Env ``i`` therefore runs exactly the episodes of ``DummyVecEnv`` 's env ``i`` (tested, noise
  included).
- ``get_attr(name)`` reads the batch's attribute (``mission``, ``config``, ``layout``,
  ``controlled_axes``, ...: one value shared by every env, repeated per index);
  ``env_method("truth", indices=...)`` gives each env's true state; ``set_attr`` is refused
  (the envs share one configuration: make a new batch); there is no rendering (make a single
  env to render).

Use it through ``train.ppo.make_vec_env`` (with the shaping and residual wrappers of
``train.wrappers``) or directly: ``VecNormalize(VecMonitor(BatchedVecEnv(...)))``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import (
    VecEnv,
    VecEnvIndices,
    VecEnvObs,
    VecEnvStepReturn,
)

import vision_guidance_env
from vision_guidance_env.envs.vector import VisionGuidanceVectorEnv


class BatchedVecEnv(VecEnv):
    """SB3 ``VecEnv`` of ``num_envs`` envs of ``env_id`` stepped as one array; see the module
    docstring.

    Args:
        env_id: a registered vision-guidance id (e.g. ``"VisionGuidance/Rendezvous-v0"``).
        num_envs: the number of envs N >= 1.
        **config: the env's config keys (as for ``gymnasium.make``).
    """

    def __init__(self, env_id: str, num_envs: int, **config: Any) -> None:
        if env_id not in vision_guidance_env.ENV_IDS:
            raise ValueError(
                f"unknown env id {env_id!r}; choose from {list(vision_guidance_env.ENV_IDS)}"
            )
        if "autoreset_mode" in config:
            raise ValueError("BatchedVecEnv resets an env on the step it ends (SB3's rule)")
        vec = gym.make_vec(
            env_id,
            num_envs=num_envs,
            vectorization_mode="vector_entry_point",
            autoreset_mode=AutoresetMode.SAME_STEP,
            **config,
        )
        native = vec.unwrapped
        assert isinstance(native, VisionGuidanceVectorEnv)
        self.native: VisionGuidanceVectorEnv = native
        self.env_id = env_id
        self.mission = native.mission
        self._actions: np.ndarray | None = None
        super().__init__(int(num_envs), native.single_observation_space, native.single_action_space)

    # ----------------------------------------------------------------------------------------
    def reset(self) -> VecEnvObs:
        """Reset every env with the seeds set by ``seed()`` (then forgotten) or, without,
        continue each env's stream; returns the observations ``(N, n)``."""
        seeds = list(self._seeds)
        obs, _ = self.native.reset(seed=None if all(s is None for s in seeds) else seeds)
        self._reset_seeds()
        self._reset_options()
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        """Remember the actions ``(N, n_act)`` of the next ``step_wait``."""
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        """One array step of every env; see the module docstring for the returned infos."""
        if self._actions is None:
            raise RuntimeError("call step_async() before step_wait()")
        obs, reward, terminated, truncated, info = self.native.step(self._actions)
        self._actions = None
        dones = terminated | truncated
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if dones.any():
            final_obs, final_info = info["final_obs"], info["final_info"]
            entries = [(k, v) for k, v in final_info.items() if not k.startswith("_")]
            for i in np.flatnonzero(dones):
                end = {k: _item(v[i]) for k, v in entries}
                end["terminal_observation"] = final_obs[i]
                end["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
                infos[i] = end
        return obs, np.asarray(reward, dtype=np.float64), dones, infos

    def close(self) -> None:
        """Release the batch."""
        self.native.close()

    # ----------------------------------------------------------------------------------------
    def _indices(self, indices: VecEnvIndices) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        if isinstance(indices, (int, np.integer)):
            return [int(indices)]
        return [int(i) for i in indices]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """The batch's attribute ``attr_name`` (shared by every env), once per index."""
        idx = self._indices(indices)
        if attr_name == "render_mode":
            return [None] * len(idx)
        if attr_name.startswith("_") or not hasattr(self.native, attr_name):
            raise AttributeError(f"the batched env has no public attribute {attr_name!r}")
        value = getattr(self.native, attr_name)
        return [value] * len(idx)

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Refused: the envs of a batch share one configuration (make a new batch)."""
        raise AttributeError(
            f"cannot set {attr_name!r}: the envs of a batch share one configuration; "
            "make a new BatchedVecEnv with the config you need"
        )

    def env_method(
        self,
        method_name: str,
        *method_args: Any,
        indices: VecEnvIndices = None,
        **method_kwargs: Any,
    ) -> list[Any]:
        """``"truth"``: each env's true state (``Truth``); other methods are not per env."""
        if method_name != "truth":
            raise AttributeError(
                f"the batched env has no per-env method {method_name!r}; available: ['truth']"
            )
        return [self.native.truth(i) for i in self._indices(indices)]

    def env_is_wrapped(
        self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None
    ) -> list[bool]:
        """No env of the batch is wrapped by a gymnasium wrapper (use VecEnv wrappers)."""
        return [False] * len(self._indices(indices))

    def get_images(self) -> Sequence[np.ndarray | None]:
        """Not available: the batch does not render (make a single env to render)."""
        raise NotImplementedError("the batched env does not render; make a single env to render")


def _item(value: Any) -> Any:
    """A per-env entry as the single env reports it: a 0-d value as a Python scalar."""
    if isinstance(value, np.ndarray) and value.ndim > 0:
        return value
    return value.item() if isinstance(value, np.generic | np.ndarray) else value
