"""The native batched vector envs: API, autoreset, seeding, agreement with the single envs."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import vision_guidance_env
from policies import make_policy

IDS = list(vision_guidance_env.ENV_IDS)


def make_vec(env_id: str, n: int, **kwargs) -> gym.vector.VectorEnv:
    return gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **kwargs)


def single_run(env_id: str, policy: str, seed: int, **kwargs) -> tuple[list, dict]:
    env = gym.make(env_id, **kwargs)
    pol = make_policy(policy, env)
    obs, _ = env.reset(seed=seed)
    out = [obs]
    while True:
        obs, _, terminated, truncated, info = env.step(pol.predict(obs)[0])
        out.append(obs)
        if terminated or truncated:
            return out, info


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("policy", ["eo", "osa"])
@pytest.mark.parametrize("camera", ["inertial", "gimbal", "velocity", "los0"])
def test_noise_free_batched_env_reproduces_the_single_env(
    env_id: str, policy: str, camera: str
) -> None:
    kwargs = {"noise": False, "camera": camera, "fov_deg": 40.0}
    ref_obs, ref_info = single_run(env_id, policy, 0, **kwargs)
    vec = make_vec(env_id, 4, **kwargs)
    pol = make_policy(policy, vec.unwrapped)
    obs, _ = vec.reset(seed=0)
    for k in range(1, len(ref_obs)):
        obs, reward, terminated, truncated, info = vec.step(pol.predict(obs)[0])
        np.testing.assert_allclose(obs, np.broadcast_to(ref_obs[k], obs.shape), atol=1e-9)
    assert np.all(terminated)
    keys = ["cost", "terminal_cost", "control_cost", "safety_cost", "miss_distance"]
    if "min_obstacle_distance" in ref_info:
        keys.append("min_obstacle_distance")
    for key in keys:
        np.testing.assert_allclose(
            info[key], np.broadcast_to(ref_info[key], info[key].shape), rtol=1e-9, atol=1e-12
        )
        assert np.all(info[f"_{key}"])


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("noise", [False, True])
def test_batched_env_reproduces_a_shorter_last_step(env_id: str, noise: bool) -> None:
    """dt = 0.15 s divides neither t_f = 20 s nor the 10 s to the waypoint: the last step is
    shorter, in the batched env as in the single env (with noise: one env, same stream)."""
    kwargs = {"noise": noise, "dt": 0.15}
    ref_obs, ref_info = single_run(env_id, "osa", 0, **kwargs)
    n = 1 if noise else 3
    vec = make_vec(env_id, n, **kwargs)
    pol = make_policy("osa", vec.unwrapped)
    obs, _ = vec.reset(seed=0)
    for k in range(1, len(ref_obs)):
        obs, reward, terminated, truncated, info = vec.step(pol.predict(obs)[0])
        np.testing.assert_allclose(obs, np.broadcast_to(ref_obs[k], obs.shape), atol=1e-9)
    assert np.all(terminated)
    lay = vec.unwrapped.layout
    assert ref_obs[-2][lay["time_to_go"].start] < 0.15 - 1e-6  # a shorter step was taken
    np.testing.assert_allclose(info["cost"], ref_info["cost"], rtol=1e-9)


@pytest.mark.parametrize("env_id", IDS)
def test_batched_info_diagnostics_per_step_on_request_and_at_every_episode_end(
    env_id: str,
) -> None:
    """Without ``diagnostics`` the estimation error comes only with an ended episode (masked);
    with it, every step, with the flags; both equal the single env's, noise-free."""
    kwargs = {"noise": False, "scenario": "paper"}
    env = gym.make(env_id, diagnostics=True, **kwargs)
    pol = make_policy("osa", env)
    obs1, _ = env.reset(seed=0)
    singles = []
    done = False
    while not done:
        obs1, _, done, _, info1 = env.step(pol.predict(obs1)[0])
        singles.append(info1)
    for diagnostics in (False, True):
        vec = make_vec(env_id, 2, diagnostics=diagnostics, **kwargs)
        obs, _ = vec.reset(seed=0)
        for k, ref in enumerate(singles):
            obs, _, terminated, _, info = vec.step(pol.predict(obs)[0])
            last = k == len(singles) - 1
            assert bool(np.all(terminated)) is last
            if diagnostics or last:
                assert np.all(info["_estimation_error_norm"])
                np.testing.assert_allclose(
                    info["estimation_error_norm"],
                    np.broadcast_to(ref["estimation_error_norm"], (2, len(ref["nees"]))),
                    atol=1e-9,
                )
            else:
                assert "estimation_error_norm" not in info
            if diagnostics:
                np.testing.assert_array_equal(info["measured"][0], ref["measured"])
                np.testing.assert_array_equal(info["detected"][1], ref["detected"])
            else:
                assert "measured" not in info and "detected" not in info


