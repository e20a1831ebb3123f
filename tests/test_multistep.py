"""The multi-step dual-control laws (``msa``, ``msa20``): gradients, the reduction to OSA, the
predicted information against the EKF, batched against single, and the cost they reach."""

from __future__ import annotations

import dataclasses
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import vision_guidance_env  # noqa: F401
from policies import POLICY_NAMES, make_policy
from policies.multistep import (
    GRAD_TOL,
    MSA_BLOCKS,
    MSA_SHORT_HORIZON,
    NB_MAX,
    MultiStepPolicy,
    Objective,
    block_index,
    make_plan,
    minimise,
    shift_maps,
)
from policies.problems import problem_of
from tests.cli_runner import run_cli
from tests.extras import needs_plot
from train.evaluate import run_batch
from vision_guidance_env import camera, guidance
from vision_guidance_env.filters import ekf

RDV = "VisionGuidance/Rendezvous-v0"
MT = "VisionGuidance/MovingTarget-v0"


def _objective(
    env: gym.Env, obs: np.ndarray, horizon: int | None = None
) -> tuple[MultiStepPolicy, Objective]:
    """The msa objective of one observation (a batch of one)."""
    policy = make_policy("msa" if horizon is None else "msa20", env)
    assert isinstance(policy, MultiStepPolicy)
    o = np.asarray(obs, dtype=float)[None]
    lay = policy.layout.slices
    rel, vel = o[:, lay["estimate"]], o[:, lay["velocity"]]
    cov = tuple(o[:, lay["covariance"].start + i] for i in range(6))
    plan = policy.plan(float(o[0, lay["time_to_go"].start]))
    attitude = policy._attitudes(plan, rel, vel, o[:, lay["boresight"]])
    return policy, Objective(plan, rel, vel, cov, attitude, policy.mission)


def _observation_after(env: gym.Env, steps: int, seed: int) -> np.ndarray:
    policy = make_policy("osa", env)
    obs, _ = env.reset(seed=seed)
    for _ in range(steps):
        obs, *_ = env.step(policy.predict(obs)[0])
    return obs


def _assert_gradient_is_central_differences(objective: Objective) -> np.ndarray:
    """The analytic gradient at random maneuvers (seed 0) against central differences (step
    1e-5) to 1e-5; the maneuvers."""
    theta = np.random.default_rng(0).normal(0.0, 0.5, size=(1, 3, objective.plan.n_blocks))
    _, grad = objective(theta)
    assert grad is not None
    fd = np.zeros_like(theta)
    h = 1e-5
    for index in np.ndindex(theta.shape):
        e = np.zeros_like(theta)
        e[index] = h
        fd[index] = (objective(theta + e, False)[0] - objective(theta - e, False)[0])[0] / (2 * h)
    np.testing.assert_allclose(grad, fd, rtol=1e-5, atol=1e-6 * np.abs(fd).max())
    return theta


@pytest.mark.parametrize(
    "kwargs",
    [
        {},
        {"camera": "los0", "scenario": "random"},
        {"camera": "velocity", "fov_deg": 30.0},
        {"camera": "gimbal", "scenario": "random"},
        {"fov_deg": 12.0, "scenario": "random", "a_max": 0.5},  # FOV gate and the soft bound
    ],
)
def test_the_analytic_gradient_equals_central_differences(kwargs: dict) -> None:
    env = gym.make(RDV, **kwargs)
    _, objective = _objective(env, _observation_after(env, 40, seed=2))
    theta = _assert_gradient_is_central_differences(objective)
    if kwargs.get("a_max") == 0.5:  # the soft bound is active somewhere on the rollout
        a = objective.a_free + theta @ objective.plan.accel[:, 2:].T
        assert np.abs(a).max() > 0.5


