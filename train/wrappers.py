"""Training-only wrappers (the evaluation always scores the env's own reward, -J): the
cost-to-go shaping for a single env and for a whole SB3 VecEnv, and the VecEnv form of the
residual-on-EO action (the single-env form is ``policies.residual.ResidualEOWrapper``)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env.base_vec_env import (
    VecEnv,
    VecEnvObs,
    VecEnvStepReturn,
    VecEnvWrapper,
)

from policies.features import feature_space, observation_features
from policies.problems import problem_of
from policies.residual import residual_action
from policies.scripted import make_policy, mission_of


class CostToGoShaping(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Potential-based shaping with the LQ cost to go of the EKF estimate (eq. 19).

    r' = r + Phi(s') - Phi(s), Phi(s) = -J*(X_hat, V, T) computed from the observation (the
    estimate, the vehicle velocity and the time to go; the waypoint in the obstacle mission),
    and Phi = 0 at the end of the episode. With no discount in the shaping term the shaped
    return is the true return minus Phi(s_0), a constant the policy cannot change, so the
    optimal policy is unchanged (Ng, Harada and Russell 1999); the dense signal tells the
    agent at every step how far from the terminal goal the estimate says it is.
    ``info["unshaped_reward"]`` keeps the env's reward.
    """

    def __init__(self, env: gym.Env) -> None:
        gym.utils.RecordConstructorArgs.__init__(self)
        gym.Wrapper.__init__(self, env)
        self._problem = problem_of(mission_of(env))
        self._phi = 0.0

    def potential(self, obs: np.ndarray) -> float:
        """Phi(s) = -J* of one observation (eq. 19): the mission's ``Problem.cost_to_go``."""
        return -float(self._problem.cost_to_go(np.asarray(obs, dtype=np.float64)))

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset the env and remember Phi(s_0)."""
        obs, info = self.env.reset(**kwargs)
        self._phi = self.potential(obs)
        return obs, info

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Step; the reward is r + Phi(s') - Phi(s) with Phi = 0 at the end."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        phi = 0.0 if terminated else self.potential(obs)
        info["unshaped_reward"] = reward
        shaped = float(reward) + phi - self._phi
        self._phi = phi
        return obs, shaped, terminated, truncated, info


def vec_mission(venv: VecEnv) -> Any:
    """The mission of a VecEnv of vision-guidance envs: the batch's own (``BatchedVecEnv``)
    or that of its first env (``DummyVecEnv``, ``SubprocVecEnv``)."""
    try:
        return mission_of(venv.unwrapped)
    except TypeError:
        return mission_of(venv.get_attr("unwrapped", indices=0)[0])


class VecCostToGoShaping(VecEnvWrapper):
    """``CostToGoShaping`` for a whole SB3 ``VecEnv`` (e.g. ``train.vec_env.BatchedVecEnv``):
    r' = r + Phi(s') - Phi(s) per env, Phi = -J* of the observation batch (one array call of the
    mission's ``Problem.cost_to_go``), Phi = 0 when an episode ends by termination (by truncation:
    Phi of ``terminal_observation``); after an episode, Phi(s) is that of the new episode's first
    observation. The same rewards as ``CostToGoShaping`` on each single env (tested); the env's
    reward is not copied into the infos (put a ``VecMonitor`` below this wrapper for the true
    returns).
    """

    def __init__(self, venv: VecEnv) -> None:
        super().__init__(venv)
        self._problem = problem_of(vec_mission(venv))
        self._phi = np.zeros(self.num_envs)

    def potential(self, obs: np.ndarray) -> np.ndarray:
        """Phi = -J* (eq. 19) of observations ``(N, n)``: shape ``(N,)``."""
        return -np.asarray(self._problem.cost_to_go(np.asarray(obs, dtype=np.float64)))

    def reset(self) -> VecEnvObs:
        """Reset and remember Phi of the first observations."""
        obs = self.venv.reset()
        self._phi = self.potential(np.asarray(obs))
        return obs

    def step_wait(self) -> VecEnvStepReturn:
        """Step; rewards r + Phi(s') - Phi(s) (float64)."""
        obs, reward, dones, infos = self.venv.step_wait()
        phi = self.potential(np.asarray(obs))  # a new episode's first obs where done
        after = phi.copy()
        for i in np.flatnonzero(dones):
            info = infos[i]
            truncated = info.get("TimeLimit.truncated", False)
            after[i] = self.potential(info["terminal_observation"][None])[0] if truncated else 0.0
        shaped = np.asarray(reward, dtype=np.float64) + after - self._phi
        self._phi = phi
        return obs, shaped, dones, infos


class VecResidualEO(VecEnvWrapper):
    """``policies.residual.ResidualEOWrapper`` for a whole SB3 ``VecEnv``: the action of env
    ``i`` is clip(EO(obs_i) + ``scale`` * clip(residual_i, -1, 1), -1, 1), EO computed for
    the batch of the latest observations in one array call (the observation the agent sees;
    after an episode, the new episode's first). The same actions as the single-env wrapper
    (tested); ``eo_action``/``residual`` are not copied into the infos.

    Args:
        venv: a VecEnv of a vision-guidance env.
        scale: size of the largest residual in units of ``a_max`` (default 0.25).
        law: the scripted law the residual is added to (default ``"eo"``; ``"eo-cc"`` for the
            ``residual-cc`` agent).
    """

    def __init__(self, venv: VecEnv, scale: float = 0.25, law: str = "eo") -> None:
        if not np.isfinite(scale) or scale <= 0.0:
            raise ValueError(f"residual scale must be a finite number > 0, got {scale!r}")
        shape = venv.action_space.shape
        super().__init__(venv, action_space=spaces.Box(-1.0, 1.0, shape=shape, dtype=np.float32))
        self.scale = float(scale)
        self.eo = make_policy(law, vec_mission(venv))  # the base law (EO by default)
        self._last_obs: np.ndarray | None = None

    def reset(self) -> VecEnvObs:
        """Reset and remember the observations EO acts on."""
        obs = self.venv.reset()
        self._last_obs = np.asarray(obs)
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        """EO of the latest observations plus the scaled residuals ``(N, n_act)``."""
        if self._last_obs is None:
            raise RuntimeError("call reset() before step()")
        residual = np.asarray(actions, dtype=np.float64)
        if not np.all(np.isfinite(residual)):
            raise ValueError(f"residual actions must be finite, got {residual!r}")
        eo = self.eo.predict(self._last_obs)[0]
        self.venv.step_async(residual_action(eo, residual, self.scale))

    def step_wait(self) -> VecEnvStepReturn:
        """Step; remember the new observations."""
        obs, reward, dones, infos = self.venv.step_wait()
        self._last_obs = np.asarray(obs)
        return obs, reward, dones, infos


class VecObservationFeatures(VecEnvWrapper):
    """``policies.features.ObservationFeatures`` for a whole SB3 ``VecEnv``: observations
    ``(N, n)`` -> features ``(N, m)``, the ``terminal_observation`` of the infos too."""

    def __init__(self, venv: VecEnv) -> None:
        self.layout = vec_mission(venv).layout
        super().__init__(venv, observation_space=feature_space(self.layout))

    def reset(self) -> VecEnvObs:
        """Reset; the features of the first observations."""
        return observation_features(np.asarray(self.venv.reset()), self.layout)

    def step_wait(self) -> VecEnvStepReturn:
        """Step; the features of the observations (and of the terminal observations)."""
        obs, reward, dones, infos = self.venv.step_wait()
        for i in np.flatnonzero(dones):
            final = infos[i].get("terminal_observation")
            if final is not None:
                infos[i]["terminal_observation"] = observation_features(final, self.layout)
        return observation_features(np.asarray(obs), self.layout), reward, dones, infos
