"""The mission envs: API conformance, determinism, reward = -J, bad input, vectorisation."""

from __future__ import annotations

import dataclasses
import pickle
import re
import warnings
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import vision_guidance_env
from policies import make_policy
from tests.extras import HAVE_TRAIN, needs_plot, needs_train
from vision_guidance_env.envs import RendezvousEnv

RDV = "VisionGuidance/Rendezvous-v0"
OBS = "VisionGuidance/ObstacleAvoidance-v0"
MT = "VisionGuidance/MovingTarget-v0"
IDS = [RDV, OBS, MT]


def perfect_prior_env(env_id: str) -> gym.Env:
    """The mission of ``env_id`` with perfect estimates at first sight and no noise (a
    mission subclass that overrides one rule: the scenario's estimate rule)."""
    env_cls = type(gym.make(env_id).unwrapped)

    class PerfectPrior(env_cls.mission_class):  # type: ignore[name-defined, misc]
        def draw_scenario(self, rng):  # type: ignore[no-untyped-def]
            return dataclasses.replace(
                super().draw_scenario(rng), estimate_rule="scale", estimate_scale=1.0
            )

    class PerfectPriorEnv(env_cls):  # type: ignore[misc, valid-type]
        mission_class = PerfectPrior

    return PerfectPriorEnv(noise=False)


def rollout(env: gym.Env, seed: int, policy: str | None = "eo") -> dict:
    """Run one episode; return observations, rewards and infos."""
    pol = make_policy(policy, env) if policy else None
    obs, info = env.reset(seed=seed)
    out = {"obs": [obs], "rewards": [], "infos": [info]}
    rng = np.random.default_rng(seed)
    while True:
        action = pol.predict(obs)[0] if pol else rng.uniform(-1, 1, env.action_space.shape)
        obs, reward, terminated, truncated, info = env.step(action)
        out["obs"].append(obs)
        out["rewards"].append(reward)
        out["infos"].append(info)
        if terminated or truncated:
            return out


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("camera", ["inertial", "los0", "gimbal", "velocity"])
@pytest.mark.parametrize("fov_deg", [None, 30.0])
def test_checkers_pass_without_warnings(env_id: str, camera: str, fov_deg: float | None) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = gym.make(env_id, camera=camera, fov_deg=fov_deg)
        check_env(env.unwrapped, skip_render_check=True)
        if HAVE_TRAIN:  # SB3's checker too, where the train extra is installed
            from stable_baselines3.common.env_checker import check_env as sb3_check_env

            sb3_check_env(env.unwrapped, warn=True)


@needs_plot
@pytest.mark.parametrize("env_id", IDS)
def test_checker_with_rgb_array_render_passes_without_warnings(env_id: str) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = gym.make(env_id, render_mode="rgb_array")
        check_env(env.unwrapped, skip_render_check=False)


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("policy", ["eo", "osa"])
def test_perfect_estimates_raise_no_floating_point_warnings(env_id: str, policy: str) -> None:
    # with a perfect prior and no noise the vehicle reaches an obstacle's depth exactly 0
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = perfect_prior_env(env_id)
        pol = make_policy(policy, env)
        obs, _ = env.reset(seed=0)
        truth = env.truth()
        seen = truth.detected
        np.testing.assert_array_equal(truth.estimates[seen, :3], truth.points[seen])
        done = False
        while not done:
            obs, _, terminated, truncated, info = env.step(pol.predict(obs)[0])
            done = terminated or truncated
        assert np.all(np.isfinite(info["nees"]))