@pytest.mark.parametrize("seed", [3, 4])
def test_one_block_of_one_step_is_osa(seed: int) -> None:
    """One block of one step, the information of the next measurement only: the Hessian of the
    control + J* part is OSA's B_{k+1} = beta / Lambda (eq. 36, 37; the sampled EO tail against
    the continuous value: 1e-5), and the first quasi-Newton step on the information term is
    OSA's Delta_a (to the same 1e-5)."""
    env = gym.make(RDV, scenario="random")
    m = env.unwrapped.mission
    eo, osa = make_policy("eo", env), make_policy("osa", env)
    obs, _ = env.reset(seed=seed)
    for k in range(60):
        if k % 10 == 0:
            o = np.asarray(obs, dtype=float)[None]
            T = float(o[0, 12])
            T1 = T - m.dt
            plan = make_plan(m.step_durations(T), T, m.sx, m.sv, horizon=1)
            assert plan.n_blocks == 1
            b = guidance.osa_beta(T1, m.dt, m.sx, m.sv) / guidance.lq_lambda(T1, m.sx, m.sv)
            np.testing.assert_allclose(plan.hessian[0, 0], b, rtol=1e-5)
            w1 = guidance.osa_s(T1, m.sx, m.sv) / guidance.lq_lambda(T1, m.sx, m.sv)
            beta = np.zeros_like(plan.beta)
            beta[0] = 0.5 * w1  # J's information term: -1/2 w(T1) tr(P_0 - P_1)
            rel, vel = o[:, 0:3], o[:, 9:12]
            cov = tuple(o[:, 3 + i] for i in range(6))
            zero = np.zeros((1, 3, 1))
            g_info = Objective(dataclasses.replace(plan, beta=beta), rel, vel, cov, None, m)(zero)
            g_none = Objective(dataclasses.replace(plan, beta=0 * beta), rel, vel, cov, None, m)(
                zero
            )
            assert g_info[1] is not None and g_none[1] is not None
            step = -(g_info[1] - g_none[1])[0, :, 0] * plan.hessian_inv[0, 0]
            reference = osa.acceleration(o)[0] - eo.acceleration(o)[0]
            assert np.abs(reference).max() > 1e-3
            np.testing.assert_allclose(step, reference, rtol=1e-5, atol=1e-8)
        obs, *_ = env.step(osa.predict(obs)[0])


def _assert_the_recorded_covariance_is(objective: Objective, p0: tuple, update: Any) -> None:
    """Roll the filter's own recursion ``update(x, p, att, d) -> p`` (no innovation) from
    ``p0`` along the objective's predicted means (random maneuvers, seed 1) and compare it
    with the recorded P_n wherever the gate is 1 (more than 100 nodes)."""
    theta = np.random.default_rng(1).normal(0.0, 0.3, size=(1, 3, objective.plan.n_blocks))
    objective(theta, gradient=False, record=True)
    rec = objective.recorded
    position, cov, gate = rec["position"][0], rec["covariance"], rec["gate"][0]
    L = objective.attitude
    p, checked = p0, 0
    for n, d in enumerate(objective.plan.durations):
        att = camera.IDENTITY_ROWS if L is None else tuple(L[0, n].ravel())
        p = update(tuple(position[:, n + 1]), p, att, float(d))
        if gate[n] == 1.0:
            np.testing.assert_allclose(
                p, [c[0, n] for c in cov], rtol=1e-6, atol=1e-9 * max(abs(v) for v in p)
            )
            checked += 1
        else:  # the gate's last nodes: continue the recursion from the predicted value
            p = tuple(float(c[0, n]) for c in cov)
    assert checked > 100


@pytest.mark.parametrize("camera_mode", ["inertial", "velocity"])
def test_the_predicted_information_is_the_ekf_covariance_recursion(camera_mode: str) -> None:
    """P_n = Y_n^-1 equals the EKF's covariance after an update at each predicted mean (the
    filter's own U D U^T update, no innovation), wherever the gate is 1."""
    env = gym.make(RDV, camera=camera_mode, scenario="random")
    _, objective = _objective(env, _observation_after(env, 20, seed=5))
    sigma = env.unwrapped.mission.sigma

    def update(x: tuple, p: tuple, att: tuple, d: float) -> tuple:
        _, h1, h2, *_ = camera.measurement_rows(x, att)
        return ekf.update_components(x, p, (h1, h2), att, sigma)[1]

    _assert_the_recorded_covariance_is(objective, _inv6(objective.y0), update)


