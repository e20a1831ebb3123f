"""Residual agent interface: a learned correction on top of the estimated optimal law."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from policies.scripted import ScriptedPolicy, make_policy

RESIDUAL_LAWS: dict[str, str] = {"residual": "eo", "residual-cc": "eo-cc"}
"""The law each residual agent kind adds its residual to: the paper's EO, or EO with the
chance-constrained collision cone (``eo-cc``; ours)."""

RESIDUAL_AGENTS: dict[str, str] = {law: agent for agent, law in RESIDUAL_LAWS.items()}
"""The residual agent kind of each base law (``RESIDUAL_LAWS`` read backwards)."""


def base_law(agent: str, env: Any) -> ScriptedPolicy:
    """The scripted law a residual agent of kind ``agent`` adds its residual to, for ``env``
    (an env, batched env or mission)."""
    if agent not in RESIDUAL_LAWS:
        raise ValueError(f"not a residual agent kind: {agent!r}; choose from {list(RESIDUAL_LAWS)}")
    return make_policy(RESIDUAL_LAWS[agent], env)


def residual_action(eo_action: NDArray, residual: NDArray, scale: float) -> NDArray[np.float32]:
    """clip(EO action + scale * clip(residual, -1, 1), -1, 1) in float32: the one formula the
    wrapper (training) and the trained agent (evaluation) both use."""
    res = np.clip(np.asarray(residual, dtype=np.float32), -1.0, 1.0)
    total = np.asarray(eo_action, dtype=np.float32) + np.float32(scale) * res
    return np.clip(total, -1.0, 1.0).astype(np.float32)


class ResidualEOWrapper(gym.ActionWrapper, gym.utils.RecordConstructorArgs):
    """Action = EO action + ``scale`` * residual, clipped to [-1, 1] (units of ``a_max``); EO,
    or the law ``law`` (``"eo-cc"`` for the ``residual-cc`` agent).

    The agent's action is a residual in [-1, 1]; the wrapper adds it, scaled by ``scale``, to
    the estimated optimal law's action computed from the latest observation (the same
    observation the agent sees, so the residual agent acts on the observation only). A zero
    residual reproduces EO exactly. ``info["eo_action"]`` and ``info["residual"]`` report the
    two parts of each step.

    Args:
        env: a vision-guidance env.
        scale: size of the largest residual in units of ``a_max`` (default 0.25).
        law: the scripted law the residual is added to (default ``"eo"``).
    """

    def __init__(self, env: gym.Env, scale: float = 0.25, law: str = "eo") -> None:
        gym.utils.RecordConstructorArgs.__init__(self, scale=scale, law=law)
        gym.ActionWrapper.__init__(self, env)
        if not np.isfinite(scale) or scale <= 0.0:
            raise ValueError(f"residual scale must be a finite number > 0, got {scale!r}")
        self.scale = float(scale)
        self.law = law
        self.eo = make_policy(law, env)  # the base law (EO by default)
        shape = env.action_space.shape
        self.action_space = spaces.Box(-1.0, 1.0, shape=shape, dtype=np.float32)
        self._last_obs: NDArray[np.float32] | None = None
        self._eo_action: NDArray[np.float32] | None = None

    def reset(self, **kwargs: Any) -> tuple[NDArray[np.float32], dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        self._last_obs = obs
        return obs, info

    def action(self, action: NDArray[np.floating]) -> NDArray[np.float32]:
        if self._last_obs is None:
            raise RuntimeError("call reset() before step()")
        residual = np.asarray(action, dtype=np.float64)
        if not np.all(np.isfinite(residual)):
            raise ValueError(f"residual action must be finite, got {residual!r}")
        self._eo_action = self.eo.predict(self._last_obs)[0]
        return residual_action(self._eo_action, residual, self.scale)

    def step(
        self, action: NDArray[np.floating]
    ) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        """Step the env with the EO action plus the scaled residual; see the class docstring."""
        obs, reward, terminated, truncated, info = self.env.step(self.action(action))
        info["eo_action"] = self._eo_action
        info["residual"] = np.clip(np.asarray(action, dtype=np.float32), -1.0, 1.0)  # applied
        self._last_obs = obs
        return obs, float(reward), terminated, truncated, info