@pytest.mark.parametrize("env_id", IDS)
def test_registration_is_idempotent_and_module_form_works(env_id: str) -> None:
    vision_guidance_env.register()
    vision_guidance_env.register()
    env = gym.make(f"vision_guidance_env:{env_id}")
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("scenario", ["paper", "random"])
def test_same_seed_same_episode_bit_for_bit(env_id: str, scenario: str) -> None:
    a = rollout(gym.make(env_id, scenario=scenario), seed=7, policy=None)
    b = rollout(gym.make(env_id, scenario=scenario), seed=7, policy=None)
    c = rollout(gym.make(env_id, scenario=scenario), seed=8, policy=None)
    assert len(a["obs"]) == len(b["obs"])
    for x, y in zip(a["obs"], b["obs"], strict=True):
        assert np.array_equal(x, y)
    assert a["rewards"] == b["rewards"]
    assert not np.array_equal(a["obs"][-1], c["obs"][-1])


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("policy", ["eo", "osa", None])
def test_return_equals_minus_cost_computed_independently(env_id: str, policy: str | None) -> None:
    env = gym.make(env_id, diagnostics=True)
    run = rollout(env, seed=3, policy=policy)
    truth = env.unwrapped.truth()
    infos = run["infos"]
    final = infos[-1]
    times = np.array([i["time"] for i in infos])
    d = np.diff(times)
    accel = np.array([i["accel"] for i in infos[1:]])
    j_c = 0.5 * np.sum(np.sum(accel**2, axis=1) * d)  # 1/2 int a^T B a dt
    if env_id != OBS:
        rel = truth.points[0] - truth.position
        rel_v = -truth.velocity  # V = V_t - V_v
        if truth.point_velocities is not None:
            rel_v = truth.point_velocities[0] - truth.velocity
        j_t = 0.5 * (100.0 * rel @ rel + 10.0 * rel_v @ rel_v)
        j_s = 0.0
    else:
        dx = (truth.position - truth.waypoint)[1:]
        dv = (truth.velocity - np.array([10.0, 0.0, 0.0]))[1:]
        j_t = 0.5 * (100.0 * dx @ dx + 10.0 * dv @ dv)
        dist = np.array([i["obstacle_distance"] for i in infos[1:]])
        j_s = 0.5 * 100.0 * np.sum(np.sum(np.maximum(10.0 - dist, 0.0) ** 2, axis=1) * d)
        # the closest approach is taken along the path: at most the sampled minimum
        assert np.all(final["min_obstacle_distance"] <= dist.min(axis=0))
        assert np.all(final["min_obstacle_distance"] >= dist.min(axis=0) - 0.1)
    total = float(np.sum(run["rewards"]))
    assert total == pytest.approx(-(j_c + j_t + j_s), rel=1e-9, abs=1e-9)
    assert final["control_cost"] == pytest.approx(j_c, rel=1e-9)
    assert final["terminal_cost"] == pytest.approx(j_t, rel=1e-9, abs=1e-12)
    assert final["cost"] == pytest.approx(-total, rel=1e-9)
    terms = [i["reward_terms"] for i in infos[1:]]
    assert sum(sum(t.values()) for t in terms) == pytest.approx(total, rel=1e-12)


def test_episode_lengths_and_final_step() -> None:
    run = rollout(gym.make(RDV), seed=0)
    assert len(run["rewards"]) == 200  # t_f / dt
    assert run["infos"][-1]["time"] == pytest.approx(20.0)
    run = rollout(gym.make(RDV, dt=0.3), seed=0)  # 20 / 0.3 is not an integer
    assert len(run["rewards"]) == 67
    assert run["infos"][-1]["time"] == pytest.approx(20.0, abs=1e-9)
    run = rollout(gym.make(OBS), seed=0)
    assert len(run["rewards"]) == 100  # (X_wp - X_v(0)) / (u dt)
    assert run["infos"][-1]["miss_distance"] < 1.0


@pytest.mark.parametrize("env_id", IDS)
def test_info_has_estimation_error_and_nees_every_step(env_id: str) -> None:
    run = rollout(gym.make(env_id, diagnostics=True), seed=1)
    n = 2 if env_id == OBS else 1
    for info in run["infos"]:
        assert info["estimation_error"].shape == (n, 3)
        assert info["nees"].shape == (n,)
        assert np.all(np.isfinite(info["nees"]))
        assert np.all(info["nees"] >= 0.0)
    final = run["infos"][-1]
    for key in ("miss_distance", "terminal_cost", "control_cost", "cost"):
        assert np.isfinite(final[key])
    # the paper's initial error: -20 ft on each axis (rendezvous), +50 % of X (obstacles)
    first = run["infos"][0]["estimation_error"]
    if env_id != OBS:
        assert np.allclose(first[0], [20.0, 20.0, 20.0])
    else:
        assert np.allclose(first[0], -0.5 * np.array([30.0, 6.0, 6.0]))


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize(("dt", "steps"), [(0.1, None), (0.15, None), (0.1, 37), (0.05, 300)])
def test_image_noise_stream_is_that_of_per_step_draws(
    env_id: str, dt: float, steps: int | None
) -> None:
    """The image noise is drawn in blocks; after an episode (to its end, or ``steps`` steps
    and an unseeded reset) the generator must be where step-by-step draws (two normals per
    point and step) would have left it, so the next, unseeded episode is the same."""
    env = gym.make(env_id, scenario="random", dt=dt).unwrapped
    ref = gym.make(env_id, scenario="random", dt=dt).unwrapped
    pol = make_policy("osa", env)
    obs, _ = env.reset(seed=11)
    ref.reset(seed=11)  # the same draws at reset
    taken, done = 0, False
    while not done and taken != steps:
        obs, _, done, _, _ = env.step(pol.predict(obs)[0])
        taken += 1
    n_points = ref.mission.n_points
    for _ in range(taken):
        ref.np_random.standard_normal(2 * n_points)
    obs_next, _ = env.reset()
    ref_next, _ = ref.reset()
    assert env.np_random.bit_generator.state == ref.np_random.bit_generator.state
    np.testing.assert_array_equal(obs_next, ref_next)