def _inv6(y: tuple) -> tuple:
    """P_0 back from Y_0 (6 entries of a batch of one)."""
    a, d, f, b, c, g = (float(v[0]) for v in y)
    M = np.linalg.inv(np.array([[a, b, c], [b, d, g], [c, g, f]]))
    return (M[0, 0], M[1, 1], M[2, 2], M[0, 1], M[0, 2], M[1, 2])


def test_the_blocks_cover_the_maneuver_horizon() -> None:
    assert list(block_index(20, None)) == [0, 1, 2, 2, 3, 3, 3, 3] + [4] * 8 + [5] * 4
    assert list(block_index(3, None)) == [0, 1, 2]
    short = block_index(200, MSA_SHORT_HORIZON)
    assert np.all(short[MSA_SHORT_HORIZON:] == -1) and short[MSA_SHORT_HORIZON - 1] == 5
    assert np.all(block_index(200, None) >= 0)
    assert len(MSA_BLOCKS) + 1 == block_index(200, None).max() + 1


def test_newton_converges_from_delta_zero() -> None:
    env = gym.make(RDV)
    _, objective = _objective(env, _observation_after(env, 5, seed=0))
    start, _ = objective(np.zeros((1, 3, objective.plan.n_blocks)), gradient=False)
    solution = minimise(objective, 1)
    assert solution.cost[0] < start[0] - 1.0  # the paper start: information worth buying
    cost, grad = objective(solution.theta)
    assert grad is not None
    np.testing.assert_allclose(cost, solution.cost)
    assert solution.converged[0]
    assert np.abs(grad).max() <= GRAD_TOL * (1.0 + abs(cost[0]))
    assert 1 <= solution.iterations[0] <= 20


@pytest.mark.parametrize(("env_id", "name"), [(RDV, "msa"), (RDV, "msa20"), (MT, "msa")])
def test_batched_equals_single(env_id: str, name: str) -> None:
    """The batched decision equals the single ones in every action, bit for bit (the compiled
    solve runs each env alone), memoryless and warm-started (each row with its own state):
    each converges."""
    vec = gym.make_vec(
        env_id, num_envs=4, vectorization_mode="vector_entry_point", scenario="random"
    )
    policy = make_policy(name, vec)
    assert isinstance(policy, MultiStepPolicy)
    obs, _ = vec.reset(seed=7)
    state = None
    for _ in range(30):
        action, state = policy.predict(obs, state)
        obs, *_ = vec.step(action)
    assert state is not None
    for rows_state in (None, state):
        batched = policy.predict(obs, rows_state)[0]
        assert policy.converged.all()
        single = []
        for i, o in enumerate(obs):
            one = None if rows_state is None else tuple(a[i : i + 1] for a in rows_state)
            single.append(policy.predict(o, one)[0])
            assert policy.converged[0] and policy.warm[0] == (rows_state is not None)
        np.testing.assert_array_equal(batched, np.stack(single))


def _episode_decisions(
    env_id: str, name: str, seed: int, every: int, **kwargs: Any
) -> list[tuple[np.ndarray, Any, Any]]:
    """``(obs, state before, state after)`` of every ``every``-th decision of a warm-started
    episode of the law ``name`` (single env)."""
    env = gym.make(env_id, **kwargs)
    policy = make_policy(name, env)
    obs, _ = env.reset(seed=seed)
    state, start, out, k, done = None, np.ones(1, bool), [], 0, False
    while not done:
        action, new_state = policy.predict(obs, state, start)
        if k % every == every - 1:
            out.append((obs, state, new_state))
        state, start = new_state, np.zeros(1, bool)
        obs, _, terminated, truncated, _ = env.step(action)
        done = terminated or truncated
        k += 1
    return out


