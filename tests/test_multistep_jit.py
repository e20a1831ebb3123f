"""msa's compiled solve (``policies.multistep_jit``) against its reference form in
``policies.multistep`` (``Objective.evaluate``, ``minimise``): the same J and gradient, the same
plans, and a batched decision that is the single decisions bit for bit."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import policies.multistep as multistep
import vision_guidance_env  # noqa: F401
from policies import make_policy, multistep_jit
from policies.multistep import Objective, compiled_problem, minimise, minimise_compiled

RDV = "VisionGuidance/Rendezvous-v0"
MT = "VisionGuidance/MovingTarget-v0"
CASES = [
    (RDV, {}),
    (RDV, {"camera": "velocity"}),
    (RDV, {"camera": "gimbal", "fov_deg": 30.0}),
    (MT, {}),
    (MT, {"camera": "gimbal", "fov_deg": 30.0}),
]
"""Each mission's default camera, and the gimbal camera with a field of view (the gate's FOV
part); the rendezvous' velocity camera. The 3-state problem on the rendezvous, the 6-state one
on the moving target."""


def _objectives(env_id: str, kwargs: dict[str, Any], every: int = 7, seed: int = 5) -> list[tuple]:
    """``(objective, n, theta0, hessian0)`` of every ``every``-th decision of a warm-started
    msa episode (random scenario), as ``maneuver`` builds them."""
    env = gym.make(env_id, scenario="random", **kwargs)
    policy = make_policy("msa", env)
    built: list[tuple] = []
    original = multistep.minimise_compiled

    def capture(objective: Objective, n: int, it: int, theta0: Any, hessian0: Any) -> Any:
        built.append((objective, n, theta0, hessian0))
        return original(objective, n, it, theta0, hessian0)

    multistep.minimise_compiled = capture  # type: ignore[assignment]
    try:
        obs, _ = env.reset(seed=seed)
        state, done = None, False
        while not done:
            action, state = policy.predict(obs, state)
            obs, _, terminated, truncated, _ = env.step(action)
            done = terminated or truncated
    finally:
        multistep.minimise_compiled = original
    assert len(built) > 20
    return built[::every]


@pytest.mark.parametrize(("env_id", "kwargs"), CASES)
def test_the_compiled_objective_is_the_reference_objective(env_id: str, kwargs: dict) -> None:
    """J and dJ/dDelta at random maneuvers, every node and gate branch: to 1e-12 relative."""
    rng = np.random.default_rng(0)
    checked = 0
    for objective, _, _, _ in _objectives(env_id, kwargs):
        nb = objective.plan.n_blocks
        theta = rng.normal(0.0, 2.0, (1, 3, nb))
        cost, grad = objective.evaluate(theta)
        assert grad is not None
        per_env, shared = compiled_problem(objective)
        rf, af, vf, y0, Lc, has_lc = per_env
        rg, ag, vg, d, beta, mask, par, six, tau, beta_pv, beta_vv = shared[:11]
        g = np.empty((3, nb))
        work = np.empty((d.size, multistep_jit.WORK_COLUMNS))
        c = multistep_jit._objective(
            theta[0], g, rf[0], af[0], vf[0], y0[0], Lc[0], has_lc, rg, ag, vg, d, beta, mask,
            par, six, tau, beta_pv, beta_vv, work, True,
        )  # fmt: skip
        c_only = multistep_jit._objective(
            theta[0], np.empty((3, nb)), rf[0], af[0], vf[0], y0[0], Lc[0], has_lc, rg, ag, vg,
            d, beta, mask, par, six, tau, beta_pv, beta_vv, work, False,
        )  # fmt: skip
        assert c == c_only and objective.six == (env_id == MT)
        np.testing.assert_allclose(c, cost[0], rtol=1e-12)
        np.testing.assert_allclose(g, grad[0], rtol=1e-10, atol=1e-12 * np.abs(grad).max())
        checked += 1
    assert checked >= 3


@pytest.mark.parametrize(("env_id", "kwargs"), CASES)
def test_the_compiled_solve_reaches_the_reference_plan(env_id: str, kwargs: dict) -> None:
    """From the same start (warm or cold) both solves converge, to J within 1e-12 relative;
    where the reference took at most 20 iterations, the compiled one takes as many give or
    take one (a long path, as a cold start on the moving target's plateau, goes its own way in
    rounding: measured 74 against 63 iterations to the same plan). Both then solved on to
    GRAD_TOL / 100 from where they stopped reach the same plan, every Delta to 1e-7 ft/s^2 (at
    GRAD_TOL itself the stopping rule leaves the plans up to about 2e-7 apart on the moving
    target's flat minima: measured 2.2e-7 with numpy 2.5)."""
    short_ones = 0
    tight = multistep.GRAD_TOL / 100.0
    for objective, n, theta0, hessian0 in _objectives(env_id, kwargs):
        ref = minimise(objective, n, multistep.MAX_ITERATIONS, theta0, hessian0)
        out = minimise_compiled(objective, n, multistep.MAX_ITERATIONS, theta0, hessian0)
        assert ref.converged.all() and out.converged.all()
        np.testing.assert_allclose(out.cost, ref.cost, rtol=1e-12)
        short = ref.iterations <= 20
        assert np.abs(out.iterations - ref.iterations)[short].max(initial=0) <= 1
        short_ones += int(short.sum())
        ref_on = minimise(objective, n, multistep.MAX_ITERATIONS, ref.theta, ref.hessian, tight)
        out_on = minimise_compiled(
            objective, n, multistep.MAX_ITERATIONS, out.theta, out.hessian, tight
        )
        assert ref_on.converged.all() and out_on.converged.all()
        np.testing.assert_allclose(out_on.theta, ref_on.theta, rtol=0.0, atol=1e-7)
    assert short_ones >= 3


def test_a_batched_compiled_decision_is_the_single_decisions_bit_for_bit() -> None:
    """The compiled solve runs each env alone: a batch of 8 rendezvous envs, warm-started along
    an episode, gives each env's single decision exactly."""
    vec = gym.make_vec(RDV, num_envs=8, vectorization_mode="vector_entry_point",
                       scenario="random")  # fmt: skip
    policy = make_policy("msa", vec)
    obs, _ = vec.reset(seed=2)
    state = None
    for k in range(60):
        action, new_state = policy.predict(obs, state)
        if k % 20 == 19:
            for i, o in enumerate(obs):
                one = None if state is None else tuple(a[i : i + 1] for a in state)
                single, single_state = policy.predict(o, one)
                np.testing.assert_array_equal(single, action[i])
                assert single_state is not None and new_state is not None
                np.testing.assert_array_equal(single_state[0][0], new_state[0][i])
        state = new_state
        obs, *_ = vec.step(action)


def test_the_compiled_solve_counts_its_work() -> None:
    """The iterations, the objective rows and the exact Hessians it reports are the reference
    form's on a cold start (Delta = 0, the exact Hessian first)."""
    objective, n, _, _ = _objectives(RDV, {}, every=1)[10]
    ref = minimise(objective, n)
    out = minimise_compiled(objective, n)
    free = int(multistep._free_directions(objective).sum())
    assert out.hessians >= 1 and out.evaluations >= 1 + free + out.iterations[0]
    assert out.iterations[0] == ref.iterations[0] and out.evaluations == ref.evaluations