DIAGNOSTIC_KEYS = {"estimation_error", "estimation_error_norm", "nees", "measured", "detected"}


@pytest.mark.parametrize("env_id", IDS)
def test_diagnostics_switch_changes_only_the_per_step_info(env_id: str) -> None:
    """Without ``diagnostics`` the same episode runs; only the last info has the diagnostics."""
    plain = rollout(gym.make(env_id, scenario="random"), seed=5, policy="osa")
    full = rollout(gym.make(env_id, scenario="random", diagnostics=True), seed=5, policy="osa")
    np.testing.assert_array_equal(np.array(plain["obs"]), np.array(full["obs"]))
    assert plain["rewards"] == full["rewards"]
    for info in plain["infos"][:-1]:
        assert not DIAGNOSTIC_KEYS & set(info)
        assert {"time", "control_cost"} <= set(info)
    last, last_full = plain["infos"][-1], full["infos"][-1]
    assert set(last) == set(last_full)
    for key in last:
        np.testing.assert_array_equal(last[key], last_full[key], err_msg=key)
    assert DIAGNOSTIC_KEYS <= set(last)
    with pytest.raises(ValueError, match="'diagnostics' must be True or False, got 1"):
        gym.make(env_id, diagnostics=1)


def test_noise_free_filter_converges_and_nees_is_consistent_with_noise() -> None:
    run = rollout(gym.make(RDV, noise=False, diagnostics=True), seed=0, policy="osa")
    assert run["infos"][-1]["estimation_error_norm"][0] < 0.5
    # with noise, the time-averaged NEES of the well-excited OSA run is of order 3 (3 states)
    nees = [
        np.mean(
            [i["nees"][0] for i in rollout(gym.make(RDV, diagnostics=True), s, "osa")["infos"][50:]]
        )
        for s in range(5)
    ]
    assert 0.3 < np.median(nees) < 30.0


def test_observation_layout_matches_docstring_tables() -> None:
    from vision_guidance_env.envs import MovingTargetEnv, ObstacleAvoidanceEnv, RendezvousEnv

    for cls in (RendezvousEnv, ObstacleAvoidanceEnv, MovingTargetEnv):
        doc = re.sub(r"\s+", " ", cls.__doc__ or "")
        table = re.sub(r"\s+", " ", cls.observation_layout().markdown())
        assert table in doc
        assert f"Box({cls.observation_layout().size},)" in doc
        for section in (
            "Description",
            "Mission",
            "Action Space",
            "Observation Space",
            "Rewards",
            "Starting State",
            "Episode End",
            "Arguments",
            "Version History",
        ):
            assert f"## {section}" in (cls.__doc__ or "")


