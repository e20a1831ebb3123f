"""Waypoint tracking with vision-based obstacle avoidance (paper V.B): the mission."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vision_guidance_env.dynamics import closest_approach_components
from vision_guidance_env.layout import (
    BORESIGHT_FIELD,
    BOUND_COVARIANCE,
    BOUND_TIME,
    VELOCITY_FIELD,
    Field,
    ObservationLayout,
)
from vision_guidance_env.missions.base import Mission, Range, Scenario
from vision_guidance_env.ops import Ops

N_OBSTACLES = 2
_UNSEEN = (0.0,) * 9  # an unseen obstacle's estimate and covariance entries

# Paper V.B: waypoint tracking with vision-based obstacle avoidance.
PAPER_WAYPOINT = np.array([100.0, 20.0, 20.0])  # X_wp [ft]
PAPER_OBSTACLES = np.array([[30.0, 6.0, 6.0], [60.0, 20.0, 15.0]])  # X_obs [ft]
PAPER_OBSTACLE_VELOCITY = np.array([10.0, 2.0, 2.0])  # V_v(0) [ft/s]
PAPER_OBSTACLE_ESTIMATE_SCALE = 1.5  # X_hat = 1.5 X at first sight (+50 %)

# Random distribution (scenario="random").
RANDOM_WAYPOINT_LATERAL = 30.0  # waypoint Y, Z ~ U(-30, 30) [ft]
RANDOM_OBSTACLE_FRACTIONS = ((0.25, 0.40), (0.55, 0.75))  # along the initial path to X_wp
RANDOM_OBSTACLE_LATERAL_STD = 4.0  # Y, Z offset from the path ~ N(0, 4^2) [ft]
RANDOM_VELOCITY_JITTER = 1.0  # V_v(0) Y, Z offset ~ U(-1, 1) from the waypoint line [ft/s]


def _obstacle_fields(i: int) -> list[Field]:
    return [
        Field(f"obstacle{i}_detected", 1, "-", f"1 once obstacle {i} has been seen", 0, 1),
        Field(f"obstacle{i}_measured", 1, "-", f"1 if obstacle {i} was measured this step", 0, 1),
        Field(
            f"obstacle{i}_estimate",
            3,
            "ft",
            f"EKF estimate of obstacle {i} minus X_v (0 until seen)",
        ),
        Field(
            f"obstacle{i}_covariance",
            6,
            "ft^2",
            "P11, P22, P33, P12, P13, P23 (0 until seen)",
            -BOUND_COVARIANCE,
            BOUND_COVARIANCE,
        ),
    ]


OBSTACLE_LAYOUT = ObservationLayout(
    [
        VELOCITY_FIELD,
        Field("waypoint", 3, "ft", "waypoint relative to the vehicle X_wp - X_v (known)"),
        Field("time_to_go", 1, "s", "T = (X_wp,x - X_v,x) / u", 0.0, BOUND_TIME),
        BORESIGHT_FIELD,
    ]
    + [f for i in range(N_OBSTACLES) for f in _obstacle_fields(i)]
)


def obstacle_scenario(
    kind: str, rng: np.random.Generator, initial_velocity: NDArray[np.float64] | None, speed: float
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


def safety_cost_components(
    position: Sequence, points: Sequence, d_min: float, weight: float, dt: Any, ops: Ops
) -> Any:
    """Safety cost of one step of the obstacle mission (not in the paper, which only reports
    violations): 1/2 w sum_i max(0, d_min - |X_obs,i - X_v|)^2 d, on the true positions.

    Args:
        position: (x, y, z) of X_v at the end of the step [ft], floats or arrays.
        points: per obstacle, its (x, y, z) [ft].
        d_min: minimum separation [ft].
        weight: w [1/(ft^2 s)].
        dt: step d [s].
        ops: ``ops.FLOAT_OPS`` or ``ops.ARRAY_OPS``.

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


