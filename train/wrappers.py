"""Training-only wrappers (the evaluation always scores the env's own reward, -J)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from policies.scripted import mission_of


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
        self._mission = mission_of(env)
        self._phi = 0.0

    def potential(self, obs: np.ndarray) -> float:
        """Phi(s) = -J* of one observation (eq. 19): the mission's ``cost_to_go``."""
        return -float(self._mission.cost_to_go(np.asarray(obs, dtype=np.float64)))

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