@pytest.mark.parametrize(
    ("kwargs", "pattern"),
    [
        ({"dtt": 0.1}, r"unknown config key\(s\) \['dtt'\]"),
        ({"dt": -0.1}, r"'dt' must be in \[0.001, 1\] \[s\] \(its valid range\), got -0.1"),
        ({"dt": float("nan")}, r"'dt' must be in \[0.001, 1\] .*got nan"),
        ({"sigma": "big"}, r"'sigma' must be a number in \[0.0001, 100\], got 'big'"),
        ({"sigma": 1e-9}, r"'sigma' must be in \[0.0001, 100\] \(its valid range\), got 1e-09"),
        ({"sigma": 1e-300}, r"'sigma' must be in \[0.0001, 100\]"),
        ({"sx": 1e300}, r"'sx' must be in \[1e-06, 1e\+06\]"),
        ({"p0_std": 1e300}, r"'p0_std' must be in \[0.001, 1000\] \[ft\]"),
        ({"p0_std": 1e-300}, r"'p0_std' must be in \[0.001, 1000\] \[ft\]"),
        ({"a_max": 1e300}, r"'a_max' must be in \[0.001, 1e\+06\] \[ft/s\^2\]"),
        ({"camera": "fisheye"}, r"'camera' must be one of .*got 'fisheye'"),
        ({"camera": np.array(["gimbal"])}, r"'camera' must be one of .*got array\(\['gimbal'\]"),
        ({"fov_deg": 120.0}, r"'fov_deg' must be in \[0.1, 89.9\] \[deg\].*got 120.0"),
        ({"noise": "yes"}, r"'noise' must be True or False, got 'yes'"),
        ({"scenario": "hard"}, r"'scenario' must be 'paper' or 'random', got 'hard'"),
        ({"initial_velocity": [10, 2]}, r"'initial_velocity' must be 3 numbers, each in"),
        (
            {"initial_velocity": [1e300, 0, 0]},
            r"'initial_velocity' must be 3 numbers, each in "
            r"\[-1000, 1000\] \[ft/s\]",
        ),  # fmt: skip
        ({"a_max": 0}, r"'a_max' must be in \[0.001, 1e\+06\] .*got 0"),
        ({"sigma": 0.0}, r"'sigma' must be in .*got 0.0"),
        ({"initial_velocity": "abc"}, r"'initial_velocity' must be 3 numbers.*'abc'"),
        (
            {"camera": "velocity", "initial_velocity": [0, 0, 0]},
            r"'initial_velocity' must have a norm >= 0.001 ft/s with camera='velocity'",
        ),
        (
            {"camera": "velocity", "initial_velocity": [1e-320, 0, 0]},
            r"'initial_velocity' must have a norm >= 0.001 ft/s with camera='velocity'",
        ),
        (
            {"sigma": 1e-3, "p0_std": 100.0},
            r"'p0_std' = 100.0 ft is too large for sigma = 0.001 over 200 steps: "
            r"\(p0_std / sigma\)\^2 x steps must be <= 1e\+11 .*got 2e\+12; p0_std <= 22.4 ft here",
        ),
        ({"dt": 10**400}, r"'dt' must be in \[0.001, 1\] \[s\] .*got 1000"),
        ({"initial_velocity": ["10", "2", "0"]}, r"'initial_velocity' must be 3 numbers"),
        ({"initial_velocity": [True, False, True]}, r"'initial_velocity' must be 3 numbers"),
        ({"initial_velocity": [10**400, 0, 0]}, r"'initial_velocity' must be 3 numbers"),
        ({"t_f": 1e-10}, r"'t_f' must be in \[0.01, 1000\] \[s\]"),
        ({"t_f": 0.05, "dt": 0.1}, r"'t_f' must be at least one step dt = 0.1 s, got 0.05"),
        ({"dtt": 0.5}, r"\(given \{'dtt': 0.5\}\)"),
    ],
)
def test_bad_config_raises_naming_key_and_value(kwargs: dict, pattern: str) -> None:
    """The same ValueError and message in the single and the batched env."""
    messages = []
    for make in (
        lambda: gym.make(RDV, **kwargs),
        lambda: gym.make_vec(RDV, num_envs=2, vectorization_mode="vector_entry_point", **kwargs),
    ):
        with pytest.raises(ValueError, match=pattern) as err:
            make()
        messages.append(str(err.value))
    assert messages[0] == messages[1]


def test_bad_obstacle_config_and_t_f() -> None:
    with pytest.raises(ValueError, match=r"'d_min' must be in \[0.01, 1000\] \[ft\].*got -1"):
        gym.make(OBS, d_min=-1)
    with pytest.raises(ValueError, match=r"'d_min' must be in .*got 1e\+300"):
        gym.make(OBS, d_min=1e300)
    with pytest.raises(ValueError, match=r"'t_f' must be in \[0.01, 1000\] \[s\].*got 0"):
        gym.make(RDV, t_f=0)
    with pytest.raises(ValueError, match=r"render_mode must be one of .*got 'ascii'"):
        RendezvousEnv(render_mode="ascii")