@pytest.mark.parametrize(("env_id", "name"), [(RDV, "msa"), (RDV, "msa20"), (MT, "msa")])
def test_warm_started_and_memoryless_plans_agree(env_id: str, name: str) -> None:
    """Along a warm-started episode, the memoryless decision (state None, from Delta = 0)
    and the warm-started one (the previous plan one step on) both converge and reach the
    same plan, every block's Delta to 1e-6 ft/s^2; on the moving target, whose J has several
    local minima, at least 4 of the 11 checked decisions, the others another minimum whose J
    is at most 1 % above the memoryless one (measured: from 0.15 % above it to 1/200 of it)."""
    env = gym.make(env_id, scenario="random")
    policy = make_policy(name, env)
    assert isinstance(policy, MultiStepPolicy)
    same = other = 0
    for obs, before, after in _episode_decisions(env_id, name, 3, 17, scenario="random"):
        policy.predict(obs, before, np.zeros(1, bool))
        assert policy.warm[0] and policy.converged[0]
        warm_cost = policy.cost[0]
        _, cold = policy.predict(obs)
        assert not policy.warm[0] and policy.converged[0]
        if np.abs(after[0] - cold[0]).max() <= 1e-6:
            same += 1
        else:
            assert env_id == MT and warm_cost < 1.01 * policy.cost[0], (warm_cost, policy.cost)
            other += 1
    assert same + other == 11 and same >= (11 if env_id == RDV else 4), (same, other)


@pytest.mark.slow
@pytest.mark.parametrize("env_id", [RDV, MT])
def test_tightening_the_tolerance_100x_moves_no_action(env_id: str) -> None:
    """``GRAD_TOL`` is tight enough: solved to GRAD_TOL / 100 from the same start, no action
    (Delta_1 / a_max) moves by more than 1e-6; both solves converge."""
    import policies.multistep as multistep

    vec = gym.make_vec(
        env_id, num_envs=6, vectorization_mode="vector_entry_point", scenario="random"
    )
    policy = make_policy("msa", vec)
    assert isinstance(policy, MultiStepPolicy)
    a_max = policy.mission.a_max
    built: list[Objective] = []
    original = multistep.minimise_compiled

    def capture(objective: Objective, *args: Any) -> Any:
        built.append(objective)
        return original(objective, *args)

    obs, _ = vec.reset(seed=21)
    state, moved = None, []
    for k in range(120):
        if k % 30 == 10:
            built.clear()
            multistep.minimise_compiled = capture  # type: ignore[assignment]
            try:
                policy.predict(obs)
            finally:
                multistep.minimise_compiled = original
            (objective,) = built
            loose = original(objective, 6)
            tight = original(objective, 6, tol=GRAD_TOL / 100)
            assert loose.converged.all() and tight.converged.all()
            moved.append(np.abs(loose.theta[:, :, 0] - tight.theta[:, :, 0]).max() / a_max)
        action, state = policy.predict(obs, state)
        obs, *_ = vec.step(action)
    assert len(moved) == 4 and max(moved) <= 1e-6, moved


def test_the_shift_maps_resample_the_previous_plan() -> None:
    """One step on, the warm start is the previous per-step maneuver profile (less its first
    step) averaged over the new blocks, and A gives the old first step (now past) nothing."""
    m = gym.make(RDV).unwrapped.mission
    for horizon, T in ((None, 20.0), (MSA_SHORT_HORIZON, 20.0), (None, 1.75)):
        old = make_plan(m.step_durations(T), T, m.sx, m.sv, horizon)
        new = make_plan(m.step_durations(T - m.dt), T - m.dt, m.sx, m.sv, horizon)
        maps = shift_maps(old, new, m.dt)
        assert maps is not None
        M, A = maps
        theta = np.random.default_rng(4).normal(size=old.n_blocks)
        profile = np.where(old.blocks >= 0, theta[old.blocks], 0.0)[1:]  # on the new steps
        assert len(profile) == len(new.durations)
        expected = [
            np.average(profile[new.blocks == b], weights=new.durations[new.blocks == b])
            for b in range(new.n_blocks)
        ]
        np.testing.assert_allclose(M @ theta, expected, rtol=1e-12)
        if horizon is None:  # within the horizon every new step had an old block
            np.testing.assert_allclose(M.sum(axis=1), 1.0, rtol=1e-12)
        assert np.all(A.sum(axis=1) <= 1.0 + 1e-12) and A[0].sum() == 0.0


