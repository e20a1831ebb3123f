"""The oracle bound: the paper's LQ terminal law on the TRUE state (perfect information).

It reads the env's truth, so it is a bound, not a benchmark policy: no agent or wrapper can use
it (it is not among ``POLICY_NAMES`` and has no observation-only ``predict``), and tables label
it as a bound. ``OracleBound(env)`` takes the env whose truth it reads (a single env, a native
batched env, or wrappers of them); ``attach(env)`` re-targets it (the evaluation harness does so
for each env it runs). Its ``predict(obs)`` replaces the observation's estimates by the true
relative states (``Mission.truth_observation``) and applies the estimated-optimal law to that:
the same action EO takes when its estimate is the truth.

The missions with an LQ terminal goal have it (the rendezvous, the moving target); the obstacle
mission's collision cone is no LQ problem, so there is no bound to read there.
``Mission.lq_bound`` gives the smallest cost any policy can reach from a true state (the
sampled LQ problem solved exactly); the oracle's own cost is within about 1e-3 of it.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from policies.scripted import EstimatedOptimalPolicy, mission_of

ORACLE_NAME = "oracle"
ORACLE_LABEL = "oracle (bound: reads the truth)"
"""How tables name the oracle."""


class OracleBound:
    """The LQ law on the true state of the env it is attached to (see the module docstring).

    Raises:
        ValueError: the env's mission has no perfect-information bound (the obstacle mission).
    """

    name = ORACLE_NAME
    reads_truth = True

    def __init__(self, env: Any) -> None:
        self.mission = mission_of(env)
        try:
            self.mission.lq_bound(
                0.0, np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, self.mission.n_points, 3)),
                np.zeros((1, self.mission.n_points, 3)) if self.mission.moving_points else None,
            )  # fmt: skip
        except NotImplementedError:
            raise ValueError(
                f"policy 'oracle' needs an LQ terminal goal; the {self.mission.name} mission has "
                "none (its collision cone is no LQ problem): no bound to read"
            ) from None
        self.eo = EstimatedOptimalPolicy(self.mission)
        self.env: Any = None
        self.attach(env)

    def attach(self, env: Any) -> None:
        """Read the truth of ``env`` from now on (single or batched, wrappers allowed)."""
        self.env = getattr(env, "unwrapped", env)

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
        """EO's action on the observation with its estimates replaced by the truth of the
        attached env (``(n,)`` or ``(B, n)``, B = the env's batch)."""
        obs = np.asarray(observation, dtype=np.float64)
        single = obs.ndim == 1
        _, position, velocity, points, point_velocities = self._truth()
        true_obs = self.mission.truth_observation(
            obs[None] if single else obs, position, velocity, points, point_velocities
        )
        action, _ = self.eo.predict(true_obs)
        return (action[0] if single else action), state
