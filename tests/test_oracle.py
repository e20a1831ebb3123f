"""The oracle bound: the LQ law on the true state, and the exact sampled-LQ minimum below which
no policy can go."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import vision_guidance_env  # noqa: F401
from policies import POLICY_NAMES, make_policy
from policies.oracle import ORACLE_LABEL, OracleBound
from policies.problems import problem_of
from tests.cli_runner import run_cli
from tests.extras import HAVE_TRAIN, needs_train
from train.evaluate import run_batch
from vision_guidance_env.guidance import zoh_lq_riccati

ROOT = Path(__file__).resolve().parents[1]
BOUNDED = ["VisionGuidance/Rendezvous-v0", "VisionGuidance/MovingTarget-v0"]


def test_riccati_minimum_equals_the_least_squares_optimum_over_every_action_sequence() -> None:
    """1/2 s0^T S0 s0 against the explicit quadratic program over all N actions (uneven steps)."""
    rng = np.random.default_rng(4)
    for _ in range(20):
        n = int(rng.integers(1, 40))
        durations = rng.uniform(0.01, 0.4, n)
        sx, sv = rng.uniform(1e-3, 1e3), rng.uniform(0.0, 1e2)
        s0 = rng.normal(0.0, 20.0, 2)
        phi, G = np.eye(2), np.zeros((2, 0))
        for d in durations:
            A, B = np.array([[1.0, d], [0.0, 1.0]]), np.array([[0.5 * d * d], [d]])
            phi, G = A @ phi, np.hstack([A @ G, B])
        W, R = np.diag([sx, sv]), np.diag(durations)
        a = -np.linalg.solve(R + G.T @ W @ G, G.T @ W @ phi @ s0)
        end = phi @ s0 + G @ a
        best = 0.5 * a @ R @ a + 0.5 * end @ W @ end
        S = zoh_lq_riccati(durations, sx, sv)
        assert 0.5 * s0 @ S @ s0 == pytest.approx(best, rel=1e-9)
        # any other action sequence costs more
        for _ in range(3):
            b = a + rng.normal(0.0, 0.1, n)
            e = phi @ s0 + G @ b
            assert 0.5 * b @ R @ b + 0.5 * e @ W @ e > best


def _bound_and_costs(env_id: str, n: int, policy_of: Any, **kwargs: Any) -> tuple:
    vec = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **kwargs)
    base = vec.unwrapped
    base.reset(seed=0)
    _, pos, vel, pts, pv = base.vehicle_and_points()
    bound = problem_of(base.mission).lq_bound(0.0, pos, vel, pts, pv)
    cost = np.array([ep["cost"] for ep in run_batch(vec, policy_of(vec), 0)])
    return bound, cost


@pytest.mark.parametrize("env_id", BOUNDED)
@pytest.mark.parametrize(
    "kwargs",
    [
        {"scenario": "paper"},
        {"scenario": "random"},
        {"scenario": "random", "dt": 0.3, "t_f": 1.0, "a_max": 1e3},  # a shorter last step
        {"scenario": "random", "sv": 0.0, "dt": 0.07},
    ],
)
def test_the_oracle_attains_the_bound_where_a_max_does_not_bind(env_id: str, kwargs: dict) -> None:
    bound, cost = _bound_and_costs(env_id, 30, OracleBound, **kwargs)
    np.testing.assert_allclose(cost, bound, rtol=1e-9)


@pytest.mark.parametrize("env_id", BOUNDED)
def test_eo_fed_the_truth_is_the_bound_to_1e_4_at_the_default_step(env_id: str) -> None:
    """The paper's law (continuous-time gains) on a true estimate, the bound's counterpart:
    within 1e-4 at d = 0.1 s; at a coarse step it is not the bound (1.1x and more)."""

    class EOOnTheTruth(OracleBound):
        def __init__(self, env: Any) -> None:
            super().__init__(env)
            self.eo = make_policy("eo", env)

        def predict(self, observation: Any, state: Any = None, **_: Any) -> tuple:
            _, pos, vel, pts, pv = self._truth()
            true = self.problem.truth_observation(observation, pos, vel, pts, pv)
            assert not np.array_equal(true, observation)  # the estimate is not the truth
            return self.eo.predict(true)[0], state

    bound, cost = _bound_and_costs(env_id, 30, EOOnTheTruth, scenario="random")
    assert np.all(cost >= bound) and np.max(cost / bound - 1.0) < 1e-4
    bound, cost = _bound_and_costs(env_id, 30, EOOnTheTruth, scenario="random", dt=0.3, t_f=1.0)
    assert np.median(cost / bound) > 1.05


@needs_train
def test_the_oracle_refuses_an_env_whose_truth_it_cannot_read() -> None:
    from train.vec_env import BatchedVecEnv

    with pytest.raises(TypeError, match="reads the truth of a vision-guidance env"):
        OracleBound(BatchedVecEnv(BOUNDED[0], 2))


@pytest.mark.slow
@pytest.mark.parametrize("env_id", BOUNDED)
@pytest.mark.parametrize("scenario", ["paper", "random"])
def test_no_policy_goes_below_the_bound_on_any_seed(env_id: str, scenario: str) -> None:
    """Per episode (100 seeds; msa on the moving target 12), every law, a shipped agent and
    the oracle cost at least the exact minimum from the episode's true initial state; the
    oracle attains it. Below the bound would mean the bound or the cost is wrong."""
    vec = gym.make_vec(
        env_id, num_envs=100, vectorization_mode="vector_entry_point", scenario=scenario
    )
    base = vec.unwrapped
    base.reset(seed=0)
    _, pos, vel, pts, pv = base.vehicle_and_points()
    bound = problem_of(base.mission).lq_bound(0.0, pos, vel, pts, pv)
    assert np.all(bound > 0.0)
    # each policy's maker and its number of seeds (msa on the moving target, the slowest law:
    # its first 12)
    makers: dict[str, tuple[Any, int]] = {
        name: (lambda v, name=name: make_policy(name, v), 100) for name in ("eo", "osa", "msa")
    }
    if env_id == BOUNDED[1]:
        makers["msa"] = (makers["msa"][0], 12)
    if HAVE_TRAIN:  # a shipped agent too, where the train extra is installed
        from policies.trained import TrainedAgent

        agent = ROOT / "agents" / env_id.split("/")[1] / "ppo-residual_seed0"
        makers["agent"] = (lambda v: TrainedAgent(agent, env=v), 100)
    makers["oracle"] = (OracleBound, 100)
    for name, (make, n) in makers.items():
        batch = vec if n == 100 else gym.make_vec(
            env_id, num_envs=n, vectorization_mode="vector_entry_point", scenario=scenario
        )  # fmt: skip
        cost = np.array([ep["cost"] for ep in run_batch(batch, make(batch), 0)])
        assert np.all(cost >= bound[:n] * (1.0 - 1e-12)), (name, np.min(cost / bound[:n]))
        if name == "oracle":
            np.testing.assert_allclose(cost, bound, rtol=1e-9)
        else:
            assert np.median(cost / bound[:n]) > 1.01  # the bound is not trivially attained


def test_the_oracle_is_kept_apart_from_the_policies() -> None:
    assert "oracle" not in POLICY_NAMES
    with pytest.raises(ValueError, match="unknown policy 'oracle'"):
        make_policy("oracle", gym.make(BOUNDED[0]))
    with pytest.raises(ValueError, match="no bound to read"):
        OracleBound(gym.make("VisionGuidance/ObstacleAvoidance-v0"))


def test_evaluate_labels_the_oracle_as_a_bound(tmp_path: Path) -> None:
    proc = run_cli(
        "evaluate", "--policy", "oracle", "eo", "--episodes", "3", "--out", str(tmp_path),
        cwd=tmp_path,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert f"| {ORACLE_LABEL} |" in proc.stdout
    report = run_cli("report", str(tmp_path), cwd=tmp_path)
    assert f"| {ORACLE_LABEL} |" in report.stdout
    assert "| gap to oracle |" in report.stdout  # (J - J_oracle) / (J_EO - J_oracle)
    rows = [r for r in report.stdout.splitlines() if r.startswith(("| oracle", "| eo"))]
    assert rows[0].endswith("| 0.000 |") and rows[1].endswith("| 1.000 |")
    bad = run_cli(
        "evaluate", "--env", "VisionGuidance/ObstacleAvoidance-v0", "--policy", "oracle",
        "--episodes", "1", "--out", str(tmp_path / "o"), cwd=tmp_path,
    )  # fmt: skip
    assert bad.returncode == 2 and "no bound to read" in bad.stderr
    assert not (tmp_path / "o").exists()
