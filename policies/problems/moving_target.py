"""The moving target's problem for the laws: the rendezvous' with the 6-state [X; V] estimate,
the closing velocity -V_hat and the covariance's cross blocks for the one-step-ahead law."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from policies.problems.base import TerminalProblem
from policies.problems.rendezvous import RendezvousProblem
from vision_guidance_env.layout import COV6_INDEX
from vision_guidance_env.missions import MovingTarget
from vision_guidance_env.ops import Ops

_XV = [COV6_INDEX.index((i, 3 + j)) for i in range(3) for j in range(3)]  # P_XV row-major
_VV = [COV6_INDEX.index(ij) for ij in ((3, 3), (4, 4), (5, 5), (3, 4), (3, 5), (4, 5))]


class MovingTargetProblem(RendezvousProblem):
    """The moving target's terminal problem (eq. 7 on [X; V]: the aim point X_hat, the
    closing velocity -V_hat) and the rendezvous' LQ bound on the true relative state."""

    mission: MovingTarget

    def __init__(self, mission: MovingTarget) -> None:
        super().__init__(mission)
        lay = mission.layout.slices
        self._starts = tuple(
            lay[k].start
            for k in ("estimate", "velocity_estimate", "covariance", "velocity", "time_to_go")
        ) + (lay["boresight"].start,)

    def terminal_problem(
        self, o: Sequence, ops: Ops, margin: float = 0.0, confidence: float = 0.0
    ) -> TerminalProblem:
        m = self.mission
        i, w, c, v, t, b = self._starts
        est = (o[i], o[i + 1], o[i + 2])  # X_hat [ft]
        closing = (-o[w], -o[w + 1], -o[w + 2])  # V_v - V_t estimated: -V_hat [ft/s]
        vel = (o[v], o[v + 1], o[v + 2])  # V_v [ft/s]
        T = o[t]  # [s]
        pxx = (o[c], o[c + 1], o[c + 2], o[c + 6], o[c + 7], o[c + 11])  # P_XX (COV_INDEX)
        cross = (tuple(o[c + k] for k in _XV), tuple(o[c + k] for k in _VV))
        # positional: rel, dvel (V_v - V_t), T, sx, sv, T_episode, velocity, estimate,
        # covariance, active, gimbal, gimbal_ok, boresight, closing_velocity, cross
        return TerminalProblem(
            est, closing, T, m.sx, m.sv, T, vel, est, pxx, True, est, True,
            (o[b], o[b + 1], o[b + 2]), closing, cross,
        )  # fmt: skip

    def goal(self, o: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...]:
        lay = self.mission.layout
        return (
            o[..., lay["estimate"]], o[..., lay["velocity_estimate"]],
            o[..., lay["time_to_go"].start],
        )  # fmt: skip
