"""Observation features: against a plain numpy form, both env checkers, the VecEnv form."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import vision_guidance_env
from policies.features import (
    ObservationFeatures,
    feature_size,
    observation_features,
    observation_features_floats,
)
from tests.extras import HAVE_TRAIN, needs_train
from vision_guidance_env.layout import unpack_covariance

IDS = list(vision_guidance_env.ENV_IDS)


def plain_features(obs: np.ndarray, layout) -> np.ndarray:
    """The features written out with full matrices, field by field."""
    out: list[float] = []
    for f in layout.fields:
        block = obs[layout[f.name]].astype(np.float64)
        point = f.name.split("_")[0]
        unseen = f.name.startswith("obstacle") and obs[layout[f"{point}_detected"]][0] == 0
        if f.name == "estimate" or (f.name.startswith("obstacle") and f.name.endswith("estimate")):
            r = max(np.linalg.norm(block), 1e-3)
            out += [0.0, 0.0, 0.0, 2.0] if unseen else list(block / r) + [np.log10(r)]
        elif f.name.endswith("covariance"):
            P = unpack_covariance(block)
            k = P.shape[0]
            d = np.maximum(np.diag(P), 1e-12)
            out += [2.0] * k if unseen else list(np.log10(d))
            for i in range(k):
                for j in range(i + 1, k):
                    out.append(0.0 if unseen else np.clip(P[i, j] / np.sqrt(d[i] * d[j]), -1, 1))
        else:
            out += list(block)
    return np.array(out)


@pytest.mark.parametrize("env_id", IDS)
def test_features_equal_the_plain_numpy_form_along_episodes(env_id: str) -> None:
    env = ObservationFeatures(gym.make(env_id, scenario="random"))
    layout = env.unwrapped.layout
    raw = []
    inner = env.env
    obs, _ = inner.reset(seed=3)
    raw.append(obs)
    rng = np.random.default_rng(0)
    for _ in range(60):
        obs, *_ = inner.step(rng.uniform(-1, 1, inner.action_space.shape).astype(np.float32))
        raw.append(obs)
    batch = np.array(raw)
    feats = observation_features(batch, layout)
    assert feats.shape == (len(raw), feature_size(layout))
    for row, obs in zip(feats, raw, strict=True):
        np.testing.assert_allclose(row, plain_features(obs, layout), rtol=1e-5, atol=1e-6)
        np.testing.assert_array_equal(observation_features(obs, layout), row)  # one = batch
        floats = observation_features_floats(obs.tolist(), layout)  # the float fast path
        np.testing.assert_array_equal(np.asarray(floats, dtype=np.float32), row)
    with pytest.raises(ValueError, match="observation must have shape"):
        observation_features(np.zeros(3), layout)
    bad = batch[0].copy()
    bad[0] = np.nan
    with pytest.raises(ValueError, match="must be finite"):
        observation_features(bad, layout)


def test_an_unseen_obstacle_has_placeholder_features_not_the_nearest_point() -> None:
    env = gym.make("VisionGuidance/ObstacleAvoidance-v0", scenario="random", fov_deg=20.0)
    layout = env.unwrapped.layout
    for seed in range(20):  # a start with one obstacle outside the field of view
        obs, _ = env.reset(seed=seed)
        flags = [obs[layout[f"obstacle{i}_detected"]][0] for i in range(2)]
        if 0.0 in flags:
            break
    else:
        pytest.fail("no start with an unseen obstacle")
    i = flags.index(0.0)
    feats = observation_features(obs, layout)
    np.testing.assert_allclose(feats, plain_features(obs, layout), rtol=1e-5, atol=1e-6)
    # the unseen obstacle's block: direction 0, log range 2, log variances 2, correlations 0
    start = sum(
        f.size + (1 if f.name.endswith("_estimate") and f.name.startswith("obstacle") else 0)
        for f in layout.fields[: layout.fields.index(
            next(f for f in layout.fields if f.name == f"obstacle{i}_estimate"))]
    )  # fmt: skip
    np.testing.assert_array_equal(feats[start : start + 4], [0.0, 0.0, 0.0, 2.0])
    np.testing.assert_array_equal(feats[start + 4 : start + 10], [2.0, 2.0, 2.0, 0.0, 0.0, 0.0])
    for o in (obs.tolist(), tuple(obs.tolist()), obs):  # the float fast path, on any sequence
        floats = observation_features_floats(o, layout)
        np.testing.assert_array_equal(np.asarray(floats, dtype=np.float32), feats)


@pytest.mark.parametrize("env_id", IDS)
def test_feature_wrapper_passes_both_env_checkers(env_id: str) -> None:
    import warnings

    env = ObservationFeatures(gym.make(env_id))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", ".*different from the unwrapped version")  # a wrapper
        check_env(env, skip_render_check=True)
        if HAVE_TRAIN:  # SB3's checker too, where the train extra is installed
            from stable_baselines3.common.env_checker import check_env as sb3_check_env

            sb3_check_env(ObservationFeatures(gym.make(env_id)), warn=True)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)


@needs_train
def test_vec_features_equal_the_single_wrapper_and_transform_terminal_observations() -> None:
    from train.ppo import make_vec_env

    env_id, n = IDS[0], 2
    vec = make_vec_env(env_id, "residual", n, 4, features=True)
    dummy = make_vec_env(env_id, "residual", n, 4, vec_env="dummy", features=True)
    assert vec.observation_space.shape == dummy.observation_space.shape
    a, b = vec.reset(), dummy.reset()
    zero = np.zeros((n, *vec.action_space.shape), dtype=np.float32)
    ended = False
    for _ in range(205):
        np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-6)
        a, _, da, ia = vec.step(zero)
        b, _, db, ib = dummy.step(zero)
        for i in np.flatnonzero(da):
            ended = True
            ta, tb = ia[i]["terminal_observation"], ib[i]["terminal_observation"]
            assert ta.shape == (feature_size(vec.get_attr("layout")[0]),)
            np.testing.assert_allclose(ta, tb, rtol=1e-6, atol=1e-6)
    assert ended
