"""The mission environments."""

from vision_guidance_env.envs.base import VisionGuidanceEnv
from vision_guidance_env.envs.obstacle_avoidance import ObstacleAvoidanceEnv
from vision_guidance_env.envs.rendezvous import RendezvousEnv

__all__ = ["ObstacleAvoidanceEnv", "RendezvousEnv", "VisionGuidanceEnv"]
