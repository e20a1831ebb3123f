"""Vision-based rendezvous with a stationary target (paper V.A)."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from vision_guidance_env import missions
from vision_guidance_env.envs.base import VisionGuidanceEnv, _check_number
from vision_guidance_env.layout import (
    BORESIGHT_FIELD,
    BOUND_COVARIANCE,
    BOUND_TIME,
    VELOCITY_FIELD,
    Field,
    ObservationLayout,
)
from vision_guidance_env.missions import Scenario

RENDEZVOUS_LAYOUT = ObservationLayout(
    [
        Field(
            "estimate", 3, "ft", "EKF estimate of the relative target position X_hat = X_t - X_v"
        ),
        Field(
            "covariance",
            6,
            "ft^2",
            "EKF covariance P: P11, P22, P33, P12, P13, P23",
            -BOUND_COVARIANCE,
            BOUND_COVARIANCE,
        ),
        VELOCITY_FIELD,
        Field("time_to_go", 1, "s", "T = t_f - t", 0.0, BOUND_TIME),
        Field("measured", 1, "-", "1 if a measurement updated the EKF this step, else 0", 0, 1),
        BORESIGHT_FIELD,
    ]
)


class RendezvousEnv(VisionGuidanceEnv):
    """Rendezvous with a stationary target seen only by a monocular camera.

    ## Description

    Paper V.A (Watanabe, Johnson and Calise, AIAA 2007-6865). A point-mass vehicle starts at
    the origin and must reach a stationary target at the terminal time t_f with zero velocity.
    A body-fixed pinhole camera sees the target only as a 2-D image point whose noise grows as
    the range falls (R = sigma^2/Xc^2 I); a 3-state EKF estimates the relative position. The
    agent sees the EKF output, never the true target.

    ## Mission

    Minimise J = 1/2 (sx |X(t_f)|^2 + sv |V(t_f)|^2) + 1/2 int |a|^2 dt (eq. 7, 33: A = 0,
    B = I, x_f = 0), with the terminal term on the TRUE relative state. Paper geometry: target
    [100, 20, 20] ft, V_v(0) = [10, 2, 0] ft/s, t_f = 20 s, sx = 100, sv = 10, initial estimate
    error -20 ft on each axis, P0 = 20^2 I ft^2, sigma = 1.

    ## Action Space

    ``Box(-1, 1, (3,), float32)``: the vehicle acceleration a_v on the inertial X, Y, Z axes in
    units of ``a_max`` (a_v = a_max * action [ft/s^2]). Out-of-range actions are clipped
    (``info["action_clipped"]``); NaN or inf raises ``ValueError``.

    ## Observation Space

    ``Box(17,)`` float32, physical units, no scaling (normalise with ``VecNormalize`` for RL):

    | Index | Name | Unit | Description |
    |---|---|---|---|
    | 0-2 | `estimate` | ft | EKF estimate of the relative target position X_hat = X_t - X_v |
    | 3-8 | `covariance` | ft^2 | EKF covariance P: P11, P22, P33, P12, P13, P23 |
    | 9-11 | `velocity` | ft/s | vehicle velocity V_v (inertial) |
    | 12 | `time_to_go` | s | T = t_f - t |
    | 13 | `measured` | - | 1 if a measurement updated the EKF this step, else 0 |
    | 14-16 | `boresight` | - | unit camera optical axis at t (first row of L_c) |

    ## Rewards

    Each step: -1/2 |a|^2 d (control cost); on the last step also
    -1/2 (sx |X(t_f)|^2 + sv |V(t_f)|^2) on the true state. The return is exactly -J. The terms
    are in ``info["reward_terms"]``.

    ## Starting State

    ``scenario="paper"``: the paper's geometry above (``initial_velocity`` may override V_v(0),
    e.g. the straight-in variant [10, 2, 2]). ``scenario="random"``: target
    ~ U([70, -30, -30], [130, 30, 30]) ft, V_v(0) ~ U([8, -3, -3], [12, 3, 3]) ft/s, initial
    estimate X + N(0, P0) (the X error's sign flipped where the estimated depth would fall
    below 25 % of the true depth). The target is known from t = 0 (a prior estimate); there
    is no measurement at t = 0: the first update is at t = d.

    ## Episode End

    Terminated at t = t_f (t_f/dt steps; a final shorter step if dt does not divide t_f). No
    truncation. ``info`` at the end holds ``miss_distance`` [ft], ``terminal_cost`` J_t,
    ``control_cost`` J_c, ``cost`` J and the diagnostics ``estimation_error`` (1, 3) [ft],
    ``estimation_error_norm``, ``nees``, ``measured``, ``detected`` and ``accel`` [ft/s^2];
    with ``diagnostics=True`` every step holds the diagnostics (off by default: they add
    about half to the cost of a step).

    ## Arguments

    ``gymnasium.make("VisionGuidance/Rendezvous-v0", **config)``; keys (``default_config()``):
    ``dt`` [s] 0.1, ``sigma`` 1.0, ``camera`` "inertial" | "los0" | "gimbal" | "velocity",
    ``fov_deg`` [deg] None, ``noise`` True, ``min_depth`` [ft] 1.0, ``scenario`` "paper" |
    "random", ``initial_velocity`` [ft/s] None, ``a_max`` [ft/s^2] 10, ``sx`` 100, ``sv`` 10,
    ``p0_std`` [ft] 20, ``t_f`` [s] 20, ``diagnostics`` False, ``render_mode``
    None | "rgb_array" | "human" ("rgb_array" frames are uint8 of shape (480, 960, 3)).

    ## Version History

    * v0: initial version.
    """

    mission = "rendezvous"
    controlled_axes = (0, 1, 2)

    @classmethod
    def default_config(cls) -> dict[str, Any]:
        config = super().default_config()
        config["t_f"] = missions.PAPER_RENDEZVOUS_TF  # terminal time t_f [s]
        return config

    def __init__(self, render_mode: str | None = None, **config: Any) -> None:
        super().__init__(render_mode=render_mode, **config)
        self.t_f: float = _check_number("t_f", self.config["t_f"], positive=True)
        self.config["t_f"] = self.t_f

    @classmethod
    def observation_layout(cls) -> ObservationLayout:
        return RENDEZVOUS_LAYOUT

    def _make_scenario(self) -> Scenario:
        return missions.rendezvous_scenario(
            self.config["scenario"], self.np_random, self.config["initial_velocity"]
        )

    def _known_at_start(self) -> NDArray[np.bool_]:
        return np.ones(1, dtype=bool)  # the target comes with a prior estimate

    def _time_to_go(self) -> float:
        return self.t_f - self._time

    def _observe(self) -> list[float]:
        a, b, c, d, e, f = self._cov[0]  # P upper triangle
        return [
            *self._est[0],
            a, d, f, b, c, e,  # P11, P22, P33, P12, P13, P23
            *self._vel,
            max(self._time_to_go(), 0.0),
            1.0 if self._meas[0] else 0.0,
            *self._att[:3],  # boresight: first row of L_c
        ]  # fmt: skip

    def _terminal_cost(self) -> tuple[float, float]:
        rel = self._points[0] - self._position  # true X(t_f) [ft]
        rel_v = -self._velocity  # true V(t_f) [ft/s]
        j_t = 0.5 * (self.sx * float(rel @ rel) + self.sv * float(rel_v @ rel_v))  # (eq. 7, 33)
        return j_t, float(np.linalg.norm(rel))