@pytest.mark.parametrize("env_id", [RDV, MT])
def test_the_state_protocol(env_id: str) -> None:
    """SB3's ``predict(obs, state, episode_start)``: the state holds one plan per row;
    ``episode_start`` rows, ``state=None`` and a stale state start cold; a state of the
    wrong shape is refused; the other laws still return the state unchanged."""
    vec = gym.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point")
    policy = make_policy("msa", vec)
    assert isinstance(policy, MultiStepPolicy)
    first, _ = vec.reset(seed=1)
    action, state = policy.predict(first)
    assert not policy.warm.any()
    assert state is not None and [a.shape for a in state] == [
        (3, 3, NB_MAX), (3, 3 * NB_MAX, 3 * NB_MAX), (3,),
    ]  # fmt: skip
    obs, *_ = vec.step(action)
    policy.predict(obs, state, np.array([False, True, False]))
    assert list(policy.warm) == [True, False, True]
    policy.predict(obs, state)  # episode_start None: no row restarts
    assert policy.warm.all()
    policy.predict(obs[0], tuple(a[:1] for a in state), np.zeros(1, bool))
    assert policy.warm[0]
    policy.predict(first, state, np.zeros(3, bool))  # not the decision one step before
    assert not policy.warm.any()
    with pytest.raises(ValueError, match="state for 3 observation"):
        policy.predict(obs, tuple(a[:2] for a in state))
    with pytest.raises(ValueError, match="episode_start must have shape"):
        policy.predict(obs, state, np.zeros(2, bool))
    eo_state = (np.zeros(3),)
    assert make_policy("eo", vec).predict(obs, eo_state)[1] is eo_state


def test_run_batch_passes_the_state_and_the_episode_starts() -> None:
    """The batched evaluation loop hands each decision the state the previous one returned
    and, as episode_start, the rows whose episode ended on the previous step (all at the
    reset)."""
    vec = gym.make_vec(RDV, num_envs=2, vectorization_mode="vector_entry_point", t_f=1.0)
    eo = make_policy("eo", vec)
    seen: list[tuple[Any, np.ndarray]] = []

    class Recorder:
        def predict(
            self, obs: np.ndarray, state: Any = None, episode_start: Any = None,
            deterministic: bool = True,
        ) -> tuple[np.ndarray, Any]:  # fmt: skip
            seen.append((state, np.asarray(episode_start).copy()))
            return eo.predict(obs)[0], len(seen)

    run_batch(vec, Recorder(), 0)
    assert seen[0][0] is None and seen[0][1].tolist() == [True, True]
    assert [s for s, _ in seen[1:]] == list(range(1, len(seen)))
    assert not any(start.any() for _, start in seen[1:])
    assert len(seen) == 10  # t_f / dt decisions, the envs ending together


@pytest.mark.slow
@pytest.mark.parametrize(
    ("scenario", "ratio"), [("paper", 0.6), ("random", 0.6)]
)  # measured on 100 seeds: paper 5.46 / 12.1, random 6.73 / 18.5
def test_msa_costs_less_than_osa_and_eo(scenario: str, ratio: float) -> None:
    """Median J over 24 seeds: msa below ratio x the better of OSA and EO."""
    vec = gym.make_vec(RDV, num_envs=24, vectorization_mode="vector_entry_point", scenario=scenario)
    median = {}
    for name in ("eo", "osa", "msa"):
        cost = [ep["cost"] for ep in run_batch(vec, make_policy(name, vec), 5000)]
        median[name] = float(np.median(cost))
    assert median["msa"] < ratio * min(median["eo"], median["osa"]), median


def test_registered_and_refused_where_it_does_not_apply() -> None:
    assert "msa" in POLICY_NAMES and "msa20" in POLICY_NAMES
    with pytest.raises(ValueError, match="written for the rendezvous .* and the moving target"):
        make_policy("msa", gym.make("VisionGuidance/ObstacleAvoidance-v0"))
    make_policy("msa", gym.make(MT))  # the moving target: the 6-state problem
    with pytest.raises(ValueError, match="process_noise must be 0 for it, got 0.01"):
        make_policy("msa", gym.make(MT, process_noise=0.01))
    with pytest.raises(
        ValueError,
        match="'msa_net' is written for the rendezvous .a stationary point and the 3-state "
        "filter. and the moving target .a moving point and the 6-state filter.; the "
        "obstacle_avoidance mission is not",
    ):
        make_policy("msa_net", gym.make("VisionGuidance/ObstacleAvoidance-v0"))
    with pytest.raises(ValueError, match=r"unknown option\(s\) \['gradient'\] of policy 'msa'"):
        make_policy("msa", gym.make(RDV), gradient="fd")


