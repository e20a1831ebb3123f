"""The evaluation's per-episode metrics: their table headers (``METRICS``), the metrics every
episode has (``episode_metrics``) and each mission's own, registered by mission name in
``MISSION_METRICS`` (a function of the mission and the episode's last ``info``)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from vision_guidance_env.missions.base import Mission

METRICS: dict[str, str] = {
    "miss_distance": "miss [ft]",
    "terminal_cost": "J_t",
    "control_cost": "J_c",
    "safety_cost": "J_s",
    "cost": "J",
    "cost_paper": "J_t+J_c",
    "min_obstacle_distance": "min obstacle dist [ft]",
    "final_estimation_error": "final est. error [ft]",
    "final_velocity_error": "final vel. error [ft/s]",
    "decision_us": "decision [us/step]",
    "nees_time_avg": "time-avg NEES",
    "nees_in_band": "NEES in 95 % band",
}
"""Per-episode metrics and their table headers."""

VIOLATION_HEADER = "violation rate [Wilson 95 %] (per obstacle)"


def _obstacle_avoidance(mission: Any, final: dict[str, Any]) -> dict[str, float]:
    """J_s, J_t + J_c (eq. 42), the closest approach [ft] and the violations (of d_min [ft]),
    in all and per obstacle."""
    return {
        "safety_cost": float(final["safety_cost"]),
        "cost_paper": float(final["terminal_cost"]) + float(final["control_cost"]),  # eq. 42
        "min_obstacle_distance": float(np.min(final["min_obstacle_distance"])),
        "violation": int(bool(final["safety_violation"])),
        **{
            f"violation_point{i}": int(d < mission.d_min)  # each obstacle's own violation
            for i, d in enumerate(np.asarray(final["min_obstacle_distance"]).reshape(-1))
        },
    }


def _moving_target(mission: Any, final: dict[str, Any]) -> dict[str, float]:
    """|V_hat - V| at t_f [ft/s], the mean over the points."""
    error = np.asarray(final["velocity_estimation_error_norm"], dtype=float)
    return {"final_velocity_error": float(np.mean(error))}


MISSION_METRICS: dict[str, Callable[[Any, dict[str, Any]], dict[str, float]]] = {
    "obstacle_avoidance": _obstacle_avoidance,
    "moving_target": _moving_target,
}
"""Mission name -> its own per-episode metrics (none for a mission without an entry)."""


def episode_metrics(
    final: dict[str, Any], seed: int, total_reward: float, steps: int, mission: Mission
) -> dict[str, float]:
    """Metrics of one finished episode from its last ``info`` (single env, or one env's slice
    of a batched env's info); the mission's own are added (``MISSION_METRICS``)."""
    err = np.asarray(final["estimation_error_norm"], dtype=float)
    err = err[np.isfinite(err)]  # NaN while a point is undetected
    metrics = {
        "seed": int(seed),
        "return": float(total_reward),
        "miss_distance": float(final["miss_distance"]),
        "terminal_cost": float(final["terminal_cost"]),
        "control_cost": float(final["control_cost"]),
        "cost": float(final["cost"]),
        "final_estimation_error": float(np.mean(err)) if err.size else float("nan"),
        "steps": int(steps),
    }
    own = MISSION_METRICS.get(mission.name)
    if own is not None:
        metrics.update(own(mission, final))
    return metrics


NEES_BAND_3 = (0.2157952826238, 9.348403604496)
"""The 95 % band of one 3-dof NEES value: the chi-square(3) 2.5 % and 97.5 % quantiles
(``consistency.chi2_quantile`` gives them to 1e-3; these are the exact values, tested against
mpmath)."""
