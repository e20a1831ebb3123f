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
    with pytest.raises(ValueError, match=r"'dt' must be in \[0.001, 1\]"):
        make_vec(IDS[0], 2, dt=-1.0)
    vec = make_vec(IDS[0], 2)
    with pytest.raises(RuntimeError, match="reset"):
        vec.step(np.zeros((2, 3)))
    vec.reset(seed=0)
    bad = np.zeros((2, 3))
    bad[1, 2] = np.nan
    with pytest.raises(ValueError, match="action of env 1 must be finite"):
        vec.step(bad)


def single_episodes(env_id: str, policy: str, seed: int, episodes: int, **kwargs) -> list:
    """Observations and end infos of ``episodes`` consecutive episodes of one single env
    reset with ``seed`` and then with no seed (the stream continues), as a vector env runs."""
    env = gym.make(env_id, **kwargs)
    pol = make_policy(policy, env)
    out = []
    for e in range(episodes):
        obs, _ = env.reset(seed=seed if e == 0 else None)
        traj = [obs]
        while True:
            obs, reward, terminated, truncated, info = env.step(pol.predict(obs)[0])
            traj.append(obs)
            if terminated or truncated:
                out.append((traj, info))
                break
    return out


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("camera", ["inertial", "gimbal"])
@pytest.mark.parametrize("mode", ["NextStep", "SameStep"])
def test_noisy_batch_is_the_single_envs_seeded_seed_plus_i_across_autoreset(
    env_id: str, camera: str, mode: str
) -> None:
    """Env i of a batch reset with seed s runs the single env's episodes of seed s + i, noise
    included, through two episodes (the autoreset continues each env's own stream)."""
    n, seed = 3, 40
    kwargs = {"scenario": "random", "camera": camera, "fov_deg": 30.0}
    refs = [single_episodes(env_id, "osa", seed + i, 2, **kwargs) for i in range(n)]
    vec = make_vec(env_id, n, autoreset_mode=mode, **kwargs)
    assert vec.metadata["autoreset_mode"].value == mode
    pol = make_policy("osa", vec.unwrapped)
    obs, _ = vec.reset(seed=seed)
    episode, k = np.zeros(n, dtype=int), np.zeros(n, dtype=int)
    for i in range(n):
        np.testing.assert_allclose(obs[i], refs[i][0][0][0], atol=1e-9)
    while np.all(episode < 2):
        obs, reward, terminated, _, info = vec.step(pol.predict(obs)[0])
        for i in range(n):
            if mode == "NextStep" and k[i] == len(refs[i][episode[i]][0]) - 1:
                # the reset step of NEXT_STEP: reward 0, the next episode's first observation
                assert reward[i] == 0.0 and not terminated[i]
                episode[i], k[i] = episode[i] + 1, 0
                if episode[i] < 2:
                    np.testing.assert_allclose(obs[i], refs[i][episode[i]][0][0], atol=1e-9)
                continue
            k[i] += 1
            traj, end = refs[i][episode[i]]
            last = obs[i] if mode == "NextStep" or not terminated[i] else info["final_obs"][i]
            np.testing.assert_allclose(last, traj[k[i]], atol=1e-9)
            assert terminated[i] == (k[i] == len(traj) - 1)
            if terminated[i]:
                ends = info if mode == "NextStep" else info["final_info"]
                assert ends["cost"][i] == pytest.approx(end["cost"], rel=1e-9)
                if mode == "SameStep":  # the new episode's first observation, this step
                    episode[i], k[i] = episode[i] + 1, 0
                    if episode[i] < 2:
                        np.testing.assert_allclose(obs[i], refs[i][episode[i]][0][0], atol=1e-9)


@pytest.mark.parametrize("env_id", IDS)
def test_noisy_batch_equals_gymnasium_sync_vectorisation(env_id: str) -> None:
    """Same seed, same episodes as gymnasium's sync vector env of single envs, noise included."""
    n, seed = 4, 7
    native = make_vec(env_id, n, scenario="random", autoreset_mode="SameStep")
    sync = gym.make_vec(
        env_id, num_envs=n, vectorization_mode="sync", scenario="random",
        vector_kwargs={"autoreset_mode": gym.vector.AutoresetMode.SAME_STEP},
    )  # fmt: skip
    pol = make_policy("eo", native.unwrapped)
    a, _ = native.reset(seed=seed)
    b, _ = sync.reset(seed=seed)
    for _ in range(230):  # through an autoreset
        np.testing.assert_allclose(a, b, atol=1e-9)
        action = pol.predict(a)[0]
        a, ra, ta, _, ia = native.step(action)
        b, rb, tb, _, ib = sync.step(action)
        np.testing.assert_allclose(ra, rb, rtol=1e-9, atol=1e-12)
        assert np.array_equal(ta, tb)
        if ta.any():
            for i in np.flatnonzero(ta):
                np.testing.assert_allclose(ia["final_obs"][i], ib["final_obs"][i], atol=1e-9)
                assert ia["final_info"]["cost"][i] == pytest.approx(
                    ib["final_info"]["cost"][i], rel=1e-9
                )


