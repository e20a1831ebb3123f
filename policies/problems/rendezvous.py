"""The rendezvous' problem for the laws (paper V.A): meet the target at t_f with zero relative
velocity, the estimate X_hat its aim point; and its perfect-information LQ bound."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from policies.problems.base import Array, Problem, TerminalProblem
from vision_guidance_env import guidance
from vision_guidance_env.missions import Rendezvous
from vision_guidance_env.ops import Ops


class RendezvousProblem(Problem):
    """The rendezvous' terminal problem (eq. 33 with A = 0, B = I, x_f = 0: the estimate is the
    aim point, the time to go the episode's) and its LQ bound on the true state."""

    mission: Rendezvous

    def __init__(self, mission: Rendezvous) -> None:
        super().__init__(mission)
        self._oracle_gains: dict[float, tuple[float, float]] = {}  # time [s] -> (k_e, k_w)
        lay = mission.layout.slices
        self._starts = tuple(
            lay[k].start for k in ("estimate", "covariance", "velocity", "time_to_go", "boresight")
        )  # observation indices the laws read (looked up once: a lookup costs ~0.1 us)

    def terminal_problem(
        self, o: Sequence, ops: Ops, margin: float = 0.0, confidence: float = 0.0
    ) -> TerminalProblem:
        m = self.mission
        i, c, v, t, b = self._starts
        est = (o[i], o[i + 1], o[i + 2])  # X_hat [ft]
        vel = (o[v], o[v + 1], o[v + 2])  # V_v [ft/s]
        T = o[t]  # [s]
        cov = (o[c], o[c + 1], o[c + 2], o[c + 3], o[c + 4], o[c + 5])  # [ft^2]
        # positional: rel, dvel, T, sx, sv, T_episode, velocity, estimate, covariance, active,
        # gimbal, gimbal_ok, boresight (keywords cost ~0.5 us more)
        return TerminalProblem(
            est, vel, T, m.sx, m.sv, T, vel, est, cov, True, est, True,
            (o[b], o[b + 1], o[b + 2]),
        )  # fmt: skip

    def goal(self, o: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...]:
        lay = self.mission.layout
        vel = o[..., lay["velocity"]]
        return o[..., lay["estimate"]], -vel, o[..., lay["time_to_go"].start]  # V = -V_v

    def truth_observation(
        self, obs: NDArray[np.floating], position: Array, velocity: Array, points: Array,
        point_velocities: Array | None,
    ) -> NDArray[np.float64]:  # fmt: skip
        slices = self.mission.layout.slices
        out = np.array(obs, dtype=np.float64)
        out[:, slices["estimate"]] = points[:, 0, :] - position  # X = X_t - X_v
        if "velocity_estimate" in slices:  # the moving target: V = V_t - V_v
            assert point_velocities is not None
            out[:, slices["velocity_estimate"]] = point_velocities[:, 0, :] - velocity
        return out

    def _true_errors(
        self, position: Array, velocity: Array, points: Array, point_velocities: Array | None
    ) -> tuple[Array, Array]:
        """X_v - X_t and V_v - V_t ``(B, 3)`` [ft, ft/s] (V_t = 0 for a stationary target)."""
        target_velocity = 0.0 if point_velocities is None else point_velocities[:, 0, :]
        return position - points[:, 0, :], velocity - target_velocity

    def lq_bound(
        self, time: float, position: Array, velocity: Array, points: Array,
        point_velocities: Array | None,
    ) -> NDArray[np.float64]:  # fmt: skip
        m = self.mission
        e, w = self._true_errors(position, velocity, points, point_velocities)
        return guidance.zoh_lq_bound(e, w, m.step_durations(m.t_f - time), m.sx, m.sv, m.axis_mask)

    def lq_oracle_accel(
        self, time: Any, position: Array, velocity: Array, points: Array,
        point_velocities: Array | None,
    ) -> NDArray[np.float64]:  # fmt: skip
        m = self.mission
        e, w = self._true_errors(position, velocity, points, point_velocities)
        times = np.asarray(time, dtype=float).reshape(-1)
        gains = np.empty((len(times), 2))
        for t in np.unique(times):  # the envs of a batch share their times (one gain each)
            key = float(t)
            if key not in self._oracle_gains:  # the times repeat from episode to episode
                durations = m.step_durations(m.t_f - key)
                self._oracle_gains[key] = (
                    guidance.zoh_lq_gain(durations, m.sx, m.sv) if durations else (0.0, 0.0)
                )
            gains[times == t] = self._oracle_gains[key]
        return -(gains[:, :1] * e + gains[:, 1:] * w) * m.axis_mask