@pytest.mark.parametrize("env_id", IDS)
def test_next_step_autoreset_and_reward_zero_on_the_reset_step(env_id: str) -> None:
    vec = make_vec(env_id, 3, scenario="random")
    pol = make_policy("eo", vec.unwrapped)
    obs, _ = vec.reset(seed=5)
    first = obs.copy()
    done_step = None
    for k in range(400):
        obs, reward, terminated, truncated, info = vec.step(pol.predict(obs)[0])
        if done_step is not None:
            break
        if np.any(terminated):
            done_step = k
            assert np.all(np.isfinite(info["cost"][terminated]))
            assert np.all(reward[terminated] < 0.0)
    # the step after the end: reset observations, reward 0, not terminated
    assert np.all(reward == 0.0) and not np.any(terminated)
    lay = vec.unwrapped.layout
    t_full = first[0, lay["time_to_go"].start]
    assert np.allclose(obs[:, lay["time_to_go"].start], t_full, rtol=0.2)
    assert not np.array_equal(obs, first)  # new random scenarios after the reset


@pytest.mark.parametrize("env_id", IDS)
def test_same_seed_same_batch_and_spaces(env_id: str) -> None:
    a, b = make_vec(env_id, 8, scenario="random"), make_vec(env_id, 8, scenario="random")
    oa, _ = a.reset(seed=3)
    ob, _ = b.reset(seed=3)
    assert np.array_equal(oa, ob)
    assert a.observation_space.contains(oa)
    acts = np.random.default_rng(0).uniform(-1, 1, a.action_space.shape).astype(np.float32)
    for _ in range(10):
        oa, ra, *_ = a.step(acts)
        ob, rb, *_ = b.step(acts)
        assert np.array_equal(oa, ob) and np.array_equal(ra, rb)
    oc, _ = a.reset(seed=4)
    assert not np.array_equal(oc, ob)


def test_bad_vector_input() -> None:
    with pytest.raises(ValueError, match="'dt' must be > 0"):
        make_vec(IDS[0], 2, dt=-1.0)
    vec = make_vec(IDS[0], 2)
    with pytest.raises(RuntimeError, match="reset"):
        vec.step(np.zeros((2, 3)))
    vec.reset(seed=0)
    bad = np.zeros((2, 3))
    bad[1, 2] = np.nan
    with pytest.raises(ValueError, match="action of env 1 must be finite"):
        vec.step(bad)


def test_noisy_batched_medians_agree_with_the_single_env() -> None:
    env_id, n = IDS[0], 60
    single = [single_run(env_id, "osa", s)[1]["cost"] for s in range(n)]
    vec = make_vec(env_id, n)
    pol = make_policy("osa", vec.unwrapped)
    obs, _ = vec.reset(seed=123)
    while True:
        obs, _, terminated, _, info = vec.step(pol.predict(obs)[0])
        if np.all(terminated):
            break
    batched = info["cost"]
    from train.evaluate import bootstrap_median_ci

    lo_s, hi_s = bootstrap_median_ci(np.array(single))
    lo_b, hi_b = bootstrap_median_ci(batched)
    assert lo_s <= hi_b and lo_b <= hi_s  # the 95 % intervals of the medians overlap


@pytest.mark.parametrize("env_id", IDS)
def test_osa_acts_on_terminal_observations_across_autoreset_without_warnings(env_id: str) -> None:
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        vec = make_vec(env_id, 4)
        pol = make_policy("osa", vec.unwrapped)
        obs, _ = vec.reset(seed=0)
        for _ in range(210):  # through the end, the terminal observation and the autoreset
            action = pol.predict(obs)[0]
            assert np.all(np.isfinite(action))
            obs, *_ = vec.step(action)


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("camera", ["inertial", "los0", "gimbal", "velocity"])
def test_one_env_batch_equals_the_single_env_with_noise_on_random_scenarios(
    env_id: str, camera: str
) -> None:
    kwargs = {"scenario": "random", "camera": camera, "fov_deg": 30.0}
    for seed in (0, 1):
        ref_obs, ref_info = single_run(env_id, "osa", seed, **kwargs)
        vec = make_vec(env_id, 1, **kwargs)
        pol = make_policy("osa", vec.unwrapped)
        obs, _ = vec.reset(seed=seed)
        for k in range(1, len(ref_obs)):
            obs, _, terminated, _, info = vec.step(pol.predict(obs)[0])
            np.testing.assert_allclose(obs[0], ref_obs[k], atol=1e-9)
        assert terminated[0]
        assert info["cost"][0] == pytest.approx(ref_info["cost"], rel=1e-9)


@pytest.mark.parametrize("env_id", IDS)
def test_episode_reports_match_gymnasium_sync_vectorisation_across_autoreset(env_id: str) -> None:
    """Each finished episode is reported once, on its last step, as in the sync vector env."""
    n, steps = 2, 205
    counts = {}
    for mode in ("vector_entry_point", "sync"):
        vec = gym.make_vec(env_id, num_envs=n, vectorization_mode=mode)
        pol = make_policy("eo", gym.make(env_id))
        obs, _ = vec.reset(seed=0)
        ends = []
        for k in range(steps):
            obs, _, terminated, truncated, info = vec.step(pol.predict(obs)[0])
            ends += [(k, i) for i in np.flatnonzero(terminated | truncated)]
            if mode == "vector_entry_point":
                reported = np.flatnonzero(info.get("_cost", np.zeros(n, bool)))
                assert set(reported) == set(np.flatnonzero(terminated))
        counts[mode] = ends
    assert counts["vector_entry_point"] == counts["sync"]
