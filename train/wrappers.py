"""Training-only wrappers (the evaluation always scores the env's own reward, -J)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from vision_guidance_env import guidance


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
        base = env.unwrapped
        self._layout = base.layout
        self._mission = base.mission
        self._sx, self._sv = base.sx, base.sv
        self._mask = base.axis_mask.copy()
        self._vf = np.array([getattr(base, "u", 0.0), 0.0, 0.0])
        self._phi = 0.0

    def potential(self, obs: np.ndarray) -> float:
        """Phi(s) = -J*(estimate, velocity, time to go) of one observation (eq. 19)."""
        lay = self._layout
        o = np.asarray(obs, dtype=np.float64)
        vel = o[lay["velocity"]]
        T = o[lay["time_to_go"].start]
        if self._mission == "rendezvous":
            cost = guidance.lq_cost_to_go(o[lay["estimate"]], -vel, T, self._sx, self._sv)
        else:
            cost = guidance.lq_cost_to_go(
                o[lay["waypoint"]], self._vf - vel, T, self._sx, self._sv, self._mask
            )
        return -float(cost)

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
