"""The information laws (ours): their maneuvers climb their objectives, and how they relate to
the paper's OSA."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import vision_guidance_env  # noqa: F401
from policies import POLICY_NAMES, make_policy
from policies.information import PERP_GAIN, _sandwich
from vision_guidance_env import guidance
from vision_guidance_env.camera import IDENTITY_ROWS, attitude_from_boresight, measurement_rows
from vision_guidance_env.filters import ekf
from vision_guidance_env.linalg3 import sym3_inverse as _inverse
from vision_guidance_env.ops import FLOAT_OPS

RDV, OBS, MT = (
    "VisionGuidance/Rendezvous-v0",
    "VisionGuidance/ObstacleAvoidance-v0",
    "VisionGuidance/MovingTarget-v0",
)


def _updated(x: np.ndarray, p: tuple, att: tuple, sigma: float) -> tuple:
    _, h1, h2, *_ = measurement_rows(tuple(x), att)
    return ekf.update_components(tuple(x), p, (h1, h2), att, sigma)[1]


@pytest.mark.parametrize("camera", ["inertial", "general"])
def test_information_gradients_equal_finite_differences_of_their_objectives(camera: str) -> None:
    """The kernel's gradient with S = P W P is that of tr[W (P^- - P^+)] (A: W = I) and of
    log(det P^- / det P^+) (D: W = (P^+)^-1 frozen), w.r.t. the maneuver (X^- = X - Delta d^2/2)."""
    rng = np.random.default_rng(7)
    sigma, d = 0.7, 0.1
    for _ in range(10):
        L = np.eye(3) if camera == "inertial" else attitude_from_boresight(rng.normal(size=3))
        att = IDENTITY_ROWS if camera == "inertial" else tuple(float(v) for v in L.ravel())
        x = L.T @ np.array([rng.uniform(15, 80), *rng.uniform(-10, 10, 2)])
        A = rng.normal(size=(3, 3))
        P = A @ A.T * rng.uniform(1, 50) + np.eye(3)
        p = (P[0, 0], P[1, 1], P[2, 2], P[0, 1], P[0, 2], P[1, 2])
        up = _updated(x, p, att, sigma)

        def trace_drop(y: np.ndarray, p: tuple = p, att: tuple = att) -> float:
            return sum(p[:3]) - sum(_updated(y, p, att, sigma)[:3])

        def log_det_ratio(y: np.ndarray, p: tuple = p, att: tuple = att) -> float:
            det_prior = _inverse(p, FLOAT_OPS)[1]
            return float(np.log(det_prior / _inverse(_updated(y, p, att, sigma), FLOAT_OPS)[1]))

        objectives = {
            "A": ((1.0, 1.0, 1.0, 0.0, 0.0, 0.0), trace_drop),
            "D": (_inverse(up, FLOAT_OPS)[0], log_det_ratio),
        }
        for w, f in objectives.values():
            grad = guidance.osa_gradient_components(tuple(x), p, _sandwich(p, w), att, sigma, d)
            fd = np.empty(3)
            for i in range(3):
                e = np.zeros(3)
                e[i] = 1e-3
                fd[i] = (f(x - 0.5 * d * d * e) - f(x + 0.5 * d * d * e)) / 2e-3
            np.testing.assert_allclose(grad, fd, rtol=1e-5, atol=1e-9 * np.abs(fd).max())


def test_a_optimal_is_osa_where_the_terminal_weight_covers_every_axis() -> None:
    """In the rendezvous E = I, so OSA's cost weight (s / Lambda) P E P is A-optimal's with
    lam = s / Lambda: the same actions. In the obstacle mission (E = diag(0, 1, 1)) they differ."""
    for env_id, same in ((RDV, True), (OBS, False)):
        env = gym.make(env_id, scenario="random")
        osa, aopt = make_policy("osa", env), make_policy("aopt", env)
        diffs = []
        for seed in range(3):
            obs, _ = env.reset(seed=seed)
            for _ in range(150):
                a, b = osa.predict(obs)[0], aopt.predict(obs)[0]
                diffs.append(float(np.abs(a - b).max()))
                obs, _, done, _, _ = env.step(a)
                if done:
                    break
        assert (max(diffs) < 1e-5) if same else (max(diffs) > 1e-3), (env_id, max(diffs))


@pytest.mark.parametrize("name", ["aopt", "dopt", "perp"])
@pytest.mark.parametrize("env_id", [RDV, OBS, MT])
def test_information_laws_batched_equal_single(name: str, env_id: str) -> None:
    env = gym.make(env_id, scenario="random")
    policy = make_policy(name, env)
    rows = []
    obs, _ = env.reset(seed=1)
    for _ in range(60):
        rows.append(obs)
        obs, _, done, _, _ = env.step(policy.predict(obs)[0])
        if done:
            break
    batch = np.stack(rows)
    single = np.stack([policy.predict(o)[0] for o in rows])
    np.testing.assert_allclose(policy.predict(batch)[0], single, rtol=1e-5, atol=1e-6)


def test_perp_adds_its_gain_across_the_line_of_sight() -> None:
    env = gym.make(RDV)
    eo, perp = make_policy("eo", env), make_policy("perp", env)
    obs, _ = env.reset(seed=0)
    lay = env.unwrapped.layout.slices
    a_max = env.unwrapped.mission.a_max
    delta = (perp.predict(obs)[0] - eo.predict(obs)[0]) * a_max
    los = obs[lay["estimate"]] / np.linalg.norm(obs[lay["estimate"]])
    assert abs(delta @ los) < 1e-4 * a_max
    assert np.linalg.norm(delta) == pytest.approx(PERP_GAIN * a_max, rel=1e-4)


def test_information_laws_are_registered() -> None:
    for name in ("aopt", "dopt", "perp", "aopt-margin"):
        assert name in POLICY_NAMES
        make_policy(name, gym.make(MT))  # the 6-state filter too


def test_perp_turns_the_relative_velocity_on_the_moving_target() -> None:
    env = gym.make(MT)
    eo, perp = make_policy("eo", env), make_policy("perp", env)
    obs, _ = env.reset(seed=0)
    for _ in range(3):
        obs, *_ = env.step(eo.predict(obs)[0])
    lay = env.unwrapped.layout.slices
    a_max = env.unwrapped.mission.a_max
    delta = (perp.predict(obs)[0] - eo.predict(obs)[0]) * a_max
    los = obs[lay["estimate"]] / np.linalg.norm(obs[lay["estimate"]])
    closing = -obs[lay["velocity_estimate"]]  # V_v - V_hat_t
    across = closing - (closing @ los) * los
    np.testing.assert_allclose(delta, PERP_GAIN * a_max * across / np.linalg.norm(across),
                               rtol=1e-4, atol=1e-6)  # fmt: skip


@pytest.mark.parametrize("name", ["aopt", "dopt"])
def test_the_moving_target_maneuver_is_osas_step_on_its_scaled_objective(name: str) -> None:
    """The moving target: the maneuver equals (Lambda / 2 beta) times the finite-difference
    gradient of lam f, f the measure of the predicted position block P^-_XX and lam =
    f_OSA(0) / f(0), with OSA's value f_OSA = tr[W (P^- - P^+)] of the whole 6-state
    covariance (W of eq. 29, ``guidance.osa_w_components``) from the 6-state EKF update."""
    from vision_guidance_env.layout import COV6_INDEX, COV_INDEX

    env = gym.make(MT, scenario="random", a_max=1e4)
    policy = make_policy(name, env)
    m = env.unwrapped.mission
    sigma = m.sigma
    lay = m.layout.slices
    for obs, p, a_eo, d, pred, att in _next_measurements(env, policy):
        T1 = max(p.T - d, 0.0)
        _, scale = policy._time_terms(T1, d, p.sx, p.sv)
        p6 = tuple(float(v) for v in obs[lay["covariance"]])
        _, p6_pred = ekf.predict6_components((0.0,) * 6, p6, (0.0, 0.0, 0.0), d)
        K = {ij: k for k, ij in enumerate(COV6_INDEX)}
        cov = tuple(p6_pred[K[ij]] for ij in COV_INDEX)  # P^-_XX
        x0 = np.array(pred)
        _, h1, h2, *_ = measurement_rows(tuple(x0), att)
        _, up6 = ekf.update6_components((*x0, 0.0, 0.0, 0.0), p6_pred, (h1, h2), att, sigma)
        wpp, wpv, wvv = guidance.osa_w_components(T1, m.sx, m.sv)
        W = np.kron(np.array([[wpp, wpv], [wpv, wvv]]), np.eye(3))
        drop6 = np.zeros((6, 6))
        for (i, j), a, b in zip(COV6_INDEX, p6_pred, up6, strict=True):
            drop6[i, j] = drop6[j, i] = a - b
        f_osa = float(np.trace(W @ drop6))

        f0, grad = _measure_and_gradient(name, x0, cov, att, sigma, d)
        delta = np.array(policy.law(obs.tolist(), FLOAT_OPS)) - np.array(a_eo)
        np.testing.assert_allclose(delta, scale * (f_osa / f0) * grad, rtol=1e-4, atol=1e-9)


@pytest.mark.parametrize("name", ["aopt", "dopt"])
def test_the_laws_maneuver_is_osas_step_on_its_scaled_objective(name: str) -> None:
    """The policy's maneuver (its action minus EO's) equals (Lambda / 2 beta) times the
    finite-difference gradient of lam f, with lam = f_OSA(0) / f(0) and f the measure,
    computed here from the EKF update alone (rendezvous: every axis controlled)."""
    env = gym.make(RDV, scenario="random", a_max=1e4)
    policy = make_policy(name, env)
    sigma = env.unwrapped.mission.sigma
    for obs, p, a_eo, d, pred, att in _next_measurements(env, policy):
        coeff, scale = policy._time_terms(max(p.T - d, 0.0), d, p.sx, p.sv)
        cov = p.covariance
        x0 = np.array(pred)

        f0, grad = _measure_and_gradient(name, x0, cov, att, sigma, d)
        drop0 = sum(cov[:3]) - sum(_updated(x0, cov, att, sigma)[:3])
        expected_delta = scale * (coeff * drop0 / f0) * grad
        delta = np.array(policy.law(obs.tolist(), FLOAT_OPS)) - np.array(a_eo)
        np.testing.assert_allclose(delta, expected_delta, rtol=1e-4, atol=1e-9)


def _next_measurements(env: gym.Env, policy: Any) -> Any:
    """Five observations of an episode of seed 5 under tiny random actions (seed 2), each with
    its terminal problem, EO's action, the next step d [s], the predicted estimate and the
    camera attitude then (a measurement is expected at each): ``(obs, p, a_eo, d, pred,
    att)``."""
    from policies.scripted import estimated_optimal

    obs, _ = env.reset(seed=5)
    rng = np.random.default_rng(2)
    for _ in range(5):
        p = policy._problem(obs.tolist(), FLOAT_OPS, 0.0)
        a_eo = estimated_optimal(p)
        d, pred, att, expected = policy._next_measurement(p, a_eo, FLOAT_OPS)
        assert expected
        yield obs, p, a_eo, d, pred, att
        obs, *_ = env.step(rng.uniform(-1e-4, 1e-4, 3).astype(np.float32))


def _measure_and_gradient(
    name: str, x0: np.ndarray, cov: tuple, att: tuple, sigma: float, d: float
) -> tuple[float, np.ndarray]:
    """The law's measure f of the next measurement at the predicted estimate ``x0`` (A: the
    drop of tr P; D: log(det P^- / det P^+), from the EKF update alone) and its gradient
    w.r.t. the maneuver (X^- = X - Delta d^2 / 2) by central differences."""

    def measure(y: np.ndarray) -> float:
        up = _updated(y, cov, att, sigma)
        if name == "aopt":
            return sum(cov[:3]) - sum(up[:3])
        return float(np.log(np.linalg.det(_full(cov)) / np.linalg.det(_full(up))))

    grad = np.empty(3)
    for i in range(3):
        e = np.zeros(3)
        e[i] = 1e-3
        grad[i] = (measure(x0 - 0.5 * d * d * e) - measure(x0 + 0.5 * d * d * e)) / 2e-3
    return measure(x0), grad


def _full(p: tuple) -> np.ndarray:
    a, d, f, b, c, e = p
    return np.array([[a, b, c], [b, d, e], [c, e, f]])


def test_information_laws_take_no_gradient_option() -> None:
    with pytest.raises(ValueError, match=r"unknown option\(s\) \['gradient'\] of policy 'dopt'"):
        make_policy("dopt", gym.make(RDV), gradient="fd")