@pytest.mark.slow
@needs_plot
def test_the_horizon_command_writes_its_table_and_figure(tmp_path) -> None:
    import csv

    out = tmp_path / "h"
    done = run_cli(
        "horizon", "--episodes", "2", "--horizons", "1", "3", "--out", str(out),
        cwd=tmp_path, timeout=300,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    rows = list(csv.DictReader((out / "horizon.csv").open()))
    assert [r["policy"] for r in rows[:5]] == [
        "oracle (bound: reads the truth)", "eo", "osa", "msa H=1", "msa H=3",
    ]  # fmt: skip
    assert len(rows) == 10 and (out / "horizon.png").stat().st_size > 10_000
    for r in rows:
        assert float(r["ci_low"]) <= float(r["median_J"]) <= float(r["ci_high"])
    bad = run_cli(
        "horizon", "--horizons", "0", "--out", str(tmp_path / "x"), cwd=tmp_path, timeout=120
    )
    assert bad.returncode == 2 and "--horizons must be whole steps >= 1" in bad.stderr
    assert not (tmp_path / "x").exists()


def test_the_horizon_option_is_checked() -> None:
    env = gym.make(RDV)
    assert make_policy("msa", env, horizon=5).horizon == 5
    for bad in (0, 2.5, True):
        with pytest.raises(ValueError, match="horizon must be a whole number of steps"):
            make_policy("msa", env, horizon=bad)
    with pytest.raises(ValueError, match="allowed: margin, horizon"):
        make_policy("msa", env, weights="x")


# --------------------------------------------------------------------------------------------
# The moving target: the 6-state [X; V] problem
# --------------------------------------------------------------------------------------------
def _objective6(env: gym.Env, obs: np.ndarray, horizon: int | None = None) -> Objective:
    """The moving target's msa objective of one observation (a batch of one), assembled from
    the mission's terminal problem as ``MultiStepPolicy.maneuver`` does."""
    policy = make_policy("msa", env, horizon=horizon)
    assert isinstance(policy, MultiStepPolicy)
    columns = list(np.asarray(obs, dtype=float)[:, None])
    p = problem_of(policy.mission).terminal_problem(columns, None)

    def stack(v: tuple) -> np.ndarray:
        return np.stack([np.asarray(e, dtype=float) for e in v], axis=1)

    rel, vel, bore = stack(p.rel), stack(p.dvel), stack(p.boresight)
    plan = policy.plan(float(np.asarray(p.T)[0]))
    attitude = policy._attitudes(plan, rel, vel, bore, stack(p.velocity) - vel)
    assert p.cross is not None
    cross = tuple(tuple(np.asarray(c, dtype=float) for c in b) for b in p.cross)
    cov = tuple(np.asarray(c, dtype=float) for c in p.covariance)
    return Objective(plan, rel, vel, cov, attitude, policy.mission, cross)


@pytest.mark.parametrize(
    "kwargs",
    [
        {},
        {"camera": "velocity", "fov_deg": 30.0, "scenario": "random"},
        {"camera": "gimbal", "sv": 0.0},
    ],
)
def test_moving_target_gradient_equals_central_differences(kwargs: dict) -> None:
    env = gym.make(MT, **kwargs)
    _assert_gradient_is_central_differences(_objective6(env, _observation_after(env, 40, seed=2)))


@pytest.mark.parametrize("camera_mode", ["inertial", "velocity"])
def test_moving_target_information_is_the_6_state_ekf_recursion(camera_mode: str) -> None:
    """P_n = Phi P0_n Phi^T equals the 6-state EKF's covariance (its own prediction and
    U D U^T update, no innovation) at each predicted mean, wherever the gate is 1."""
    env = gym.make(MT, camera=camera_mode, scenario="random")
    obs = _observation_after(env, 20, seed=5)
    lay = env.unwrapped.mission.layout.slices
    p0 = tuple(float(v) for v in np.asarray(obs, dtype=float)[lay["covariance"]])  # P_0
    sigma = env.unwrapped.mission.sigma

    def update(x: tuple, p: tuple, att: tuple, d: float) -> tuple:
        _, p = ekf.predict6_components((*x, 0.0, 0.0, 0.0), p, (0.0, 0.0, 0.0), d)
        _, h1, h2, *_ = camera.measurement_rows(x, att)
        return ekf.update6_components((*x, 0.0, 0.0, 0.0), p, (h1, h2), att, sigma)[1]

    _assert_the_recorded_covariance_is(_objective6(env, obs), p0, update)


def test_moving_target_objective_with_a_known_velocity_is_the_rendezvous() -> None:
    """With P_XV = P_VV = 0 (a known target velocity), the 6-state objective equals the
    3-state one, its value and its gradient (to 1e-7 and 1e-5: the floored eigenvalues of
    P_0 stand in for the zero velocity variance, multistep.EIGEN_FLOOR)."""
    env = gym.make(RDV, scenario="random", camera="velocity", fov_deg=40.0)
    obs = _observation_after(env, 30, seed=6)
    _, three = _objective(env, obs)
    lay = env.unwrapped.mission.layout.slices
    o = np.asarray(obs, dtype=float)[None]
    cov = tuple(o[:, lay["covariance"].start + i] for i in range(6))
    zero = np.zeros(1)
    cross = (tuple(zero for _ in range(9)), tuple(zero for _ in range(6)))
    six = Objective(
        three.plan, o[:, lay["estimate"]], o[:, lay["velocity"]], cov, three.attitude,
        env.unwrapped.mission, cross,
    )  # fmt: skip
    theta = np.random.default_rng(2).normal(0.0, 0.5, size=(1, 3, three.plan.n_blocks))
    c3, g3 = three(theta)
    c6, g6 = six(theta)
    assert g3 is not None and g6 is not None
    np.testing.assert_allclose(c6, c3, rtol=1e-7)
    np.testing.assert_allclose(g6, g3, rtol=1e-5, atol=1e-8 * np.abs(g3).max())


@pytest.mark.parametrize("seed", [3, 4])
def test_moving_target_one_block_of_one_step_is_osa(seed: int) -> None:
    """One block of one step with the next measurement's information only, weighed by
    Phi(d)^T W(T1) Phi(d): the first quasi-Newton step is the moving target's OSA Delta_a
    (S_XX = [P^- W P^-]_XX, ``guidance.osa_moving_weights``), to 1e-5."""
    env = gym.make(MT, scenario="random")
    m = env.unwrapped.mission
    eo, osa = make_policy("eo", env), make_policy("osa", env)
    obs, _ = env.reset(seed=seed)
    t_index = m.layout.slices["time_to_go"].start
    for k in range(60):
        if k % 10 == 0:
            o = np.asarray(obs, dtype=float)
            T = float(o[t_index])
            T1 = T - m.dt
            objective = _objective6(env, obs, horizon=1)
            plan = objective.plan
            assert plan.n_blocks == 1 and plan.elapsed[0] == pytest.approx(m.dt)
            wpp, wpv, wvv = guidance.osa_w_components(T1, m.sx, m.sv)
            tau = m.dt
            beta = [np.zeros_like(plan.beta) for _ in range(3)]
            beta[0][0] = 0.5 * wpp
            beta[1][0] = 0.5 * (tau * wpp + wpv)
            beta[2][0] = 0.5 * (tau * (tau * wpp + 2 * wpv) + wvv)
            zero = np.zeros((1, 3, 1))
            grads = []
            for b in (beta, [0 * v for v in beta]):
                objective.plan = dataclasses.replace(plan, beta=b[0], beta_pv=b[1], beta_vv=b[2])
                g = objective(zero)[1]
                assert g is not None
                grads.append(g)
            step = -(grads[0] - grads[1])[0, :, 0] * plan.hessian_inv[0, 0]
            reference = osa.acceleration(o[None])[0] - eo.acceleration(o[None])[0]
            assert np.abs(reference).max() > 1e-3
            np.testing.assert_allclose(step, reference, rtol=1e-5, atol=1e-8)
        obs, *_ = env.step(osa.predict(obs)[0])


@pytest.mark.slow
@pytest.mark.parametrize(
    ("scenario", "ratio"), [("paper", 0.2), ("random", 0.2)]
)  # measured on 100 seeds 5000-5099: paper 23.5 / 553, random 31.7 / 508
def test_moving_target_msa_costs_less_than_osa(scenario: str, ratio: float) -> None:
    """Median J over 8 seeds: msa below ratio x OSA's (EO is far above both)."""
    vec = gym.make_vec(MT, num_envs=8, vectorization_mode="vector_entry_point", scenario=scenario)
    median = {}
    for name in ("osa", "msa"):
        cost = [ep["cost"] for ep in run_batch(vec, make_policy(name, vec), 5000)]
        median[name] = float(np.median(cost))
    assert median["msa"] < ratio * median["osa"], median


@pytest.mark.parametrize("env_id", [RDV, MT])
def test_the_chunked_objective_is_the_whole_batch_objective(env_id: str) -> None:
    """Objective evaluates ``CHUNK`` rows at a time (a speed trick): the same numbers, bit for
    bit, as one evaluation of the whole batch: every row, and a subset of rows (the line
    search's), cost and gradient."""
    import policies.multistep as multistep

    n = 2 * multistep.CHUNK + 5
    vec = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point",
                       scenario="random")  # fmt: skip
    osa = make_policy("osa", vec)
    obs, _ = vec.reset(seed=11)
    for _ in range(25):
        obs, *_ = vec.step(osa.predict(obs)[0])
    policy = make_policy("msa", vec)
    built: list[Objective] = []
    original = multistep.minimise_compiled

    def capture(objective: Objective, *args: object) -> object:
        built.append(objective)
        return original(objective, *args)

    multistep.minimise_compiled = capture  # type: ignore[assignment]
    try:
        policy.predict(obs)
    finally:
        multistep.minimise_compiled = original
    objective = built[0]
    rows = np.arange(objective.r_free.shape[0])
    theta = np.random.default_rng(3).normal(0.0, 0.4, (rows.size, 3, objective.plan.n_blocks))
    assert rows.size > multistep.CHUNK
    whole = objective.evaluate(theta)
    chunked = objective(theta)
    np.testing.assert_array_equal(chunked[0], whole[0])
    np.testing.assert_array_equal(chunked[1], whole[1])
    some = rows[::2]
    chunked_some = objective(theta[some], True, some)
    whole_some = objective.evaluate(theta[some], True, some)
    for a, b in zip(chunked_some, whole_some, strict=True):
        np.testing.assert_array_equal(a, b)


