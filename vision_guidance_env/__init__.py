"""Gymnasium environments of monocular-vision UAV guidance (Watanabe, Johnson and Calise 2007).

Importing the package registers ``VisionGuidance/Rendezvous-v0`` (paper V.A),
``VisionGuidance/ObstacleAvoidance-v0`` (paper V.B) and ``VisionGuidance/MovingTarget-v0`` (a
target at an unknown constant velocity, the paper's general relative state);
``register()`` is safe to call again.
Each id is one mission object (``vision_guidance_env.missions``) with its single env and its
native batched env.
"""

from __future__ import annotations

import gymnasium as gym

from vision_guidance_env.envs import (
    ENVS,
    MovingTargetEnv,
    MovingTargetVectorEnv,
    ObstacleAvoidanceEnv,
    ObstacleAvoidanceVectorEnv,
    RendezvousEnv,
    RendezvousVectorEnv,
    Truth,
    VisionGuidanceEnv,
    VisionGuidanceVectorEnv,
)
from vision_guidance_env.missions import (
    Mission,
    MovingTarget,
    ObstacleAvoidance,
    Rendezvous,
)

__version__ = "0.1.0"

ENV_IDS = {env_id: f"{single.__module__}:{single.__name__}" for env_id, (single, _) in ENVS.items()}
"""Env id -> entry point of its single env (``vision_guidance_env.envs.ENVS``)."""

VECTOR_ENTRY_POINTS = {
    env_id: f"{vector.__module__}:{vector.__name__}" for env_id, (_, vector) in ENVS.items()
}
"""Env id -> entry point of its native batched env."""


def register() -> None:
    """Register the environment ids with gymnasium (idempotent).

    Each id has a native batched ``vector_entry_point``:
    ``gymnasium.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point")``.
    """
    for env_id, entry_point in ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(
                id=env_id,
                entry_point=entry_point,
                vector_entry_point=VECTOR_ENTRY_POINTS[env_id],
                disable_env_checker=False,
            )


register()


def mission_class(env_id: str) -> type[Mission]:
    """The mission class of a registered vision-guidance env id (ours or one registered with
    ``gymnasium.register``; the ``"module:"`` prefix is allowed).

    Raises:
        ValueError: the id is not registered, or not a vision-guidance env.
    """
    key = env_id.split(":", 1)[-1]
    try:
        entry_point = gym.spec(key).entry_point
    except gym.error.Error:
        raise ValueError(f"unknown env id {env_id!r}; ours are {list(ENV_IDS)}") from None
    env_class = _load(entry_point) if isinstance(entry_point, str) else entry_point
    if not (isinstance(env_class, type) and issubclass(env_class, VisionGuidanceEnv)):
        raise ValueError(f"env id {env_id!r} is not a vision-guidance env ({entry_point!r})")
    return env_class.mission_class


def _load(entry_point: str) -> object:
    import importlib

    module, _, name = entry_point.partition(":")
    return getattr(importlib.import_module(module), name)


__all__ = [
    "ENVS",
    "ENV_IDS",
    "VECTOR_ENTRY_POINTS",
    "Mission",
    "MovingTarget",
    "MovingTargetEnv",
    "MovingTargetVectorEnv",
    "ObstacleAvoidance",
    "ObstacleAvoidanceEnv",
    "ObstacleAvoidanceVectorEnv",
    "Rendezvous",
    "RendezvousEnv",
    "RendezvousVectorEnv",
    "Truth",
    "VisionGuidanceEnv",
    "VisionGuidanceVectorEnv",
    "mission_class",
    "register",
]
