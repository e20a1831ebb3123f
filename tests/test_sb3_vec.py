"""The SB3 VecEnv over the native batched env: the same episodes as DummyVecEnv of single
envs (with the shaping and residual wrappers), VecNormalize round trip, the VecEnv contract."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

import vision_guidance_env
from train.ppo import make_vec_env
from train.vec_env import BatchedVecEnv
from train.wrappers import VecCostToGoShaping, VecResidualEO

IDS = list(vision_guidance_env.ENV_IDS)
RDV = "VisionGuidance/Rendezvous-v0"


def rollout(venv, actions: np.ndarray) -> list[tuple]:
    """(obs, rewards, dones, infos) of every step of ``actions`` (K, N, n_act) after reset."""
    out = [(venv.reset(), None, None, None)]
    for a in actions:
        out.append(venv.step(a))
    return out


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize(
    ("agent", "shaping", "noise"),
    [("plain", True, False), ("plain", True, True), ("residual", False, True)],
)
def test_batched_vecenv_runs_the_dummyvecenv_episodes(
    env_id: str, agent: str, shaping: bool, noise: bool
) -> None:
    """Same seed: the same observations, rewards, dones, terminal observations and episode
    reports as DummyVecEnv of single envs, through the end of an episode and the autoreset
    (noise-free and with noise: env i runs the single env's episodes of seed + i)."""
    n, seed = 3, 21
    kind = {"dummy": None, "batched": None}
    steps = 230  # one full episode (200 steps or fewer), the autoreset, part of the next
    vec0 = make_vec_env(env_id, agent, n, seed, "random", 0.25, shaping, "batched")
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1.0, 1.0, (steps, n, *vec0.action_space.shape)).astype(np.float32)
    vec0.close()
    for vec_env in kind:
        venv = make_vec_env(env_id, agent, n, seed, "random", 0.25, shaping, vec_env)
        if not noise:  # the same config for both; the seed then only picks the scenarios
            venv.close()
            venv = _noise_free(env_id, agent, n, seed, shaping, vec_env)
        kind[vec_env] = rollout(venv, actions)
        venv.close()
    dummy, batched = kind["dummy"], kind["batched"]
    assert dummy is not None and batched is not None
    ended = 0
    for (o_d, r_d, d_d, i_d), (o_b, r_b, d_b, i_b) in zip(dummy, batched, strict=True):
        np.testing.assert_allclose(o_b, o_d, atol=1e-9)
        if r_d is None:
            continue
        # DummyVecEnv keeps rewards in float32; the batch in float64
        np.testing.assert_allclose(r_b, r_d, rtol=1e-6, atol=1e-6)
        assert np.array_equal(d_b, d_d)
        for i in np.flatnonzero(d_d):
            ended += 1
            np.testing.assert_allclose(
                i_b[i]["terminal_observation"], i_d[i]["terminal_observation"], atol=1e-9
            )
            assert i_b[i]["cost"] == pytest.approx(i_d[i]["cost"], rel=1e-9)
            assert i_b[i]["episode"]["l"] == i_d[i]["episode"]["l"]
            assert i_b[i]["episode"]["r"] == pytest.approx(i_d[i]["episode"]["r"], rel=1e-5)
            assert i_b[i]["episode"]["r"] == pytest.approx(-i_b[i]["cost"], rel=1e-5)
            assert i_b[i]["TimeLimit.truncated"] is False
    assert ended >= n  # every env ended an episode and was reset


def _noise_free(env_id: str, agent: str, n: int, seed: int, shaping: bool, vec_env: str):
    """``make_vec_env`` with ``noise=False`` (its envs take the default config)."""
    from functools import partial

    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    from policies.residual import ResidualEOWrapper
    from train.wrappers import CostToGoShaping

    kwargs = {"scenario": "random", "noise": False}
    if vec_env == "batched":
        venv = VecMonitor(BatchedVecEnv(env_id, n, **kwargs))
        if shaping:
            venv = VecCostToGoShaping(venv)
        if agent == "residual":
            venv = VecResidualEO(venv, 0.25)
    else:

        def make(env_id: str) -> gym.Env:
            env: gym.Env = Monitor(gym.make(env_id, **kwargs))
            if shaping:
                env = CostToGoShaping(env)
            if agent == "residual":
                env = ResidualEOWrapper(env, 0.25)
            return env

        venv = DummyVecEnv([partial(make, env_id)] * n)
    venv.seed(seed)
    return venv


