"""Scenario constants of the paper's two missions and the random distributions RL trains on.

Units: ft, s. Positions are inertial; the vehicle starts at the origin in every scenario.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

# Paper V.A: rendezvous with a stationary target.
PAPER_RENDEZVOUS_TARGET = np.array([100.0, 20.0, 20.0])  # [ft]
PAPER_RENDEZVOUS_VELOCITY = np.array([10.0, 2.0, 0.0])  # V_v(0) [ft/s]
STRAIGHT_IN_VELOCITY = np.array([10.0, 2.0, 2.0])  # variant: V_v(0) points at the target [ft/s]
PAPER_RENDEZVOUS_TF = 20.0  # t_f [s]
PAPER_RENDEZVOUS_ESTIMATE_ERROR = np.array([-20.0, -20.0, -20.0])  # X_hat_0 - X(0) [ft]

# Paper V.B: waypoint tracking with vision-based obstacle avoidance.
PAPER_WAYPOINT = np.array([100.0, 20.0, 20.0])  # X_wp [ft]
PAPER_OBSTACLES = np.array([[30.0, 6.0, 6.0], [60.0, 20.0, 15.0]])  # X_obs [ft]
PAPER_OBSTACLE_VELOCITY = np.array([10.0, 2.0, 2.0])  # V_v(0) [ft/s]
PAPER_OBSTACLE_ESTIMATE_SCALE = 1.5  # X_hat = 1.5 X at first sight (+50 %)

# Random distributions (scenario="random").
RANDOM_TARGET_LOW = np.array([70.0, -30.0, -30.0])  # [ft]
RANDOM_TARGET_HIGH = np.array([130.0, 30.0, 30.0])  # [ft]
RANDOM_VELOCITY_LOW = np.array([8.0, -3.0, -3.0])  # [ft/s]
RANDOM_VELOCITY_HIGH = np.array([12.0, 3.0, 3.0])  # [ft/s]
RANDOM_WAYPOINT_LATERAL = 30.0  # waypoint Y, Z ~ U(-30, 30) [ft]
RANDOM_OBSTACLE_FRACTIONS = ((0.25, 0.40), (0.55, 0.75))  # along the initial path to X_wp
RANDOM_OBSTACLE_LATERAL_STD = 4.0  # Y, Z offset from the path ~ N(0, 4^2) [ft]
RANDOM_VELOCITY_JITTER = 1.0  # V_v(0) Y, Z offset ~ U(-1, 1) from the waypoint line [ft/s]
RANDOM_MIN_DEPTH_FRACTION = 0.25  # initial estimate depth >= 25 % of the true depth


@dataclass(frozen=True)
class Scenario:
    """Initial truth of one episode.

    Attributes:
        vehicle_velocity: V_v(0), shape ``(3,)`` [ft/s]; the vehicle starts at the origin.
        points: true inertial positions of the tracked points (the target, or the obstacles),
            shape ``(N, 3)`` [ft].
        waypoint: X_wp for the obstacle mission, shape ``(3,)`` [ft], else ``None``.
        estimate_rule: how an estimate is initialised when a point is first seen:
            ``"offset"`` X_hat = X + ``estimate_offset``; ``"scale"`` X_hat = scale X (a pure
            range error); ``"gaussian"`` X_hat = X + N(0, P0).
        estimate_offset: the ``"offset"`` rule's error, shape ``(3,)`` [ft].
        estimate_scale: the ``"scale"`` rule's factor.
    """

    vehicle_velocity: Array
    points: Array
    waypoint: Array | None = None
    estimate_rule: str = "gaussian"
    estimate_offset: Array | None = None
    estimate_scale: float = 1.0


def rendezvous_scenario(
    kind: str, rng: np.random.Generator, initial_velocity: Array | None
) -> Scenario:
    """Paper V.A geometry (``kind="paper"``) or a draw from the random distribution.

    Random: target ~ U([70, -30, -30], [130, 30, 30]) ft, V_v(0) ~ U([8, -3, -3], [12, 3, 3])
    ft/s, initial estimate X + N(0, P0).
    """
    if kind == "paper":
        velocity = PAPER_RENDEZVOUS_VELOCITY if initial_velocity is None else initial_velocity
        return Scenario(
            vehicle_velocity=np.array(velocity, dtype=float),
            points=PAPER_RENDEZVOUS_TARGET[None, :].copy(),
            estimate_rule="offset",
            estimate_offset=PAPER_RENDEZVOUS_ESTIMATE_ERROR.copy(),
        )
    target = rng.uniform(RANDOM_TARGET_LOW, RANDOM_TARGET_HIGH)
    velocity = rng.uniform(RANDOM_VELOCITY_LOW, RANDOM_VELOCITY_HIGH)
    if initial_velocity is not None:
        velocity = np.array(initial_velocity, dtype=float)
    return Scenario(vehicle_velocity=velocity, points=target[None, :], estimate_rule="gaussian")


def obstacle_scenario(
    kind: str, rng: np.random.Generator, initial_velocity: Array | None, speed: float
) -> Scenario:
    """Paper V.B geometry (``kind="paper"``) or a draw from the random distribution.

    Random: waypoint [100, U(-30, 30), U(-30, 30)] ft; V_v(0) = u X_wp / X_wp,x (pointing at
    the waypoint) plus U(-1, 1) ft/s on Y and Z; obstacle i at fraction f_i of the path,
    f_1 ~ U(0.25, 0.40), f_2 ~ U(0.55, 0.75), plus N(0, 4^2) ft on Y and Z; estimate at first
    sight X + N(0, P0) (see ``initial_estimate`` for the depth guard).
    """
    if kind == "paper":
        velocity = PAPER_OBSTACLE_VELOCITY if initial_velocity is None else initial_velocity
        velocity = np.array(velocity, dtype=float)
        velocity[0] = speed
        return Scenario(
            vehicle_velocity=velocity,
            points=PAPER_OBSTACLES.copy(),
            waypoint=PAPER_WAYPOINT.copy(),
            estimate_rule="scale",
            estimate_scale=PAPER_OBSTACLE_ESTIMATE_SCALE,
        )
    lateral = rng.uniform(-RANDOM_WAYPOINT_LATERAL, RANDOM_WAYPOINT_LATERAL, size=2)
    waypoint = np.array([PAPER_WAYPOINT[0], lateral[0], lateral[1]])
    fractions = np.array([rng.uniform(lo, hi) for lo, hi in RANDOM_OBSTACLE_FRACTIONS])
    points = fractions[:, None] * waypoint[None, :]
    points[:, 1:] += rng.normal(0.0, RANDOM_OBSTACLE_LATERAL_STD, size=(len(fractions), 2))
    if initial_velocity is None:
        velocity = speed * waypoint / waypoint[0]
        velocity[1:] += rng.uniform(-RANDOM_VELOCITY_JITTER, RANDOM_VELOCITY_JITTER, size=2)
    else:
        velocity = np.array(initial_velocity, dtype=float)
        velocity[0] = speed
    return Scenario(
        vehicle_velocity=velocity, points=points, waypoint=waypoint, estimate_rule="gaussian"
    )


def initial_estimate(scenario: Scenario, rel_position: Array, p0_std: float, noise: Array) -> Array:
    """Initial estimate of relative positions X when their points are first seen.

    Follows ``scenario.estimate_rule``. The Gaussian rule uses X + p0_std * ``noise`` (a
    standard normal draw made at reset); where that estimate's X depth would be below 25 % of
    the true one (an estimate behind the camera is never updated), the sign of the X error is
    flipped, which keeps the error's size and distribution of directions.

    Args:
        scenario: gives the rule (the same for a batch of envs of one config).
        rel_position: X, shape ``(..., 3)`` [ft].
        p0_std: initial standard deviation [ft].
        noise: standard normal draws, shape ``(..., 3)``.

    Returns:
        X_hat, shape ``(..., 3)`` [ft].
    """
    rel_position = np.asarray(rel_position, dtype=float)
    if scenario.estimate_rule == "offset":
        assert scenario.estimate_offset is not None
        return rel_position + scenario.estimate_offset
    if scenario.estimate_rule == "scale":
        return scenario.estimate_scale * rel_position
    error = p0_std * np.array(noise, dtype=float)
    depth = rel_position[..., 0]
    flip = depth + error[..., 0] < RANDOM_MIN_DEPTH_FRACTION * depth
    error[..., 0] = np.where(flip, np.abs(error[..., 0]), error[..., 0])
    return rel_position + error


def safety_cost_components(
    position: Sequence, points: Sequence, d_min: float, weight: float, dt: Any, ops: Any
) -> Any:
    """Safety cost of one step of the obstacle mission (not in the paper, which only reports
    violations): 1/2 w sum_i max(0, d_min - |X_obs,i - X_v|)^2 d, on the true positions.

    Args:
        position: (x, y, z) of X_v at the end of the step [ft], floats or arrays.
        points: per obstacle, its (x, y, z) [ft].
        d_min: minimum separation [ft].
        weight: w [1/(ft^2 s)].
        dt: step d [s].
        ops: ``guidance.FLOAT_OPS`` or ``guidance.ARRAY_OPS``.

    Returns:
        The cost of the step (a float, or an array for a batch).
    """
    px, py, pz = position
    total = 0.0
    for qx, qy, qz in points:
        dx, dy, dz = qx - px, qy - py, qz - pz
        depth = ops.maximum(d_min - ops.sqrt(dx * dx + dy * dy + dz * dz), 0.0)  # [ft]
        total = total + depth * depth
    return 0.5 * weight * total * dt
