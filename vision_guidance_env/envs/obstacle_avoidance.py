"""Waypoint tracking with vision-based obstacle avoidance (paper V.B)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vision_guidance_env import missions
from vision_guidance_env.dynamics import closest_approach_components
from vision_guidance_env.envs.base import VisionGuidanceEnv, _check_number
from vision_guidance_env.guidance import FLOAT_OPS
from vision_guidance_env.layout import (
    BORESIGHT_FIELD,
    BOUND_COVARIANCE,
    BOUND_TIME,
    VELOCITY_FIELD,
    Field,
    ObservationLayout,
)
from vision_guidance_env.missions import Scenario

N_OBSTACLES = 2
_UNSEEN = [0.0] * 11  # an undetected obstacle's 11 observation entries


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
            f"obstacle {i} EKF covariance P11 ... P23 (0 until seen)",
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


class ObstacleAvoidanceEnv(VisionGuidanceEnv):
    """Waypoint tracking with avoidance of obstacles seen only by a monocular camera.

    ## Description

    Paper V.B (Watanabe, Johnson and Calise, AIAA 2007-6865). The vehicle flies at a constant
    known speed u along inertial X to a known waypoint, steering only on Y and Z, past two
    stationary point obstacles it does not know until its camera sees them. Each obstacle has
    its own 3-state EKF fed by the pinhole image point (R = sigma^2/Xc^2 I). The vehicle must
    keep ``d_min`` from every obstacle.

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
    | 15-20 | `obstacle0_covariance` | ft^2 | obstacle 0 EKF covariance P11 ... P23 (0 until seen) |
    | 21 | `obstacle1_detected` | - | 1 once obstacle 1 has been seen |
    | 22 | `obstacle1_measured` | - | 1 if obstacle 1 was measured this step |
    | 23-25 | `obstacle1_estimate` | ft | EKF estimate of obstacle 1 minus X_v (0 until seen) |
    | 26-31 | `obstacle1_covariance` | ft^2 | obstacle 1 EKF covariance P11 ... P23 (0 until seen) |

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
    ``diagnostics=True`` every step holds them.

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

    mission = "obstacle_avoidance"
    controlled_axes = (1, 2)

    @classmethod
    def default_config(cls) -> dict[str, Any]:
        config = super().default_config()
        config.update(
            {
                "a_max": 30.0,  # acceleration bound on Y and Z [ft/s^2]
                "u": 10.0,  # constant speed along inertial X [ft/s]
                "d_min": 10.0,  # minimum separation from an obstacle [ft]
                "safety_weight": 100.0,  # w of the safety cost [1/(ft^2 s)]
                "sx_ap": 100.0,  # aiming-point terminal position weight (eq. 44)
                "sv_ap": 10.0,  # aiming-point terminal velocity weight (eq. 44)
            }
        )
        return config

    def __init__(self, render_mode: str | None = None, **config: Any) -> None:
        super().__init__(render_mode=render_mode, **config)
        c = self.config
        self.u: float = _check_number("u", c["u"], positive=True)
        self.d_min: float = _check_number("d_min", c["d_min"], positive=True)
        self.safety_weight: float = _check_number("safety_weight", c["safety_weight"], nonneg=True)
        self.sx_ap: float = _check_number("sx_ap", c["sx_ap"], positive=True)
        self.sv_ap: float = _check_number("sv_ap", c["sv_ap"], nonneg=True)
        self.final_velocity = np.array([self.u, 0.0, 0.0])  # V_f [ft/s]

    @classmethod
    def observation_layout(cls) -> ObservationLayout:
        return OBSTACLE_LAYOUT

    def _make_scenario(self) -> Scenario:
        return missions.obstacle_scenario(
            self.config["scenario"], self.np_random, self.config["initial_velocity"], self.u
        )

    def _on_reset(self) -> None:
        assert self._scenario is not None and self._scenario.waypoint is not None
        self._wp = [float(v) for v in self._scenario.waypoint]
        # squared closest approach to each obstacle so far [ft^2]; the first step's path
        # starts at X_v(0), so the start is part of it
        self._min_d2 = [math.inf] * len(self._pts)

    def _distances(self) -> NDArray[np.float64]:
        return np.linalg.norm(self._points - self._position, axis=-1)

    @property
    def waypoint(self) -> NDArray[np.float64]:
        assert self._scenario is not None and self._scenario.waypoint is not None
        return self._scenario.waypoint

    def _time_to_go(self) -> float:
        return (self._wp[0] - self._pos[0]) / self.u  # (eq. 41) [s]

    def _los0_direction(self) -> NDArray[np.float64]:
        return self.waypoint - self._position

    def _gimbal_index(self) -> int | None:
        best, best_dist = None, math.inf
        for i, (e, det) in enumerate(zip(self._est, self._det, strict=True)):
            if det and e[0] > 0.0:
                dist = math.sqrt(e[0] ** 2 + e[1] ** 2 + e[2] ** 2)
                if dist < best_dist:
                    best, best_dist = i, dist
        return best

    def _safety_cost(self, d: float) -> float:
        start, vel, accel = self._step_start
        self._min_d2 = closest_approach_components(
            start, vel, accel, d, self._pts, self._min_d2, FLOAT_OPS
        )
        return missions.safety_cost_components(
            self._pos, self._pts, self.d_min, self.safety_weight, d, FLOAT_OPS
        )

    def _observe(self) -> list[float]:
        pos, wp = self._pos, self._wp
        obs = [
            *self._vel,
            wp[0] - pos[0], wp[1] - pos[1], wp[2] - pos[2],
            max(self._time_to_go(), 0.0),
            *self._att[:3],
        ]  # fmt: skip
        for e, p, det, meas in zip(self._est, self._cov, self._det, self._meas, strict=True):
            if det:
                a, b, c, d, ee, f = p
                obs += [1.0, 1.0 if meas else 0.0, *e, a, d, f, b, c, ee]
            else:
                obs += _UNSEEN
        return obs

    def _terminal_cost(self) -> tuple[float, float]:
        dx = self._position - self.waypoint  # [ft]
        dv = self._velocity - self.final_velocity  # [ft/s]
        mask = self.axis_mask
        j_t = 0.5 * (self.sx * float(dx**2 @ mask) + self.sv * float(dv**2 @ mask))  # (eq. 42)
        return j_t, float(np.linalg.norm(dx))

    def _mission_info(self, info: dict[str, Any], done: bool, diagnostics: bool) -> None:
        if diagnostics:
            info["obstacle_distance"] = self._distances()
        if done:
            min_distance = np.sqrt(self._min_d2)  # [ft]
            info["min_obstacle_distance"] = min_distance
            info["safety_violation"] = bool(np.any(min_distance < self.d_min))