@pytest.mark.parametrize("env_id", IDS)
def test_nan_and_inf_actions_raise_and_big_actions_are_clipped(env_id: str) -> None:
    env = gym.make(env_id, diagnostics=True).unwrapped
    env.reset(seed=0)
    n = env.action_space.shape[0]
    bad = np.zeros(n, dtype=np.float32)
    bad[0] = np.nan
    with pytest.raises(ValueError, match="action must be finite"):
        env.step(bad)
    bad[0] = np.inf
    with pytest.raises(ValueError, match="action must be finite, got .*inf"):
        env.step(bad)
    with pytest.raises(ValueError, match=r"action must have shape"):
        env.step(np.zeros(n + 1))
    pattern = r"action must be real numbers of shape \(\d,\) \(in \[-1, 1\]\), got str 'up'"
    with pytest.raises(ValueError, match=pattern):
        env.step("up")
    _, _, _, _, info = env.step(np.full(n, 5.0))
    assert info["action_clipped"] is True
    assert np.allclose(info["accel"][list(env.controlled_axes)], env.mission.a_max)
    _, _, _, _, info = env.step(np.full(n, 0.5))
    assert info["action_clipped"] is False


def test_step_before_reset_and_after_end_raise() -> None:
    env = gym.make(RDV, t_f=0.2).unwrapped
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(3))
    env.reset(seed=0)
    env.step(np.zeros(3))
    _, _, terminated, _, _ = env.step(np.zeros(3))
    assert terminated
    with pytest.raises(RuntimeError, match="episode has ended"):
        env.step(np.zeros(3))


def test_obstacle_action_controls_only_y_and_z() -> None:
    env = gym.make(OBS, diagnostics=True).unwrapped
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([1.0, -1.0], dtype=np.float32))
    assert info["accel"][0] == 0.0
    assert info["accel"][1] == pytest.approx(env.mission.a_max)
    assert env.truth().velocity[0] == pytest.approx(10.0)


def test_limited_fov_gates_measurements() -> None:
    # the target leaves a narrow inertial FOV (it starts 15.8 deg off the X axis)
    run = rollout(gym.make(RDV, fov_deg=10.0, diagnostics=True), seed=0)
    assert not any(i["measured"][0] for i in run["infos"][1:5])
    run = rollout(gym.make(RDV, fov_deg=30.0, diagnostics=True), seed=0)
    assert all(i["measured"][0] for i in run["infos"][1:50])


@needs_train
@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("start_method", ["fork", "spawn"])
def test_env_pickles_and_runs_in_subprocvecenv(env_id: str, start_method: str) -> None:
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    env = gym.make(env_id)
    env.reset(seed=0)
    clone = pickle.loads(pickle.dumps(env.unwrapped))
    assert clone.config == env.unwrapped.config
    # a spawned worker has not imported the package: the "module:id" form registers it there
    worker_id = env_id if start_method == "fork" else f"vision_guidance_env:{env_id}"
    vec = make_vec_env(
        worker_id,
        n_envs=2,
        seed=11,
        vec_env_cls=SubprocVecEnv,
        vec_env_kwargs={"start_method": start_method},
    )
    try:
        obs = vec.reset()
        ref0, _ = gym.make(env_id).reset(seed=11)
        ref1, _ = gym.make(env_id).reset(seed=12)
        assert np.array_equal(obs[0], ref0) and np.array_equal(obs[1], ref1)
        for _ in range(5):
            obs, rewards, dones, infos = vec.step(np.zeros((2,) + env.action_space.shape))
        assert obs.shape == (2,) + env.observation_space.shape
        assert np.all(np.isfinite(rewards))
    finally:
        vec.close()


def test_los0_camera_points_along_the_initial_estimate_not_the_truth() -> None:
    env = gym.make(RDV, camera="los0")
    obs, _ = env.reset(seed=0)
    base = env.unwrapped
    lay = base.layout
    est = obs[lay["estimate"]].astype(float)
    t = base.truth()
    truth = (t.points[0] - t.position).astype(float)
    assert np.allclose(obs[lay["boresight"]], est / np.linalg.norm(est), atol=1e-6)
    assert not np.allclose(obs[lay["boresight"]], truth / np.linalg.norm(truth), atol=1e-3)
    obs, *_ = env.step(np.zeros(3, dtype=np.float32))
    assert np.allclose(obs[lay["boresight"]], est / np.linalg.norm(est), atol=1e-6)


