"""The laws' problem of each mission (``base.Problem``: the terminal problem an observation
poses, the goal and its cost to go, the perfect-information bound), one file per mission,
registered in ``PROBLEMS`` by the mission's name. A mission without an entry cannot be planned
on by the laws (its envs still run)."""

from __future__ import annotations

from policies.problems.base import Problem, TerminalProblem
from policies.problems.moving_target import MovingTargetProblem
from policies.problems.obstacle_avoidance import ObstacleAvoidanceProblem
from policies.problems.rendezvous import RendezvousProblem
from vision_guidance_env.missions.base import Mission

PROBLEMS: dict[str, type[Problem]] = {
    "rendezvous": RendezvousProblem,
    "obstacle_avoidance": ObstacleAvoidanceProblem,
    "moving_target": MovingTargetProblem,
}
"""Mission name (``Mission.name``) -> its problem class."""


def problem_of(mission: Mission) -> Problem:
    """The laws' problem of ``mission`` (a new one per call: it caches per mission object):
    the registered problem of its class's name, or of the nearest base class that has one.

    Raises:
        ValueError: no problem is registered for the mission, naming the ones that are.
    """
    model = None
    for cls in type(mission).__mro__:  # a mission's subclass has its parent's problem
        model = PROBLEMS.get(getattr(cls, "name", ""))
        if model is not None:
            break
    if model is None:
        raise ValueError(
            f"no laws' problem for the {mission.name!r} mission (policies.problems.PROBLEMS "
            f"has {list(PROBLEMS)})"
        )
    return model(mission)


__all__ = [
    "PROBLEMS",
    "MovingTargetProblem",
    "ObstacleAvoidanceProblem",
    "Problem",
    "RendezvousProblem",
    "TerminalProblem",
    "problem_of",
]
