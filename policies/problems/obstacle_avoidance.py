"""The obstacle mission's problem for the laws (paper V.B): the waypoint law (eq. 43) or, when
the collision cone finds a detected obstacle critical, the aiming point's (eq. 44)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from policies.problems.base import Problem, TerminalProblem
from vision_guidance_env import guidance
from vision_guidance_env.missions import ObstacleAvoidance
from vision_guidance_env.ops import Ops, Real


class ObstacleAvoidanceProblem(Problem):
    """The waypoint's terminal problem and the paper's collision-cone decision (Fig. 8): the
    closest detected obstacle whose cone the velocity enters is avoided through its aiming
    point, and its EKF is the one the one-step-ahead maneuver informs. No LQ bound."""

    mission: ObstacleAvoidance

    def __init__(self, mission: ObstacleAvoidance) -> None:
        super().__init__(mission)
        lay = mission.layout.slices
        self._starts = tuple(
            lay[k].start for k in ("velocity", "waypoint", "time_to_go", "boresight")
        )
        self._obstacle_starts = tuple(
            tuple(lay[f"obstacle{i}_{k}"].start for k in ("detected", "estimate", "covariance"))
            for i in range(mission.n_points)
        )  # observation indices the laws read (looked up once: a lookup costs ~0.1 us)

    def terminal_problem(
        self, o: Sequence, ops: Ops, margin: float = 0.0, confidence: float = 0.0
    ) -> TerminalProblem:
        """The waypoint law's problem (eq. 43) or, when a detected obstacle's estimate is
        critical by the collision cone, the aiming point's (eq. 44) for the closest critical
        one, whose EKF the one-step-ahead maneuver then uses. With ``confidence`` k > 0 each
        obstacle's cone is that of its near point, the estimate moved k sigma nearer along its
        line of sight (``guidance.near_point``; ours)."""
        m = self.mission
        v, w, t, b = self._starts
        vel = (o[v], o[v + 1], o[v + 2])  # V_v [ft/s]
        wp = (o[w], o[w + 1], o[w + 2])  # X_wp - X_v [ft]
        T_wp = o[t]  # [s]
        radius = m.d_min + margin  # [ft]
        avoid = False
        best = np.inf
        aim = (0.0, 0.0, 0.0)
        avoided_est = (0.0, 0.0, 0.0)  # X_hat_obs - X_v [ft]
        avoided_cov = (0.0,) * 6
        for i_det, e, c in self._obstacle_starts:
            det = o[i_det] > 0.5
            if not ops.any(det):
                continue
            est = (o[e], o[e + 1], o[e + 2])
            dist = ops.sqrt(est[0] * est[0] + est[1] * est[1] + est[2] * est[2])
            cone_point = est
            if confidence > 0.0:  # the chance-constrained cone (ours)
                cone_point = guidance.near_point(est, tuple(o[c : c + 6]), radius, confidence, ops)
            critical, aim_i = guidance.collision_cone_components(cone_point, vel, radius, wp, ops)
            critical = critical & det & (aim_i[0] > 0.0)
            closer = critical & (dist < best)  # the closest critical one (the first on ties)
            best = ops.where(closer, dist, best)
            aim = ops.select(closer, aim_i, aim)
            avoided_est = ops.select(closer, est, avoided_est)
            avoided_cov = ops.select(closer, tuple(o[c : c + 6]), avoided_cov)
            avoid = avoid | critical
        gimbal: tuple = (0.0, 0.0, 0.0)
        gimbal_ok: Real = False
        if m.camera_mode == "gimbal":  # the point the gimbal follows (the env's rule)
            estimates, detected = [], []
            for i_det, e, _ in self._obstacle_starts:
                estimates.append((o[e], o[e + 1], o[e + 2]))
                detected.append(o[i_det] > 0.5)
            gimbal, gimbal_ok = m.gimbal_target(estimates, detected, estimates, ops)
        # aim point reached when X_v,x = X_ap,x (eq. 44): T_ap = t_ap - t_k [s]
        T_ap = ops.where(avoid, aim[0], 0.0) / m.u
        where = ops.where
        # positional (keywords cost ~0.5 us more): rel, dvel (V_v - V_f on Y and Z, V_f =
        # [u, 0, 0], eq. 43), T, sx, sv, T_episode, velocity, estimate, covariance, active,
        # gimbal, gimbal_ok, boresight
        return TerminalProblem(
            (0.0, where(avoid, aim[1], wp[1]), where(avoid, aim[2], wp[2])),
            (0.0, vel[1], vel[2]),
            where(avoid, T_ap, T_wp), where(avoid, m.sx_ap, m.sx),
            where(avoid, m.sv_ap, m.sv), T_wp, vel, avoided_est, avoided_cov, avoid,
            gimbal, gimbal_ok, (o[b], o[b + 1], o[b + 2]),
        )  # fmt: skip

    def goal(self, o: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...]:
        lay = self.mission.layout
        vel_error = np.asarray(self.mission.final_velocity) - o[..., lay["velocity"]]  # V_f - V_v
        return o[..., lay["waypoint"]], vel_error, o[..., lay["time_to_go"].start]
