"""The envs: ``single.VisionGuidanceEnv`` (one episode, Python floats) and
``vector.VisionGuidanceVectorEnv`` (a batch, arrays). The mission envs are these with their
mission; they live in the mission files and are re-exported here on first use (the mission
files import this package, so it cannot import them eagerly)."""

from typing import Any

from vision_guidance_env.envs.single import Truth, VisionGuidanceEnv
from vision_guidance_env.envs.vector import VisionGuidanceVectorEnv

_MISSION_ENVS = {
    "RendezvousEnv": "rendezvous",
    "RendezvousVectorEnv": "rendezvous",
    "ObstacleAvoidanceEnv": "obstacle_avoidance",
    "ObstacleAvoidanceVectorEnv": "obstacle_avoidance",
}


def __getattr__(name: str) -> Any:
    if name in _MISSION_ENVS:
        import importlib

        module = importlib.import_module(f"vision_guidance_env.missions.{_MISSION_ENVS[name]}")
        return getattr(module, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["Truth", "VisionGuidanceEnv", "VisionGuidanceVectorEnv", *_MISSION_ENVS]