def test_the_moving_target_weights_are_phi_t_w_phi() -> None:
    """Plan's weights on P0_n: their sums from node n to the end are half of Phi(tau_n)^T
    W(T_n) Phi(tau_n)'s entries (eq. 29, ``guidance.osa_w_components``): XX w_pp, XV
    tau w_pp + w_pv, VV tau^2 w_pp + 2 tau w_pv + w_vv, tau_n the time from now."""
    from policies.multistep import _reverse_cumsum

    m = gym.make(MT).unwrapped.mission
    T = 13.7
    plan = make_plan(m.step_durations(T), T, m.sx, m.sv, None)
    times = T - np.cumsum(plan.durations)  # T_n at the nodes 1..K
    tau = T - times
    np.testing.assert_allclose(plan.elapsed, tau, rtol=1e-12)
    wpp, wpv, wvv = (np.asarray(v) for v in guidance.osa_w_components(times, m.sx, m.sv))
    np.testing.assert_allclose(2 * _reverse_cumsum(plan.beta), wpp, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(
        2 * _reverse_cumsum(plan.beta_pv), tau * wpp + wpv, rtol=1e-9, atol=1e-9
    )
    np.testing.assert_allclose(
        2 * _reverse_cumsum(plan.beta_vv), tau * (tau * wpp + 2 * wpv) + wvv, rtol=1e-9,
        atol=1e-9,
    )  # fmt: skip