class ObstacleAvoidance(Mission):
    """Waypoint tracking with avoidance of obstacles seen only by a monocular camera.

    ## Description

    Paper V.B (Watanabe, Johnson and Calise, AIAA 2007-6865). The vehicle flies at a constant
    known speed u along inertial X to a known waypoint, steering only on Y and Z, past two
    stationary point obstacles it does not know until its camera sees them. Each obstacle has
    its own 3-state EKF fed by the pinhole image point (R = sigma^2/Xc^2 I). The vehicle must
    keep ``d_min`` from every obstacle.

    Two obstacles, each unknown until the camera first sees it; the gimbal camera follows the
    nearest detected obstacle estimate ahead (else V_v); the ``los0`` camera looks along the
    initial line of sight to the waypoint. Only Y and Z are controlled. Terminal cost (eq. 42)
    on Y and Z; the safety cost 1/2 w int max(0, d_min - |X_obs - X_v|)^2 dt is ours.

    ## Mission

    Minimise J = 1/2 (x_v(t_f) - x_f)^T S_f (x_v(t_f) - x_f) + 1/2 int a^T B a dt (eq. 42),
    B = diag(inf, 1, 1), x_f = [X_wp; V_f], V_f = [u, 0, 0], t_f = (X_wp,x - X_v,x(0)) / u
    (eq. 41), plus a safety cost J_s = 1/2 w int max(0, d_min - |X_obs - X_v|)^2 dt for each
    obstacle (``safety_weight`` w; not in the paper, which only reports violations). The
    terminal term is applied on Y and Z (X reaches X_wp by construction). Paper geometry:
    waypoint [100, 20, 20] ft, obstacles [30, 6, 6] and [60, 20, 15] ft, V_v(0) = [10, 2, 2]
    ft/s, u = 10 ft/s, d_min = 10 ft, sx = 100, sv = 10, estimate at first sight +50 % of the
    true relative position, P0 = 20^2 I ft^2.

    ## Action Space

    ``Box(-1, 1, (2,), float32)``: the vehicle acceleration on inertial Y and Z in units of
    ``a_max`` (a_v = [0, a_max * action] [ft/s^2]); X is not controlled. Out-of-range actions
    are clipped (``info["action_clipped"]``); NaN or inf raises ``ValueError``.

    ## Observation Space

    ``Box(32,)`` float32, physical units, no scaling (normalise with ``VecNormalize`` for RL).
    An obstacle's entries are 0 until it is first seen:

    | Index | Name | Unit | Description |
    |---|---|---|---|
    | 0-2 | `velocity` | ft/s | vehicle velocity V_v (inertial) |
    | 3-5 | `waypoint` | ft | waypoint relative to the vehicle X_wp - X_v (known) |
    | 6 | `time_to_go` | s | T = (X_wp,x - X_v,x) / u |
    | 7-9 | `boresight` | - | unit camera optical axis at t (first row of L_c) |
    | 10 | `obstacle0_detected` | - | 1 once obstacle 0 has been seen |
    | 11 | `obstacle0_measured` | - | 1 if obstacle 0 was measured this step |
    | 12-14 | `obstacle0_estimate` | ft | EKF estimate of obstacle 0 minus X_v (0 until seen) |
    | 15-20 | `obstacle0_covariance` | ft^2 | P11, P22, P33, P12, P13, P23 (0 until seen) |
    | 21 | `obstacle1_detected` | - | 1 once obstacle 1 has been seen |
    | 22 | `obstacle1_measured` | - | 1 if obstacle 1 was measured this step |
    | 23-25 | `obstacle1_estimate` | ft | EKF estimate of obstacle 1 minus X_v (0 until seen) |
    | 26-31 | `obstacle1_covariance` | ft^2 | P11, P22, P33, P12, P13, P23 (0 until seen) |

    ## Rewards

    Each step: -1/2 (a_y^2 + a_z^2) d (control cost) and the safety cost of the step
    -1/2 w sum_i max(0, d_min - dist_i)^2 d (distances at the end of the step); on the last
    step also -1/2 (sx |(X_v - X_wp)_yz|^2 + sv |(V_v - V_f)_yz|^2) on the true state. The
    return is exactly -J. The terms are in ``info["reward_terms"]``.

    ## Starting State

    ``scenario="paper"``: the paper's geometry above (``initial_velocity`` may override V_v(0);
    its X component is replaced by u). ``scenario="random"``: waypoint [100, U(-30, 30),
    U(-30, 30)] ft, V_v(0) = u X_wp / X_wp,x + U(-1, 1) ft/s on Y and Z, obstacle i at
    fraction f_i of the initial path (f_1 ~ U(0.25, 0.40), f_2 ~ U(0.55, 0.75)) plus
    N(0, 4^2) ft on Y and Z, estimate at first
    sight X + N(0, P0) (the X error's sign flipped where the estimated depth would fall below
    25 % of the true depth). There is no measurement at t = 0: the first update is at t = d.

    ## Episode End

    Terminated when X_v,x reaches X_wp,x (t = t_f; a final shorter step if needed). No
    truncation. ``info`` at the end holds ``miss_distance`` |X_v - X_wp| [ft],
    ``terminal_cost``, ``control_cost``, ``safety_cost``, ``cost`` J,
    ``min_obstacle_distance`` (2,) [ft] (along the path, 8 samples per step) and
    ``safety_violation``, and the diagnostics ``estimation_error`` (2, 3) [ft],
    ``estimation_error_norm`` (2,) [ft], ``nees`` (2,) (NaN while an obstacle is undetected),
    ``obstacle_distance`` (2,) [ft], ``measured``, ``detected`` and ``accel`` [ft/s^2]; with
    ``diagnostics=True`` every step holds them. ``env.unwrapped.truth()`` returns the true
    state.

    ## Arguments

    ``gymnasium.make("VisionGuidance/ObstacleAvoidance-v0", **config)``; keys
    (``default_config()``): ``dt`` [s] 0.1, ``sigma`` 1.0, ``camera`` "inertial" | "los0"
    (initial line of sight to the waypoint) | "gimbal" (nearest obstacle estimate ahead, else
    V_v) | "velocity", ``fov_deg`` [deg] None, ``noise`` True, ``min_depth`` [ft] 1.0,
    ``scenario`` "paper" | "random", ``initial_velocity`` [ft/s] None, ``a_max`` [ft/s^2] 30,
    ``sx`` 100, ``sv`` 10 (waypoint), ``sx_ap`` 100, ``sv_ap`` 10 (aiming point), ``p0_std``
    [ft] 20, ``u`` [ft/s] 10, ``d_min`` [ft] 10, ``safety_weight`` 100, ``diagnostics``
    False (truth diagnostics in every step's ``info``), ``render_mode``
    None | "rgb_array" | "human" ("rgb_array" frames are uint8 of shape (480, 960, 3)).

    ## Version History

    * v0: initial version.
    """

    name = "obstacle_avoidance"
    n_points = N_OBSTACLES
    point_names = tuple(f"obstacle {i + 1}" for i in range(N_OBSTACLES))
    controlled_axes = (1, 2)
    layout = OBSTACLE_LAYOUT
    known_at_start = False
    has_waypoint = True
    avoids_points = True

    @classmethod
    def mission_config(cls) -> dict[str, Any]:
        return {
            "a_max": 30.0,  # acceleration bound on Y and Z [ft/s^2]
            "u": 10.0,  # constant speed along inertial X [ft/s]
            "d_min": 10.0,  # minimum separation from an obstacle [ft]
            "safety_weight": 100.0,  # w of the safety cost [1/(ft^2 s)]
            "sx_ap": 100.0,  # aiming-point terminal position weight (eq. 44)
            "sv_ap": 10.0,  # aiming-point terminal velocity weight (eq. 44)
        }

    @classmethod
    def mission_ranges(cls) -> dict[str, Range]:
        return {
            "u": Range(0.1, 1e3, "ft/s"),
            "d_min": Range(1e-2, 1e3, "ft"),
            "safety_weight": Range(0.0, 1e6, "1/(ft^2 s)"),
            "sx_ap": Range(1e-6, 1e6),
            "sv_ap": Range(0.0, 1e6),
        }

    @classmethod
    def start_velocity(cls, config: dict[str, Any]) -> NDArray[np.float64]:
        velocity = np.array(config["initial_velocity"], dtype=float)
        velocity[0] = float(config["u"])  # the X component is the constant speed u
        return velocity

    @classmethod
    def episode_duration(cls, config: dict[str, Any]) -> float:
        return float(PAPER_WAYPOINT[0]) / config["u"]  # X_wp,x - X_v,x(0) = 100 ft at u [s]

    def __init__(self, **config: Any) -> None:
        super().__init__(**config)
        c = self.config
        self.u: float = c["u"]  # [ft/s]
        self.d_min: float = c["d_min"]  # [ft]
        self.safety_radius = self.d_min
        self.safety_weight: float = c["safety_weight"]  # [1/(ft^2 s)]
        self.sx_ap: float = c["sx_ap"]
        self.sv_ap: float = c["sv_ap"]
        self.final_velocity = (self.u, 0.0, 0.0)  # V_f [ft/s]

    def draw_scenario(self, rng: np.random.Generator) -> Scenario:
        c = self.config
        return obstacle_scenario(c["scenario"], rng, c["initial_velocity"], self.u)

    def time_to_go(self, t: Any, position: Sequence, waypoint: Sequence | None) -> Any:
        assert waypoint is not None
        return (waypoint[0] - position[0]) / self.u  # (eq. 41) [s]

    def los0_direction(
        self, estimates: Sequence, position: Sequence, waypoint: Sequence | None
    ) -> tuple:
        assert waypoint is not None
        return tuple(w - p for w, p in zip(waypoint, position, strict=True))

    def gimbal_target(
        self, estimates: Sequence, detected: Sequence, candidates: Sequence, ops: Ops
    ) -> tuple[tuple, Any]:
        # the nearest detected obstacle estimate ahead (the first on ties), in obstacle order
        target = tuple(candidates[0])
        best, ok = np.inf, False
        for est, det, cand in zip(estimates, detected, candidates, strict=True):
            ex, ey, ez = est
            dist = ops.sqrt(ex * ex + ey * ey + ez * ez)  # [ft]
            nearer = det & (ex > 0.0) & (dist < best)
            best = ops.where(nearer, dist, best)
            target = ops.select(nearer, tuple(cand), target)
            ok = ok | nearer
        return target, ok

    def observe(
        self, estimates: Sequence, covariances: Sequence, detected: Sequence, measured: Sequence,
        position: Sequence, velocity: Sequence, waypoint: Sequence | None, T: Any,
        boresight: Sequence, ops: Ops,
    ) -> list:  # fmt: skip
        assert waypoint is not None
        px, py, pz = position
        out = [*velocity, waypoint[0] - px, waypoint[1] - py, waypoint[2] - pz,
               ops.maximum(T, 0.0), *boresight]  # fmt: skip
        for est, cov, det, meas in zip(estimates, covariances, detected, measured, strict=True):
            # an obstacle's entries are 0 until it is first seen (the masks only where some
            # but not all envs have seen it: they cost ~1.5 us of a 22 us step)
            if ops.all(det):
                out += [det, meas, *est, *cov]
            elif not ops.any(det):
                out += [det, meas, *_UNSEEN]
            else:
                out += [det, meas, *[ops.where(det, v, 0.0) for v in (*est, *cov)]]
        return out

    def terminal_cost(
        self, position: Sequence, velocity: Sequence, points: Sequence, waypoint: Sequence | None,
        ops: Ops, point_velocities: Sequence | None = None,
    ) -> tuple[Any, Any]:  # fmt: skip
        assert waypoint is not None
        dx, dy, dz = (p - w for p, w in zip(position, waypoint, strict=True))  # [ft]
        dvy, dvz = velocity[1], velocity[2]  # V_v - V_f on Y and Z, V_f = [u, 0, 0] [ft/s]
        j_t = 0.5 * (self.sx * (dy * dy + dz * dz) + self.sv * (dvy * dvy + dvz * dvz))  # (eq. 42)
        return j_t, ops.sqrt(dx * dx + dy * dy + dz * dz)

    def safety_cost(
        self, start: Sequence, velocity: Sequence, accel: Sequence, d: Any, position: Sequence,
        points: Sequence, min_d2: Sequence, ops: Ops,
    ) -> tuple[Any, list]:  # fmt: skip
        min_d2 = closest_approach_components(start, velocity, accel, d, points, min_d2, ops)
        cost = safety_cost_components(position, points, self.d_min, self.safety_weight, d, ops)
        return cost, min_d2

    def end_info(
        self, min_d2: NDArray[np.float64], estimates: NDArray[np.float64] | None = None,
        velocity: NDArray[np.float64] | None = None,
        point_velocities: NDArray[np.float64] | None = None,
    ) -> dict[str, Any]:  # fmt: skip
        min_distance = np.sqrt(min_d2)  # [ft], along the path (8 samples per step)
        return {
            "min_obstacle_distance": min_distance,
            "safety_violation": np.any(min_distance < self.d_min, axis=-1),
        }

    def step_info(self, position: Sequence, points: Sequence) -> dict[str, Any]:
        rel = np.asarray(points, dtype=float) - np.asarray(position, dtype=float)
        return {"obstacle_distance": np.linalg.norm(rel, axis=-1)}  # [ft]
