"""The envs: ``single.VisionGuidanceEnv`` (one episode, Python floats) and
``vector.VisionGuidanceVectorEnv`` (a batch, arrays), each run by its mission
(``mission_class``, ``vision_guidance_env.missions``); and the registered envs, one pair per
mission, made by ``mission_envs`` below (the registration: one line per mission)."""

from __future__ import annotations

from vision_guidance_env.envs.single import Truth, VisionGuidanceEnv
from vision_guidance_env.envs.vector import VisionGuidanceVectorEnv
from vision_guidance_env.missions import Mission, MovingTarget, ObstacleAvoidance, Rendezvous

ENVS: dict[str, tuple[type[VisionGuidanceEnv], type[VisionGuidanceVectorEnv]]] = {}
"""Env id -> its single and its batched env class (``mission_envs``), in registration order."""


def mission_envs(
    env_id: str, mission: type[Mission]
) -> tuple[type[VisionGuidanceEnv], type[VisionGuidanceVectorEnv]]:
    """The single and the batched env of ``mission``, recorded under ``env_id`` in ``ENVS``
    (``vision_guidance_env.register`` registers them with gymnasium).

    The classes are named ``<Mission>Env`` and ``<Mission>VectorEnv`` and live in this module
    (assign them to those names here, so they pickle); the single env's docstring is the
    mission's (its Gymnasium-style description: the docs' mission pages are written from it).
    """
    name = mission.__name__
    single = type(
        f"{name}Env",
        (VisionGuidanceEnv,),
        {"mission_class": mission, "__doc__": mission.__doc__, "__module__": __name__},
    )
    vector = type(
        f"{name}VectorEnv",
        (VisionGuidanceVectorEnv,),
        {
            "mission_class": mission,
            "__doc__": f"Batched ``{name}Env`` (same config keys, observation and reward).",
            "__module__": __name__,
        },
    )
    ENVS[env_id] = (single, vector)
    return single, vector


RendezvousEnv, RendezvousVectorEnv = mission_envs("VisionGuidance/Rendezvous-v0", Rendezvous)
ObstacleAvoidanceEnv, ObstacleAvoidanceVectorEnv = mission_envs(
    "VisionGuidance/ObstacleAvoidance-v0", ObstacleAvoidance
)
MovingTargetEnv, MovingTargetVectorEnv = mission_envs(
    "VisionGuidance/MovingTarget-v0", MovingTarget
)

__all__ = [
    "ENVS",
    "MovingTargetEnv",
    "MovingTargetVectorEnv",
    "ObstacleAvoidanceEnv",
    "ObstacleAvoidanceVectorEnv",
    "RendezvousEnv",
    "RendezvousVectorEnv",
    "Truth",
    "VisionGuidanceEnv",
    "VisionGuidanceVectorEnv",
    "mission_envs",
]
