"""The laws' problem statement of a mission (``Problem``): the LQ terminal problem an
observation poses (``TerminalProblem``), the mission's nominal goal and its LQ cost to go, and
the perfect-information bound (what the oracle reads; never a policy's input).

One problem class per mission lives beside this file, registered in
``policies.problems.PROBLEMS`` by the mission's name; the env's rules stay in the mission
(``vision_guidance_env.missions``), which the problem reads (its weights, layout, camera rule
and step durations).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from vision_guidance_env import guidance
from vision_guidance_env.missions.base import Mission
from vision_guidance_env.ops import Ops, Real

Array = NDArray[np.float64]


class TerminalProblem(NamedTuple):
    """The LQ terminal problem an observation poses, and the point whose next measurement the
    one-step-ahead law reasons about; the laws of ``policies`` act on it alone.

    Components are floats (one observation) or arrays (a batch). Vectors are inertial
    ``(x, y, z)`` triples; an axis the action does not control has 0 in ``rel`` and ``dvel``.

    Attributes:
        rel: X_aim - X_v, the estimated aim point relative to the vehicle [ft].
        dvel: V_v - V_f, the vehicle velocity minus the desired final velocity [ft/s] (the
            sign of the law a = k1 rel - k2 dvel, eq. 34).
        T: time to go to the aim point [s]; sx, sv: its terminal weights.
        T_episode: time to go of the episode [s] (the next step is min(d, T_episode)).
        velocity: V_v [ft/s].
        estimate, covariance: the EKF estimate X_hat - X_v [ft] and covariance (6 entries,
            ``COV_INDEX`` order) [ft^2] of the point the next measurement informs.
        active: where the one-step-ahead maneuver applies (a bool or a bool array).
        gimbal, gimbal_ok: the current estimate of the point the gimbal camera follows [ft],
            and where there is one.
        boresight: the camera's optical axis at t (unit).
        closing_velocity: V_v - V_point, the vehicle's velocity relative to the informed
            point [ft/s] (its estimate for a moving point); ``None``: ``velocity`` (the point
            is stationary).
        cross: for a point with an estimated velocity (6-state filter), its covariance
            blocks ``(P_XV row-major (9) [ft^2/s], P_VV (6, COV_INDEX) [ft^2/s^2])``;
            ``None`` for the 3-state filter.
    """

    rel: tuple
    dvel: tuple
    T: Real
    sx: Real
    sv: Real
    T_episode: Any
    velocity: tuple
    estimate: tuple
    covariance: tuple
    active: Any
    gimbal: tuple
    gimbal_ok: Real
    boresight: tuple
    closing_velocity: tuple | None = None
    cross: tuple | None = None


class Problem:
    """What the laws of ``policies`` solve on a mission: the base has no terminal problem and
    no bound (each raises ``NotImplementedError`` naming the mission).

    Args:
        mission: the mission object (its config, weights and layout).
    """

    def __init__(self, mission: Mission) -> None:
        self.mission = mission

    def terminal_problem(
        self, o: Sequence, ops: Ops, margin: float = 0.0, confidence: float = 0.0
    ) -> TerminalProblem:
        """The LQ terminal problem of observation ``o`` (its entries as floats, or the columns
        of a batch as arrays). ``margin`` [ft]: extra radius for an avoidance geometry;
        ``confidence`` k: the chance-constrained avoidance geometry reasons about each point
        k sigma nearer along its line of sight (``guidance.near_point``); 0 and 0 are the
        paper."""
        raise NotImplementedError(f"the {self.mission.name} mission poses no terminal problem")

    def goal(self, o: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...]:
        """The mission's nominal terminal condition read from observations ``(..., n)``:
        ``(X_goal - X_v (..., 3) [ft], V_f - V_v (..., 3) [ft/s], T (...) [s])`` (relative
        velocity, as ``guidance.lq_cost_to_go`` takes it: the opposite sign of
        ``TerminalProblem.dvel``)."""
        raise NotImplementedError(f"the {self.mission.name} mission has no goal")

    def cost_to_go(self, obs: NDArray[np.floating]) -> NDArray[np.float64]:
        """The LQ cost to go J* (eq. 19) of the mission's goal as the observations ``(..., n)``
        estimate it, on the controlled axes (the potential of ``train.wrappers``' shaping)."""
        m = self.mission
        rel, vel_error, T = self.goal(np.asarray(obs, dtype=np.float64))
        return guidance.lq_cost_to_go(rel, vel_error, T, m.sx, m.sv, m.axis_mask)

    # ----------------------------------------------------------------------------------------
    # perfect information: the oracle bound (reads the truth; never a policy's input)
    # ----------------------------------------------------------------------------------------
    def truth_observation(
        self, obs: NDArray[np.floating], position: Array, velocity: Array, points: Array,
        point_velocities: Array | None,
    ) -> NDArray[np.float64]:  # fmt: skip
        """Observations ``(B, n)`` with the estimates replaced by the true relative states (the
        oracle's input: the paper's law on perfect information), from X_v, V_v ``(B, 3)`` and
        the points' positions and velocities ``(B, P, 3)`` [ft, ft/s].

        Raises:
            NotImplementedError: the mission has no LQ bound (the base problem).
        """
        raise NotImplementedError(self._no_bound())

    def lq_bound(
        self, time: float, position: Array, velocity: Array, points: Array,
        point_velocities: Array | None,
    ) -> NDArray[np.float64]:  # fmt: skip
        """The smallest cost to go any policy can reach from the true state at ``time`` [s]
        (``guidance.zoh_lq_bound``), shape ``(B,)``; arguments as ``truth_observation``.

        Raises:
            NotImplementedError: the mission has no LQ bound.
        """
        raise NotImplementedError(self._no_bound())

    def lq_oracle_accel(
        self, time: Any, position: Array, velocity: Array, points: Array,
        point_velocities: Array | None,
    ) -> NDArray[np.float64]:  # fmt: skip
        """The optimal acceleration [ft/s^2] ``(B, 3)`` of the sampled LQ problem from the true
        state (``guidance.zoh_lq_gain``): the control that attains ``lq_bound`` when a_max
        does not bind; ``time`` [s] ``(B,)``, the rest as ``truth_observation``.

        Raises:
            NotImplementedError: the mission has no LQ bound.
        """
        raise NotImplementedError(self._no_bound())

    def _no_bound(self) -> str:
        return f"the {self.mission.name} mission has no perfect-information bound"
