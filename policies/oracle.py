"""The oracle bound: the optimal law of the sampled LQ problem on the TRUE state.

It reads the env's truth, so it is a bound, not a benchmark policy: no agent or wrapper can use
it (it is not among ``POLICY_NAMES``), and tables label it as a bound. ``OracleBound(env)``
takes the env whose truth it reads (a vision-guidance single env or its native batched env,
gymnasium wrappers allowed; SB3 VecEnvs, whose observations may be normalised, are refused);
``attach(env)`` re-targets it (the evaluation harness does so for each env it runs).

Its ``predict(obs)`` ignores the observation's estimates and applies, to the true relative state,
the optimal feedback of the problem the env poses (``Problem.lq_oracle_accel``: piecewise-constant
accelerations over the env's steps, the control cost integrated over each step, the terminal cost of
eq. 7; ``guidance.zoh_lq_gain``). Where a_max does not bind it attains ``Problem.lq_bound``
(``policies.problems``), the smallest cost any policy can reach from the episode's true initial
state. The paper's LQ law (EO) fed the truth is its continuous-time counterpart: at the default step
it costs within 1e-4 of the bound, more at coarse steps (1.18x at d = 0.3 s, t_f = 1 s), which is
why the bound is the sampled law.

The missions with an LQ terminal goal have it (the rendezvous, the moving target); the obstacle
mission's collision cone is no LQ problem, so there is no bound to read there.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from policies.problems import problem_of
from policies.scripted import mission_of

ORACLE_NAME = "oracle"
ORACLE_LABEL = "oracle (bound: reads the truth)"
"""How tables name the oracle."""


class OracleBound:
    """The sampled LQ optimum on the true state of the env it is attached to (see the module
    docstring).

    Raises:
        ValueError: the env's mission has no perfect-information bound (the obstacle mission).
        TypeError: the env is not a vision-guidance env or its native batched env.
    """

    name = ORACLE_NAME
    reads_truth = True

    def __init__(self, env: Any) -> None:
        self.mission = mission_of(env)
        self.problem = problem_of(self.mission)
        n = self.mission.n_points
        try:
            self.problem.lq_bound(
                0.0, np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, n, 3)),
                np.zeros((1, n, 3)) if self.mission.moving_points else None,
            )  # fmt: skip
        except NotImplementedError:
            raise ValueError(
                f"policy 'oracle' needs an LQ terminal goal; the {self.mission.name} mission has "
                "none (its collision cone is no LQ problem): no bound to read"
            ) from None
        self._axes = list(self.mission.controlled_axes)
        self.env: Any = None
        self.attach(env)

    def attach(self, env: Any) -> None:
        """Read the truth of ``env`` from now on (a single env or the native batched env,
        gymnasium wrappers allowed).

        Raises:
            TypeError: another kind of env (an SB3 VecEnv: its observations may be
                normalised, and its truth is not this env's).
        """
        base = getattr(env, "unwrapped", env)
        if not (hasattr(base, "vehicle_and_points") or hasattr(base, "truth")):
            raise TypeError(
                "the oracle reads the truth of a vision-guidance env or of its native batched "
                f"env, got {type(env).__name__}"
            )
        self.env = base

    def _truth(self) -> tuple:
        env = self.env
        if hasattr(env, "vehicle_and_points"):  # the native batched env
            return env.vehicle_and_points()
        t = env.truth()  # a single env
        return (
            np.array([t.time]), t.position[None], t.velocity[None], t.points[None],
            None if t.point_velocities is None else t.point_velocities[None],
        )  # fmt: skip

    def predict(
        self,
        observation: NDArray[np.floating],
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[NDArray[np.float32], Any]:
        """The optimal action on the truth of the attached env, in [-1, 1]: ``(n_act,)`` for
        one observation ``(n,)``, ``(B, n_act)`` for a batch (B = the env's batch); the
        observation itself is not read."""
        single = np.ndim(observation) == 1
        accel = self.problem.lq_oracle_accel(*self._truth())
        action = np.clip(accel[:, self._axes] / self.mission.a_max, -1.0, 1.0).astype(np.float32)
        return (action[0] if single else action), state