def test_vecnormalize_round_trip_on_the_batched_vecenv(tmp_path: Path) -> None:
    venv = VecNormalize(VecMonitor(BatchedVecEnv(RDV, 8, scenario="random")), clip_reward=1e5)
    venv.seed(0)
    venv.reset()
    zero = np.zeros((8, *venv.action_space.shape), dtype=np.float32)
    for _ in range(50):
        obs, *_ = venv.step(zero)
    path = tmp_path / "vecnormalize.pkl"
    venv.save(str(path))
    loaded = VecNormalize.load(str(path), BatchedVecEnv(RDV, 8, scenario="random"))
    np.testing.assert_array_equal(loaded.obs_rms.mean, venv.obs_rms.mean)
    np.testing.assert_array_equal(loaded.obs_rms.var, venv.obs_rms.var)
    raw = venv.get_original_obs()
    np.testing.assert_allclose(loaded.normalize_obs(raw), venv.normalize_obs(raw), atol=1e-12)
    loaded.seed(5)
    assert loaded.reset().shape == (8, venv.observation_space.shape[0])


def test_vecenv_contract_attributes_methods_seeding() -> None:
    venv = BatchedVecEnv(RDV, 4, scenario="random")
    assert venv.render_mode is None
    missions = venv.get_attr("mission", indices=[0, 2])
    assert len(missions) == 2 and missions[0] is venv.mission
    assert venv.get_attr("num_envs") == [4] * 4
    with pytest.raises(AttributeError, match="no public attribute 'nope'"):
        venv.get_attr("nope")
    with pytest.raises(AttributeError, match="share one configuration"):
        venv.set_attr("sigma", 0.1)
    with pytest.raises(AttributeError, match="available: \\['truth'\\]"):
        venv.env_method("render")
    assert venv.env_is_wrapped(gym.Wrapper) == [False] * 4
    with pytest.raises(RuntimeError, match="step_async"):
        venv.step_wait()
    venv.seed(9)
    obs = venv.reset()
    truths = venv.env_method("truth", indices=[1, 3])
    single = gym.make(RDV, scenario="random")
    for i, t in zip((1, 3), truths, strict=True):
        o, _ = single.reset(seed=9 + i)
        np.testing.assert_allclose(obs[i], o, atol=1e-9)
        np.testing.assert_array_equal(t.points, single.unwrapped.truth().points)
    again = venv.reset()  # no seed: each stream continues, a new episode
    assert not np.array_equal(again, obs)
    with pytest.raises(ValueError, match="unknown env id"):
        BatchedVecEnv("CartPole-v1", 2)
    with pytest.raises(ValueError, match="num_envs must be an integer >= 1"):
        BatchedVecEnv(RDV, 0)
    with pytest.raises(ValueError, match="vec_env must be one of"):
        make_vec_env(RDV, vec_env="ray")


def test_ppo_learns_on_the_batched_vecenv_without_warnings() -> None:
    import warnings

    import torch
    from stable_baselines3 import PPO

    torch.set_num_threads(1)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        venv = VecNormalize(make_vec_env(RDV, "residual", 16, 0), clip_reward=1e5)
        model = PPO("MlpPolicy", venv, n_steps=32, batch_size=256, n_epochs=1, seed=0)
        model.learn(1024)
    assert model.num_timesteps == 1024
    assert len(model.ep_info_buffer) == 0  # no episode ended yet (200 steps each)


def test_vec_shaping_at_a_truncation_uses_the_terminal_observation() -> None:
    """With a time limit the episode ends by truncation: Phi of the terminal observation,
    not 0, as ``CostToGoShaping`` on each single env."""
    from functools import partial

    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    from train.wrappers import CostToGoShaping

    def make(shaped: bool) -> gym.Env:
        env: gym.Env = Monitor(gym.make(RDV, scenario="random", max_episode_steps=30))
        return CostToGoShaping(env) if shaped else env

    single = DummyVecEnv([partial(make, True)] * 2)
    vec = VecCostToGoShaping(DummyVecEnv([partial(make, False)] * 2))
    single.seed(3)
    vec.seed(3)
    actions = np.random.default_rng(1).uniform(-1, 1, (70, 2, 3)).astype(np.float32)
    np.testing.assert_allclose(vec.reset(), single.reset(), atol=1e-9)
    truncations = 0
    for a in actions:
        o_v, r_v, d_v, i_v = vec.step(a)
        o_s, r_s, d_s, i_s = single.step(a)
        np.testing.assert_allclose(o_v, o_s, atol=1e-9)
        np.testing.assert_allclose(r_v, r_s, rtol=1e-6, atol=1e-5)
        assert np.array_equal(d_v, d_s)
        truncations += sum(info["TimeLimit.truncated"] for info in i_v if "episode" in info)
    assert truncations == 4  # two envs, two time limits each
