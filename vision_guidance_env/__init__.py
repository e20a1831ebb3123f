"""Gymnasium environments of monocular-vision UAV guidance (Watanabe, Johnson and Calise 2007).

Importing the package registers ``VisionGuidance/Rendezvous-v0`` (paper V.A) and
``VisionGuidance/ObstacleAvoidance-v0`` (paper V.B); ``register()`` is safe to call again.
"""

from __future__ import annotations

import gymnasium as gym

__version__ = "0.1.0"

ENV_IDS = {
    "VisionGuidance/Rendezvous-v0": "vision_guidance_env.envs.rendezvous:RendezvousEnv",
    "VisionGuidance/ObstacleAvoidance-v0": (
        "vision_guidance_env.envs.obstacle_avoidance:ObstacleAvoidanceEnv"
    ),
}


VECTOR_ENTRY_POINTS = {
    "VisionGuidance/Rendezvous-v0": "vision_guidance_env.envs.vector:RendezvousVectorEnv",
    "VisionGuidance/ObstacleAvoidance-v0": (
        "vision_guidance_env.envs.vector:ObstacleAvoidanceVectorEnv"
    ),
}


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

from vision_guidance_env.envs import (  # noqa: E402
    ObstacleAvoidanceEnv,
    RendezvousEnv,
    VisionGuidanceEnv,
)

__all__ = [
    "ENV_IDS",
    "VECTOR_ENTRY_POINTS",
    "ObstacleAvoidanceEnv",
    "RendezvousEnv",
    "VisionGuidanceEnv",
    "register",
]