def test_seed_lists_and_a_reset_mid_episode_continue_each_stream() -> None:
    """reset(seed=[...]) seeds each env; reset() mid-episode gives back the unused noise, as
    the single env does, so the next episode is the single env's next one."""
    env_id = IDS[0]
    vec = make_vec(env_id, 2, scenario="random")
    obs, _ = vec.reset(seed=[11, 3])
    single = gym.make(env_id, scenario="random")
    ref = []
    for s in (11, 3):
        o, _ = single.reset(seed=s)
        ref.append(o)
    np.testing.assert_allclose(obs, np.stack(ref), atol=1e-9)
    zero = np.zeros(vec.action_space.shape, dtype=np.float32)
    for _ in range(7):  # an episode cut short
        vec.step(zero)
    obs, _ = vec.reset()
    for i, s in enumerate((11, 3)):
        single.reset(seed=s)
        for _ in range(7):
            single.step(zero[i])
        o, _ = single.reset()
        np.testing.assert_allclose(obs[i], o, atol=1e-9)
    with pytest.raises(ValueError, match="2 seeds"):
        vec.reset(seed=[1, 2, 3])
    with pytest.raises(ValueError, match="autoreset_mode must be one of"):
        make_vec(env_id, 2, autoreset_mode="sometimes")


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


def test_envs_out_of_step_read_their_own_noise_rows_and_seeds_must_be_integers() -> None:
    """The batch's envs end together, so their noise blocks stay in step; the per-env read
    (the defensive branch) gives each env its own row."""
    vec = make_vec(IDS[0], 3, scenario="random").unwrapped
    vec.reset(seed=0)
    zero = np.zeros((3, 3), dtype=np.float32)
    for _ in range(4):
        vec.step(zero)
    vec.noise_at[:] = [3, 5, 3]
    rows = vec._step_noise(vec._time_to_go())
    for i, k in enumerate((3, 5, 3)):
        np.testing.assert_array_equal(rows[i], vec.noise[k, i])
    assert list(vec.noise_at) == [4, 6, 4]
    with pytest.raises(ValueError, match="seed of env 1 must be an integer or None, got 2.5"):
        vec.reset(seed=[1, 2.5, None])


@pytest.mark.parametrize("camera", ["los0", "velocity", "inertial"])
def test_batched_idp_with_a_narrow_field_of_view_warns_nothing_and_equals_the_single_env(
    camera: str,
) -> None:
    """Issue 31: the batched obstacle env with ``filter="idp"`` and a narrow field of view warned
    "invalid value encountered in divide" (the update run on a not-yet-seen point's zero state,
    its result discarded); the single env did not. Now no warning (warnings are errors here),
    and env 0 equals the single env of its seed bit for bit (observations, NEES)."""
    import warnings

    env_id = "VisionGuidance/ObstacleAvoidance-v0"
    kwargs = {"filter": "idp", "camera": camera, "fov_deg": 0.77, "scenario": "random",
              "diagnostics": True}  # fmt: skip
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        vec = make_vec(env_id, 6, **kwargs)
        env = gym.make(env_id, **kwargs)
        pol = make_policy("eo", vec.unwrapped)
        obs, _ = vec.reset(seed=0)
        single, _ = env.reset(seed=0)
        unseen = 0
        for _ in range(250):
            action = pol.predict(obs)[0]
            obs, _, terminated, _, info = vec.step(action)
            single, _, done, _, sinfo = env.step(action[0])
            unseen += int(np.count_nonzero(~vec.unwrapped.detected))
            np.testing.assert_array_equal(obs[0], single)
            np.testing.assert_array_equal(info["nees"][0], sinfo["nees"])
            if done:
                break
    assert unseen > 0  # rows of points not seen yet were in the batch
