"""The scripted laws as policies: predict() protocol, batching, closed forms, paper result."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import vision_guidance_env  # noqa: F401
from policies import EstimatedOptimalPolicy, OSASuboptimalPolicy, make_policy
from tests import guidance_reference as reference
from tests.extras import needs_train
from vision_guidance_env.layout import unpack_covariance

RDV = "VisionGuidance/Rendezvous-v0"
OBS = "VisionGuidance/ObstacleAvoidance-v0"


def collect_observations(env_id: str, n: int, seed: int = 0, **kwargs) -> np.ndarray:
    """Observations visited by OSA on a few random-scenario episodes."""
    env = gym.make(env_id, scenario="random", **kwargs)
    policy = OSASuboptimalPolicy(env)
    out = []
    s = seed
    while len(out) < n:
        obs, _ = env.reset(seed=s)
        s += 1
        done = False
        while not done:
            out.append(obs)
            obs, _, terminated, truncated, _ = env.step(policy.predict(obs)[0])
            done = terminated or truncated
    rng = np.random.default_rng(seed)
    return np.array(out)[rng.choice(len(out), size=n, replace=False)]


@pytest.mark.parametrize("env_id", [RDV, OBS])
@pytest.mark.parametrize("name", ["eo", "osa", "eo-margin", "osa-margin"])
@pytest.mark.parametrize(
    "config",
    [{}, {"camera": "gimbal", "fov_deg": 30.0}, {"camera": "los0"}, {"camera": "velocity"}],
)
def test_predict_protocol_single_and_batch(env_id: str, name: str, config: dict) -> None:
    """One observation runs the law on Python floats, a batch on arrays: the same actions."""
    env = gym.make(env_id, **config)
    policy = make_policy(name, env)
    obs = collect_observations(env_id, 64, **config)
    batch, state = policy.predict(obs, state=None, episode_start=np.ones(64, bool))
    assert state is None
    assert batch.shape == (64,) + env.action_space.shape and batch.dtype == np.float32
    assert np.all(np.abs(batch) <= 1.0)
    singles = np.array([policy.predict(o)[0] for o in obs])
    np.testing.assert_allclose(batch, singles, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("env_id", [RDV, OBS])
@pytest.mark.parametrize("name", ["eo", "osa"])
def test_a_nan_observation_gives_a_nan_action_on_both_paths(env_id: str, name: str) -> None:
    """A NaN must not turn into a finite (full-scale) action: the env then refuses it."""
    env = gym.make(env_id)
    policy = make_policy(name, env)
    obs, _ = env.reset(seed=0)
    obs = obs.copy()
    obs[policy.layout["velocity"]] = np.nan
    single = policy.predict(obs)[0]
    batch = policy.predict(obs[None])[0][0]
    assert np.all(np.isnan(single)) and np.all(np.isnan(batch))
    with pytest.raises(ValueError, match="must be finite"):
        env.step(single)


@needs_train
def test_sb3_evaluate_policy_accepts_the_scripted_laws() -> None:
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor

    env = gym.make(RDV)
    env = Monitor(env)
    env.reset(seed=0)  # seeds the env's generator; evaluate_policy then resets without a seed
    mean_eo, _ = evaluate_policy(EstimatedOptimalPolicy(env), env, n_eval_episodes=2)
    mean_osa, _ = evaluate_policy(OSASuboptimalPolicy(env), env, n_eval_episodes=2)
    assert mean_osa > mean_eo  # return = -J
    assert np.isfinite(mean_eo) and np.isfinite(mean_osa)


def test_eo_rendezvous_equals_matrix_form_eq18() -> None:
    env = gym.make(RDV, a_max=1e6)  # no saturation
    policy = EstimatedOptimalPolicy(env)
    lay = policy.layout
    obs = collect_observations(RDV, 40).astype(np.float64)
    accel = policy.acceleration(obs)
    s_f = np.diag([100.0] * 3 + [10.0] * 3)
    for o, a in zip(obs, accel, strict=True):
        x = np.concatenate([o[lay["estimate"]], -o[lay["velocity"]]])
        T = o[lay["time_to_go"].start]
        ref = reference.lq_accel_matrix(x, np.zeros(6), T, s_f, np.eye(3))
        np.testing.assert_allclose(a, ref, rtol=1e-9, atol=1e-9)


def test_eo_obstacle_without_critical_obstacle_is_the_waypoint_law_eq43() -> None:
    env = gym.make(OBS, a_max=1e6)
    policy = EstimatedOptimalPolicy(env)
    lay = policy.layout
    obs = np.zeros(lay.size)
    obs[lay["velocity"]] = [10.0, 1.0, -2.0]
    obs[lay["waypoint"]] = [50.0, 7.0, 3.0]
    obs[lay["time_to_go"]] = 5.0
    obs[lay["boresight"]] = [1.0, 0.0, 0.0]
    a = policy.acceleration(obs[None])[0]  # no obstacle detected
    s_f = np.diag([100.0] * 3 + [10.0] * 3)
    # relative state to the (stationary) waypoint: x = [X_wp - X_v; -V_v], x_f = [0; -V_f]
    x = np.concatenate([obs[lay["waypoint"]], -obs[lay["velocity"]]])
    x_f = np.concatenate([np.zeros(3), [-10.0, 0.0, 0.0]])
    ref = reference.lq_accel_matrix(x, x_f, 5.0, s_f, np.diag([0.0, 1.0, 1.0]))  # (eq. 18)
    assert a[0] == 0.0
    np.testing.assert_allclose(a[1:], ref[1:], rtol=1e-9)


def test_osa_analytic_equals_finite_difference_policy() -> None:
    for env_id in (RDV, OBS):
        env = gym.make(env_id)
        obs = collect_observations(env_id, 30, seed=5)
        analytic = OSASuboptimalPolicy(env).acceleration(obs.astype(float))
        fd = reference.FiniteDifferenceOSA(env).acceleration(obs.astype(float))
        np.testing.assert_allclose(analytic, fd, rtol=1e-6, atol=1e-8)


def test_osa_adds_zero_when_no_measurement_is_expected() -> None:
    env = gym.make(RDV, fov_deg=5.0)
    obs = collect_observations(RDV, 20)
    lay = EstimatedOptimalPolicy(env).layout
    # estimates far outside a 5 deg FOV of the inertial camera
    obs[:, lay["estimate"]] = [[10.0, 50.0, 0.0]]
    eo = EstimatedOptimalPolicy(env).acceleration(obs.astype(float))
    osa = OSASuboptimalPolicy(env).acceleration(obs.astype(float))
    np.testing.assert_array_equal(eo, osa)


def test_osa_delta_a_matches_eq32_by_hand() -> None:
    env = gym.make(RDV, a_max=1e6)
    obs = collect_observations(RDV, 5, seed=2).astype(float)
    lay = EstimatedOptimalPolicy(env).layout
    eo = EstimatedOptimalPolicy(env).acceleration(obs)
    osa = OSASuboptimalPolicy(env).acceleration(obs)
    for o, a_eo, a_osa in zip(obs, eo, osa, strict=True):
        T = o[lay["time_to_go"].start]
        d = min(0.1, T)
        est, vel = o[lay["estimate"]], o[lay["velocity"]]
        P = unpack_covariance(o[lay["covariance"]])
        pred = est - vel * d - 0.5 * d * d * a_eo
        S = reference.osa_s_matrix(P, T - d, np.diag([100.0] * 3 + [10.0] * 3), np.eye(3))
        B = reference.osa_b_matrix(T - d, d, np.diag([100.0] * 3 + [10.0] * 3), np.eye(3))
        grad = reference.osa_gradient_fd(pred, P, S, np.eye(3), 1.0, d, step=1e-5)
        np.testing.assert_allclose(a_osa - a_eo, 0.5 * np.linalg.solve(B, grad), rtol=1e-4)


def test_policies_depend_on_the_observation_only() -> None:
    for env_id in (RDV, OBS):
        env = gym.make(env_id)
        policy = OSASuboptimalPolicy(env)
        obs, _ = env.reset(seed=0)
        before = policy.predict(obs)[0]
        for _ in range(5):  # the true state moves on
            env.step(np.ones(env.action_space.shape, dtype=np.float32))
        env.reset(seed=1)
        env.close()
        np.testing.assert_array_equal(policy.predict(obs)[0], before)


@pytest.mark.parametrize("env_id", [RDV, OBS])
@pytest.mark.parametrize("name", ["eo", "osa", "osa-margin"])
def test_a_policy_made_before_any_truth_exists_acts_the_same(env_id: str, name: str) -> None:
    """A policy built from an env that was never reset (no true state exists yet) takes the
    same actions on another env's episode as one built from that env after its reset: it can
    have kept nothing of the truth."""
    blind = make_policy(name, gym.make(env_id, scenario="random"))
    env = gym.make(env_id, scenario="random")
    obs, _ = env.reset(seed=4)
    sighted = make_policy(name, env)
    done = False
    while not done:
        action = sighted.predict(obs)[0]
        np.testing.assert_array_equal(blind.predict(obs)[0], action)
        obs, _, terminated, truncated, _ = env.step(action)
        done = terminated or truncated


def test_bad_policy_inputs() -> None:
    env = gym.make(RDV)
    with pytest.raises(ValueError, match="unknown policy 'lqr'"):
        make_policy("lqr", env)
    with pytest.raises(ValueError, match=r"unknown option\(s\) \['gradient'\] of policy 'osa'"):
        make_policy("osa", env, gradient="fd")
    with pytest.raises(ValueError, match=r"observation must have shape \(17,\)"):
        EstimatedOptimalPolicy(env).predict(np.zeros(5))
    with pytest.raises(TypeError, match="vision-guidance env"):
        EstimatedOptimalPolicy(gym.make("CartPole-v1"))


def run_episode(env: gym.Env, policy, seed: int) -> dict:
    obs, _ = env.reset(seed=seed)
    while True:
        obs, _, terminated, truncated, info = env.step(policy.predict(obs)[0])
        if terminated or truncated:
            return info


def test_osa_beats_eo_on_the_paper_rendezvous_over_30_seeds() -> None:
    env = gym.make(RDV)
    eo, osa = EstimatedOptimalPolicy(env), OSASuboptimalPolicy(env)
    res = {
        name: [run_episode(env, pol, seed) for seed in range(30)]
        for name, pol in (("eo", eo), ("osa", osa))
    }

    def med(name: str, key: str) -> float:
        return float(np.median([i[key] for i in res[name]]))

    # measured: miss 0.32 vs 2.6 ft, J 10 vs 340 (100 seeds)
    assert med("osa", "miss_distance") < 0.3 * med("eo", "miss_distance")
    assert med("osa", "cost") < 0.1 * med("eo", "cost")
    assert med("osa", "terminal_cost") < 0.1 * med("eo", "terminal_cost")
    # the paper: OSA pays a little more control effort for it
    assert med("eo", "control_cost") < med("osa", "control_cost") < 3 * med("eo", "control_cost")


def test_straight_in_variant_makes_eo_miss_by_paper_magnitude() -> None:
    env = gym.make(RDV, initial_velocity=[10.0, 2.0, 2.0])
    eo, osa = EstimatedOptimalPolicy(env), OSASuboptimalPolicy(env)
    miss_eo = np.median([run_episode(env, eo, s)["miss_distance"] for s in range(10)])
    miss_osa = np.median([run_episode(env, osa, s)["miss_distance"] for s in range(10)])
    assert miss_eo > 10.0  # the paper reports 14.8 ft for EO (one run)
    assert miss_osa < 1.0


def test_obstacle_mission_noise_free_eo_cuts_slightly_inside_the_circle() -> None:
    env = gym.make(OBS, noise=False)
    info = run_episode(env, EstimatedOptimalPolicy(env), 0)
    d1 = info["min_obstacle_distance"][0]
    assert 8.0 < d1 < 10.0  # tangent-point tracking with V_f = [u, 0, 0] cuts inside
    info_m = run_episode(env, make_policy("eo-margin", env), 0)
    assert info_m["min_obstacle_distance"].min() > 10.0
    assert info["miss_distance"] < 0.1 and info_m["miss_distance"] < 0.1


@pytest.mark.parametrize(
    ("kwargs", "pattern"),
    [
        ({"margin": "3"}, r"margin must be a number in \[0, 1000\], got '3'"),
        ({"margin": -1.0}, r"margin must be in \[0, 1000\] \[ft\] \(its valid range\), got -1.0"),
        ({"margin": float("nan")}, r"margin must be in \[0, 1000\]"),
        ({"margin": 1e300}, r"margin must be in \[0, 1000\]"),
        ({"foo": 1}, r"unknown option\(s\) \['foo'\] of policy 'eo'; allowed: margin, confidence"),
    ],
)
def test_bad_policy_options_are_refused_naming_them(kwargs: dict, pattern: str) -> None:
    env = gym.make(OBS)
    with pytest.raises(ValueError, match=pattern):
        make_policy("eo", env, **kwargs)
