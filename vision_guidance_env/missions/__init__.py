"""The missions: one object per mission, read by the single env, the batched env and the
policies (see ``base.Mission``). Each mission's envs are made and registered in
``vision_guidance_env.envs``; a mission imports nothing from there."""

from vision_guidance_env.missions.base import (
    COMMON_CONFIG,
    Mission,
    Scenario,
    initial_estimate,
)
from vision_guidance_env.missions.moving_target import MovingTarget
from vision_guidance_env.missions.obstacle_avoidance import ObstacleAvoidance
from vision_guidance_env.missions.rendezvous import Rendezvous

__all__ = [
    "COMMON_CONFIG",
    "Mission",
    "MovingTarget",
    "ObstacleAvoidance",
    "Rendezvous",
    "Scenario",
    "initial_estimate",
]
