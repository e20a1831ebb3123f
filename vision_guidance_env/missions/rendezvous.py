"""Vision-based rendezvous with a stationary target (paper V.A): the mission."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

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

# Paper V.A: rendezvous with a stationary target.
PAPER_RENDEZVOUS_TARGET = np.array([100.0, 20.0, 20.0])  # [ft]
PAPER_RENDEZVOUS_VELOCITY = np.array([10.0, 2.0, 0.0])  # V_v(0) [ft/s]
STRAIGHT_IN_VELOCITY = np.array([10.0, 2.0, 2.0])  # variant: V_v(0) points at the target [ft/s]
PAPER_RENDEZVOUS_TF = 20.0  # t_f [s]
PAPER_RENDEZVOUS_ESTIMATE_ERROR = np.array([-20.0, -20.0, -20.0])  # X_hat_0 - X(0) [ft]

# Random distribution (scenario="random").
RANDOM_TARGET_LOW = np.array([70.0, -30.0, -30.0])  # [ft]
RANDOM_TARGET_HIGH = np.array([130.0, 30.0, 30.0])  # [ft]
RANDOM_VELOCITY_LOW = np.array([8.0, -3.0, -3.0])  # [ft/s]
RANDOM_VELOCITY_HIGH = np.array([12.0, 3.0, 3.0])  # [ft/s]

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


def rendezvous_scenario(
    kind: str, rng: np.random.Generator, initial_velocity: NDArray[np.float64] | None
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


class Rendezvous(Mission):
    """Rendezvous with a stationary target seen only by a monocular camera.

    ## Description

    Paper V.A (Watanabe, Johnson and Calise, AIAA 2007-6865). A point-mass vehicle starts at
    the origin and must reach a stationary target at the terminal time t_f with zero velocity.
    A body-fixed pinhole camera sees the target only as a 2-D image point whose noise grows as
    the range falls (R = sigma^2/Xc^2 I); a 3-state EKF estimates the relative position. The
    agent sees the EKF output, never the true target.

    One point (the target), known from t = 0 (a prior estimate); the gimbal camera follows
    it; the ``los0`` camera looks along its initial estimate. Terminal cost (eq. 7, 33 with
    A = 0, B = I, x_f = 0): 1/2 (sx |X(t_f)|^2 + sv |V(t_f)|^2) on the true relative state.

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
    about half to the cost of a step). ``env.unwrapped.truth()`` returns the true state.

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

    name = "rendezvous"
    n_points = 1
    point_names = ("target",)
    controlled_axes = (0, 1, 2)
    layout = RENDEZVOUS_LAYOUT
    known_at_start = True
    repeating_times = True

    @classmethod
    def mission_config(cls) -> dict[str, Any]:
        return {"t_f": PAPER_RENDEZVOUS_TF}  # terminal time t_f [s]

    @classmethod
    def mission_ranges(cls) -> dict[str, Range]:
        return {"t_f": Range(1e-2, 1e3, "s")}

    @classmethod
    def episode_duration(cls, config: dict[str, Any]) -> float:
        return float(config["t_f"])  # [s]

    def validate_mission(self, config: dict[str, Any]) -> None:
        if config["t_f"] < config["dt"]:
            raise ValueError(
                f"config 't_f' must be at least one step dt = {config['dt']!r} s, "
                f"got {config['t_f']!r}"
            )

    def __init__(self, **config: Any) -> None:
        super().__init__(**config)
        self.t_f: float = self.config["t_f"]  # [s]

    def draw_scenario(self, rng: np.random.Generator) -> Scenario:
        c = self.config
        return rendezvous_scenario(c["scenario"], rng, c["initial_velocity"])

    def time_to_go(self, t: Any, position: Sequence, waypoint: Sequence | None) -> Any:
        return self.t_f - t  # [s]

    def los0_direction(
        self, estimates: Sequence, position: Sequence, waypoint: Sequence | None
    ) -> tuple:
        return tuple(estimates[0][:3])  # the initial ESTIMATED line of sight to the target

    def observe(
        self, estimates: Sequence, covariances: Sequence, detected: Sequence, measured: Sequence,
        position: Sequence, velocity: Sequence, waypoint: Sequence | None, T: Any,
        boresight: Sequence, ops: Ops,
    ) -> list:  # fmt: skip
        return [*estimates[0], *covariances[0], *velocity, ops.maximum(T, 0.0), measured[0],
                *boresight]  # fmt: skip

    def terminal_cost(
        self, position: Sequence, velocity: Sequence, points: Sequence, waypoint: Sequence | None,
        ops: Ops, point_velocities: Sequence | None = None,
    ) -> tuple[Any, Any]:  # fmt: skip
        (qx, qy, qz), (px, py, pz) = points[0], position
        x, y, z = qx - px, qy - py, qz - pz  # true X(t_f) [ft]
        vx, vy, vz = velocity  # true V(t_f) = -V_v [ft/s] (its sign does not matter here)
        if point_velocities is not None:  # a moving target: V(t_f) = V_t - V_v
            (ux, uy, uz) = point_velocities[0]
            vx, vy, vz = ux - vx, uy - vy, uz - vz
        r2 = x * x + y * y + z * z
        j_t = 0.5 * (self.sx * r2 + self.sv * (vx * vx + vy * vy + vz * vz))  # (eq. 7, 33)
        return j_t, ops.sqrt(r2)
