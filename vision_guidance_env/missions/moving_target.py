"""Rendezvous with a target moving at an unknown constant velocity: the mission.

The paper's general relative state x = [X; V], X = X_t - X_v, V = V_t - V_v (eqs. 3, 8-15),
before its specialisation to a stationary target: a 6-state EKF estimates both from the same
image points, so range and target velocity must both be learned by maneuvering.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from vision_guidance_env.filters import Filter, filter_model
from vision_guidance_env.layout import (
    BORESIGHT_FIELD,
    BOUND_COVARIANCE,
    BOUND_TIME,
    BOUND_VELOCITY,
    VELOCITY_FIELD,
    Field,
    ObservationLayout,
)
from vision_guidance_env.missions.base import Range, Scenario, check_vector
from vision_guidance_env.missions.rendezvous import Rendezvous, rendezvous_scenario

PAPER_TARGET_VELOCITY = (2.0, -1.0, 0.5)  # V_t of the paper-geometry scenario [ft/s]
TARGET_VELOCITY_STD = 2.0  # prior std of each V_t component [ft/s]
MIN_V0_STD = 1e-3  # smallest positive v0_std [ft/s]

MOVING_TARGET_LAYOUT = ObservationLayout(
    [
        Field(
            "estimate", 3, "ft", "EKF estimate of the relative target position X_hat = X_t - X_v"
        ),
        Field(
            "velocity_estimate",
            3,
            "ft/s",
            "EKF estimate of V_hat = V_t - V_v (relative)",
            -BOUND_VELOCITY,
            BOUND_VELOCITY,
        ),
        Field(
            "covariance",
            21,
            "ft^2, ft^2/s, ft^2/s^2",
            "P of [X; V]: P11..P66, P12..P16, P23..P56",
            -BOUND_COVARIANCE,
            BOUND_COVARIANCE,
        ),
        VELOCITY_FIELD,
        Field("time_to_go", 1, "s", "T = t_f - t", 0.0, BOUND_TIME),
        Field("measured", 1, "-", "1 if a measurement updated the EKF this step, else 0", 0, 1),
        BORESIGHT_FIELD,
    ]
)


class MovingTarget(Rendezvous):
    """Rendezvous (docking) with a target moving at an unknown constant velocity.

    ## Description

    The paper's relative state x = [X; V] (Watanabe, Johnson and Calise, AIAA 2007-6865,
    eqs. 3, 8-15) before its specialisation to a stationary target. A point-mass vehicle starts
    at the origin and must meet a target that moves at a constant velocity V_t it does not
    know, at the terminal time t_f, with the target's velocity. The camera sees the target as
    a 2-D image point (R = sigma^2/Xc^2 I); a 6-state EKF estimates the relative position and
    velocity. The agent sees the EKF output, never the true target.

    The rendezvous with a moving target: one point, known from t = 0 with a prior on its
    position (as the rendezvous) and on its velocity (mean 0, std ``v0_std``), a 6-state EKF
    (``filters.ekf.PositionVelocityFilter``).

    ## Mission

    Minimise J = 1/2 (sx |X(t_f)|^2 + sv |V(t_f)|^2) + 1/2 int |a|^2 dt (eq. 7, B = I,
    x_f = 0), with the terminal term on the TRUE relative state (docking: match the target's
    velocity); ``sv = 0`` gives interception. Paper-geometry scenario: the rendezvous' target
    [100, 20, 20] ft, V_v(0) = [10, 2, 0] ft/s, t_f = 20 s, position estimate error -20 ft on
    each axis, P0 = 20^2 I ft^2, and V_t = ``target_velocity`` (default [2, -1, 0.5] ft/s),
    its prior mean 0 and std ``v0_std`` (2 ft/s), so the initial velocity estimate is
    V_hat = -V_v.

    ## Action Space

    ``Box(-1, 1, (3,), float32)``: the vehicle acceleration a_v on the inertial X, Y, Z axes in
    units of ``a_max`` (a_v = a_max * action [ft/s^2]). Out-of-range actions are clipped
    (``info["action_clipped"]``); NaN or inf raises ``ValueError``.

    ## Observation Space

    ``Box(35,)`` float32, physical units, no scaling (normalise with ``VecNormalize`` for RL):

    | Index | Name | Unit | Description |
    |---|---|---|---|
    | 0-2 | `estimate` | ft | EKF estimate of the relative target position X_hat = X_t - X_v |
    | 3-5 | `velocity_estimate` | ft/s | EKF estimate of V_hat = V_t - V_v (relative) |
    | 6-26 | `covariance` | ft^2, ft^2/s, ft^2/s^2 | P of [X; V]: P11..P66, P12..P16, P23..P56 |
    | 27-29 | `velocity` | ft/s | vehicle velocity V_v (inertial) |
    | 30 | `time_to_go` | s | T = t_f - t |
    | 31 | `measured` | - | 1 if a measurement updated the EKF this step, else 0 |
    | 32-34 | `boresight` | - | unit camera optical axis at t (first row of L_c) |

    ## Rewards

    Each step: -1/2 |a|^2 d (control cost); on the last step also
    -1/2 (sx |X(t_f)|^2 + sv |V(t_f)|^2) on the true relative state. The return is exactly -J.

    ## Starting State

    ``scenario="paper"``: the geometry above. ``scenario="random"``: the rendezvous' random
    draw (target position, V_v(0), initial position estimate X + N(0, P0)) and
    V_t ~ N(0, v0_std^2 I), the filter's prior (not drawn when ``v0_std`` is 0, which with
    ``target_velocity=[0, 0, 0]`` is ``Rendezvous-v0`` exactly). No measurement at t = 0.

    ## Episode End

    Terminated at t = t_f. No truncation. ``info`` at the end holds ``miss_distance`` [ft],
    ``terminal_cost``, ``control_cost``, ``cost``, ``velocity_estimation_error_norm`` (1,)
    [ft/s] (|V_hat - V| at t_f; also in the batched env's end info) and the position
    diagnostics of the rendezvous (``estimation_error``, ``nees`` of the position block, ...).
    ``env.unwrapped.truth()`` returns the true state, with the 6-state estimate, its 6 x 6
    covariance and the target's velocity (``point_velocities``).

    ## Arguments

    ``gymnasium.make("VisionGuidance/MovingTarget-v0", **config)``: the rendezvous' keys
    (``dt``, ``sigma``, ``camera``, ``fov_deg``, ``noise``, ``min_depth``, ``scenario``,
    ``initial_velocity``, ``a_max``, ``sx``, ``sv``, ``p0_std``, ``t_f``, ``diagnostics``,
    ``render_mode``) and ``target_velocity`` [ft/s] (2, -1, 0.5), ``v0_std`` [ft/s] 2.0,
    ``process_noise`` [ft^2/s^3] 0 (the filter's white target acceleration density; the true
    target moves at constant velocity), ``filter`` ``"ekf"`` (the 6-state filters: ``"ekf"``,
    ``"iekf"``, ``"idp"``, see ``vision_guidance_env.filters``; ``"idp"`` needs
    ``process_noise`` 0).

    ## Version History

    * v0: initial version.
    """

    name = "moving_target"
    layout = MOVING_TARGET_LAYOUT
    moving_points = True
    filter_states = 6

    @classmethod
    def mission_config(cls) -> dict[str, Any]:
        return {
            **super().mission_config(),
            "target_velocity": PAPER_TARGET_VELOCITY,  # V_t of the paper scenario [ft/s]
            "v0_std": TARGET_VELOCITY_STD,  # prior std of V_t (and the random draw's) [ft/s]
            "process_noise": 0.0,  # the filter's white acceleration density q [ft^2/s^3]
        }

    @classmethod
    def mission_ranges(cls) -> dict[str, Range]:
        # the position covariance grows to at most p0_std^2 + (v0_std t_f)^2 + q t_f^3 / 3
        # = 1e6 + 9e8 + 3.3e7 ft^2, within the observation's bound (layout.BOUND_COVARIANCE)
        return {
            **super().mission_ranges(),
            "target_velocity": Range(-100.0, 100.0, "ft/s"),
            "v0_std": Range(0.0, 30.0, "ft/s"),  # 0 or >= MIN_V0_STD (validate_mission)
            "process_noise": Range(0.0, 0.1, "ft^2/s^3"),
        }

    def validate_mission(self, config: dict[str, Any]) -> None:
        super().validate_mission(config)
        if 0.0 < config["v0_std"] < MIN_V0_STD:
            raise ValueError(
                f"config 'v0_std' must be 0 (V_t known) or in [{MIN_V0_STD:g}, 30] [ft/s], got "
                f"{config['v0_std']!r} (a smaller variance is lost in the float32 observation)"
            )
        config["target_velocity"] = tuple(
            check_vector(
                "target_velocity",
                config["target_velocity"],
                self.config_ranges()["target_velocity"],
            ).tolist()
        )

    def __init__(self, **config: Any) -> None:
        super().__init__(**config)
        self.v0_std: float = self.config["v0_std"]  # [ft/s]

    def make_filter(self) -> Filter:
        """The 6-state model of the ``filter`` key (the paper's EKF, the iterated EKF or the
        moving point's inverse depth) with the prior's ``v0_std`` and ``process_noise``."""
        model = filter_model(self.config["filter"], 6)
        return model(self.config["v0_std"], self.config["process_noise"])  # type: ignore[call-arg]

    def draw_scenario(self, rng: np.random.Generator) -> Scenario:
        """The rendezvous draw (paper geometry or random, ``rendezvous_scenario``) plus V_t:
        ``target_velocity`` in the paper scenario; in the random one V_t ~ N(0, v0_std^2 I),
        the filter's prior (drawn after the rest, and not at all when v0_std = 0)."""
        c = self.config
        sc = rendezvous_scenario(c["scenario"], rng, c["initial_velocity"])
        if c["scenario"] == "paper":
            v_t = np.asarray(c["target_velocity"], dtype=float)
        elif self.v0_std > 0.0:
            v_t = self.v0_std * rng.standard_normal(3)
        else:
            v_t = np.zeros(3)
        return Scenario(
            vehicle_velocity=sc.vehicle_velocity, points=sc.points,
            point_velocities=v_t[None, :], estimate_rule=sc.estimate_rule,
            estimate_offset=sc.estimate_offset,
        )  # fmt: skip

    def end_info(
        self, min_d2: NDArray[np.float64], estimates: NDArray[np.float64] | None = None,
        velocity: NDArray[np.float64] | None = None,
        point_velocities: NDArray[np.float64] | None = None,
    ) -> dict[str, Any]:  # fmt: skip
        assert estimates is not None and velocity is not None and point_velocities is not None
        true_rel = point_velocities - velocity[..., None, :]  # V = V_t - V_v (..., P, 3)
        error = np.linalg.norm(estimates[..., 3:] - true_rel, axis=-1)  # [ft/s]
        return {"velocity_estimation_error_norm": error}
