"""The chance-constrained collision cone (``eo-cc``, ``osa-cc``; ``guidance.near_point``) and
the ``pareto`` command."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import vision_guidance_env  # noqa: F401
from policies import POLICY_NAMES, make_policy
from policies.scripted import CC_CONFIDENCE
from tests.cli_runner import run_cli
from tests.extras import needs_plot
from train import pareto
from train.evaluate import run_batch
from vision_guidance_env import guidance
from vision_guidance_env.ops import ARRAY_OPS, FLOAT_OPS

OBS = "VisionGuidance/ObstacleAvoidance-v0"


def _spd(rng: np.random.Generator) -> np.ndarray:
    a = rng.normal(size=(3, 3)) * np.array([8.0, 2.0, 1.0])
    return a @ a.T + 0.5 * np.eye(3)


def _entries(P: np.ndarray) -> tuple:
    return (P[0, 0], P[1, 1], P[2, 2], P[0, 1], P[0, 2], P[1, 2])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_line_of_sight_std_equals_a_monte_carlo_spread(seed: int) -> None:
    """The near point sits k sigma_los nearer, sigma_los the std of the estimate's Gaussian
    along its line of sight: against the spread of 200,000 draws (1 %)."""
    rng = np.random.default_rng(seed)
    r = rng.uniform([20.0, -10.0, -10.0], [40.0, 10.0, 10.0])
    P = _spd(rng)
    draws = rng.multivariate_normal(r, P, size=200_000)
    e = r / np.linalg.norm(r)
    spread = float(np.std(draws @ e))
    k = 0.5
    assert np.linalg.norm(r) - k * spread > 2.0  # the floor (radius / 0.9) does not bind
    near = np.array(guidance.near_point(tuple(r), _entries(P), 1.0, k, FLOAT_OPS))
    np.testing.assert_allclose(near / np.linalg.norm(near), e, rtol=1e-12)  # on the LOS
    moved = np.linalg.norm(r) - np.linalg.norm(near)
    assert moved == pytest.approx(k * spread, rel=0.01)


def test_the_near_point_is_monotone_in_k_and_never_swallowed() -> None:
    rng = np.random.default_rng(5)
    r = (30.0, 5.0, -4.0)
    P = _entries(_spd(rng) * 20.0)
    radius = 10.0
    dist = [
        math.hypot(*guidance.near_point(r, P, radius, k, FLOAT_OPS))
        for k in np.linspace(0.0, 20.0, 41)
    ]
    assert dist[0] == math.hypot(*r)  # k = 0: the estimate itself
    assert all(b <= a for a, b in zip(dist, dist[1:], strict=False))  # nearer as k grows
    assert min(dist) == pytest.approx(radius / guidance.NEAR_POINT_CAP)  # the floor binds
    # the cone's half angle asin(radius / rho) grows with k
    angles = [math.asin(min(radius / d, 1.0)) for d in dist]
    assert all(b >= a for a, b in zip(angles, angles[1:], strict=False))
    # arrays give the floats' values
    arr = guidance.near_point(
        tuple(np.full(3, v) for v in r), tuple(np.full(3, v) for v in P), radius,
        2.0, ARRAY_OPS,
    )  # fmt: skip
    np.testing.assert_allclose(
        [a[0] for a in arr], guidance.near_point(r, P, radius, 2.0, FLOAT_OPS)
    )


@pytest.mark.parametrize("law", ["eo", "osa"])
def test_k_zero_is_the_paper_law_bit_for_bit(law: str) -> None:
    vec = gym.make_vec(OBS, num_envs=16, vectorization_mode="vector_entry_point", scenario="random")
    paper = make_policy(law, vec)
    zero = make_policy(f"{law}-cc", vec, confidence=0.0, margin=0.0)
    obs, _ = vec.reset(seed=3)
    differs = False
    cc = make_policy(f"{law}-cc", vec)
    for _ in range(60):
        a = paper.predict(obs)[0]
        np.testing.assert_array_equal(zero.predict(obs)[0], a)
        differs |= bool(np.any(cc.predict(obs)[0] != a))
        obs, *_ = vec.step(a)
    assert differs  # the default k is not the paper's law


def test_single_equals_batched() -> None:
    vec = gym.make_vec(OBS, num_envs=5, vectorization_mode="vector_entry_point", scenario="random")
    policy = make_policy("osa-cc", vec)
    obs, _ = vec.reset(seed=9)
    for _ in range(40):
        batched = policy.predict(obs)[0]
        single = np.stack([policy.predict(o)[0] for o in obs])
        np.testing.assert_allclose(batched, single, rtol=1e-6, atol=1e-7)
        obs, *_ = vec.step(batched)


@pytest.mark.parametrize("law", ["eo-cc", "osa-cc"])
def test_noise_free_paper_episodes_keep_d_min(law: str) -> None:
    """Noise-free, the paper scenario's episodes of the safe law keep at least d_min from both
    obstacles (the paper's law cuts inside: 9.1 ft; measured 15.1 ft for the safe law)."""
    vec = gym.make_vec(OBS, num_envs=4, vectorization_mode="vector_entry_point", noise=False)
    d_min = vec.unwrapped.mission.d_min
    safe = [ep["min_obstacle_distance"] for ep in run_batch(vec, make_policy(law, vec), 0)]
    paper = [ep["min_obstacle_distance"] for ep in run_batch(vec, make_policy("eo", vec), 0)]
    assert min(safe) >= d_min and max(paper) < d_min


def test_the_safe_law_meets_the_paper_scenario_aim_on_200_seeds() -> None:
    """200 noisy paper episodes: no violation for eo-cc (the README's 1000: 0), where EO
    violates in nearly all; its median J_t + J_c below 160."""
    vec = gym.make_vec(OBS, num_envs=200, vectorization_mode="vector_entry_point")
    eps = run_batch(vec, make_policy("eo-cc", vec), 0)
    assert sum(ep["violation"] for ep in eps) == 0
    assert np.median([ep["cost_paper"] for ep in eps]) < 160.0
    eo = run_batch(vec, make_policy("eo", vec), 0)
    assert np.mean([ep["violation"] for ep in eo]) > 0.9


def test_registered_with_their_documented_setting() -> None:
    assert {"eo-cc", "osa-cc"} <= set(POLICY_NAMES)
    policy = make_policy("eo-cc", gym.make(OBS))
    assert policy.confidence == CC_CONFIDENCE and policy.margin == 0.0
    with pytest.raises(ValueError, match="confidence must be in"):
        make_policy("eo-cc", gym.make(OBS), confidence=-1.0)
    with pytest.raises(ValueError, match="unknown policy 'aopt-cc'"):
        make_policy("aopt-cc", gym.make(OBS))


@pytest.mark.slow
@needs_plot
def test_the_pareto_command_writes_its_table_and_figure(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "p"
    done = run_cli("pareto", "--episodes", "3", "--out", str(out), cwd=tmp_path, timeout=300)
    assert done.returncode == 0, done.stderr
    rows = list(csv.DictReader((out / "pareto.csv").open()))
    families = {r["family"] for r in rows}
    assert families == {"paper law", "eo-margin", "osa-margin", "eo-cc", "osa-cc"}
    assert len(rows) == len(pareto.SCENARIOS) * len(pareto.settings())  # each cell once
    assert {r["filter"] for r in rows} == {"ekf"}
    assert "| eo-cc | 0 | 10 |" in done.stdout  # EO's family, as a table
    # --filter reaches every cell (on each family's first setting: the grid ran above)
    firsts = {family: (family, law, options) for family, law, options in pareto.settings()[::-1]}
    monkeypatch.setattr(pareto, "settings", lambda: list(firsts.values()))
    other = run_cli("pareto", "--episodes", "2", "--filter", "iekf", "--out", str(tmp_path / "i"),
                    cwd=tmp_path, timeout=300)  # fmt: skip
    assert other.returncode == 0, other.stderr
    assert {r["filter"] for r in csv.DictReader((tmp_path / "i" / "pareto.csv").open())} == {"iekf"}
    for r in rows:
        assert float(r["violation_low"]) <= float(r["violation_rate"]) <= float(r["violation_high"])
        assert int(r["violations"]) == round(float(r["violation_rate"]) * 3)
    assert (out / "pareto.png").stat().st_size > 10_000
    bad = run_cli(
        "pareto", "--episodes", "0", "--out", str(tmp_path / "x"), cwd=tmp_path, timeout=120
    )
    assert bad.returncode == 2 and "--episodes must be at least 1" in bad.stderr
    assert not (tmp_path / "x").exists()