def test_render_fps_follows_dt() -> None:
    assert gym.make(RDV, dt=0.05).unwrapped.metadata["render_fps"] == 20
    assert gym.make(RDV).unwrapped.metadata["render_fps"] == 10


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize(
    ("action", "pattern"),
    [
        (lambda n: np.full(n, "a"), r"real numbers of shape .*got dtype <U1"),
        (lambda n: np.array([object()] * n), r"real numbers of shape .*got dtype object"),
        (lambda n: np.zeros(n, dtype=complex), r"real numbers of shape .*got dtype complex128"),
        (lambda n: np.zeros(n, dtype=bool), r"real numbers of shape .*got dtype bool"),
        (lambda n: [None] * n, r"real numbers of shape .*got dtype object"),
        (lambda n: "up", r"real numbers of shape .*got str"),
    ],
)
def test_non_numeric_actions_get_one_clear_error_in_single_and_batched_envs(
    env_id: str, action: Any, pattern: str
) -> None:
    """The same ValueError, naming what is wrong, in the single and the batched env."""
    env = gym.make(env_id)
    env.reset(seed=0)
    n = env.action_space.shape[0]
    with pytest.raises(ValueError, match="action must be " + pattern):
        env.step(action(n))
    vec = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point")
    vec.reset(seed=0)
    one = action(n)
    batch = one if isinstance(one, str) else np.stack([np.asarray(one)] * 2)
    with pytest.raises(ValueError, match="actions must be " + pattern):
        vec.step(batch)


@pytest.mark.parametrize("env_id", [RDV, "VisionGuidance/MovingTarget-v0"])
@pytest.mark.parametrize("mode", ["velocity", "gimbal"])
def test_a_camera_along_v_v_holds_its_axis_when_the_vehicle_stops(env_id: str, mode: str) -> None:
    """V_v = 0 after one full-braking step: the camera keeps the axis it had (no error), the
    same in the single and the batched env, and OSA predicts through it."""
    kwargs = {"camera": mode, "initial_velocity": [10.0, 0.0, 0.0], "a_max": 10.0, "dt": 1.0}
    env = gym.make(env_id, **kwargs)
    vec = gym.make_vec(env_id, num_envs=1, vectorization_mode="vector_entry_point", **kwargs)
    env.reset(seed=0)
    vec.reset(seed=0)
    brake = np.array([-1.0, 0.0, 0.0], dtype=np.float32)
    for action in (brake, np.zeros(3, dtype=np.float32)):
        o1, *_ = env.step(action)
        o2, *_ = vec.step(action[None])
        np.testing.assert_array_equal(o1, o2[0])
    assert not np.any(env.unwrapped.truth().velocity)
    if mode == "velocity":  # the gimbal follows the target; the velocity camera held V_v(0)
        np.testing.assert_allclose(env.unwrapped.truth().attitude[0], [1.0, 0, 0], atol=1e-12)
    make_policy("osa", env).predict(o1)


def test_a_positive_v0_std_below_its_floor_is_refused() -> None:
    mt = "VisionGuidance/MovingTarget-v0"
    with pytest.raises(ValueError, match=r"'v0_std' must be 0 \(V_t known\) or in \[0.001, 30\]"):
        gym.make(mt, v0_std=1e-25)
    gym.make(mt, v0_std=0.0)
    gym.make(mt, v0_std=1e-3)


def test_the_velocity_camera_check_uses_the_start_velocity_the_mission_gives() -> None:
    """The obstacle mission replaces V_v(0)'s X by u > 0: [0, 0, 0] is a valid override there
    with the velocity camera; in the rendezvous it is refused."""
    env = gym.make(OBS, camera="velocity", initial_velocity=[0.0, 0.0, 0.0])
    env.reset(seed=0)
    np.testing.assert_allclose(env.unwrapped.truth().velocity, [10.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="must have a norm >= 0.001"):
        gym.make(RDV, camera="velocity", initial_velocity=[0.0, 0.0, 0.0])


@pytest.mark.parametrize("used", [0, 1, 5, 8])
def test_the_noise_stream_gives_back_what_an_episode_did_not_use(used: int) -> None:
    """A block holds the draws per-step calls would give, in their order; after ``used``
    steps of it the generator is given back to where those per-step calls leave it."""
    from vision_guidance_env.noise import BLOCK, NoiseStream

    rng, per_step = np.random.default_rng(3), np.random.default_rng(3)
    stream = NoiseStream(rng, n_points=2, dt=0.1)
    block = stream.block(0.85)  # 8 whole steps remain
    assert block.shape == (8, 2, 2)
    np.testing.assert_array_equal(
        block[:used].reshape(used, 2, 2),
        np.array([per_step.standard_normal((2, 2)) for _ in range(used)]).reshape(used, 2, 2),
    )
    stream.give_back(used)
    assert rng.standard_normal() == per_step.standard_normal()
    assert len(stream.block(1e6)) == BLOCK and len(stream.block(0.05)) == 1
