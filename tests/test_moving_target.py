"""MovingTarget-v0: the 6-state EKF, the general OSA forms, and the stationary limit."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import vision_guidance_env  # noqa: F401
from policies import make_policy
from tests import guidance_reference as reference
from tests.profiles import examples
from vision_guidance_env import guidance
from vision_guidance_env.camera import attitude_from_boresight
from vision_guidance_env.filters.ekf import predict6_components, update6_components
from vision_guidance_env.layout import pack_covariance, unpack_covariance

RDV = "VisionGuidance/Rendezvous-v0"
MT = "VisionGuidance/MovingTarget-v0"


@pytest.mark.parametrize("scenario", ["paper", "random"])
@pytest.mark.parametrize("noise", [False, True])
@pytest.mark.parametrize("policy", ["eo", "osa"])
def test_a_stationary_target_with_no_velocity_prior_is_the_rendezvous(
    scenario: str, noise: bool, policy: str
) -> None:
    """V_t = 0 and v0_std = 0: the same trajectory, actions and costs as Rendezvous-v0."""
    a = gym.make(RDV, scenario=scenario, noise=noise)
    b = gym.make(MT, scenario=scenario, noise=noise, target_velocity=[0, 0, 0], v0_std=0.0)
    pa, pb = make_policy(policy, a), make_policy(policy, b)
    for seed in (0, 7):
        oa, _ = a.reset(seed=seed)
        ob, _ = b.reset(seed=seed)
        lay_a, lay_b = a.unwrapped.layout, b.unwrapped.layout
        done = False
        while not done:
            act_a, act_b = pa.predict(oa)[0], pb.predict(ob)[0]
            np.testing.assert_allclose(act_b, act_a, atol=1e-9)
            oa, ra, done, _, ia = a.step(act_a)
            ob, rb, _, _, ib = b.step(act_b)
            assert rb == pytest.approx(ra, rel=1e-9, abs=1e-12)
            np.testing.assert_allclose(ob[lay_b["estimate"]], oa[lay_a["estimate"]], atol=1e-9)
            np.testing.assert_allclose(
                unpack_covariance(ob[lay_b["covariance"]])[:3, :3],
                unpack_covariance(oa[lay_a["covariance"]]),
                rtol=1e-6,
            )
        assert ib["cost"] == pytest.approx(ia["cost"], rel=1e-9)
        np.testing.assert_allclose(b.unwrapped.truth().position, a.unwrapped.truth().position)


def _numpy_ekf_step(x, P, acc, d, z, L, sigma, q):  # type: ignore[no-untyped-def]
    """The 6-state EKF written with numpy matrices (eq. 9-16), independently of the kernels."""
    F = np.eye(6)
    F[:3, 3:] = d * np.eye(3)
    G = np.concatenate([-0.5 * d * d * np.eye(3), -d * np.eye(3)])  # (eq. 9)
    Q = q * np.block([[d**3 / 3 * np.eye(3), d**2 / 2 * np.eye(3)],
                      [d**2 / 2 * np.eye(3), d * np.eye(3)]])  # fmt: skip
    x = F @ x + G @ acc
    P = F @ P @ F.T + Q
    xc = L @ x[:3]
    h = xc[1:] / xc[0]
    H = np.hstack([np.array([[-h[0], 1.0, 0.0], [-h[1], 0.0, 1.0]]) @ L / xc[0], np.zeros((2, 3))])
    R = sigma**2 / xc[0] ** 2 * np.eye(2)
    K = P @ H.T @ np.linalg.inv(H @ P @ H.T + R)
    A = np.eye(6) - K @ H
    return x + K @ (z - h), A @ P @ A.T + K @ R @ K.T  # Joseph form


@pytest.mark.parametrize("seed", range(10))
def test_six_state_ekf_equals_an_independent_numpy_filter_over_a_sequence(seed: int) -> None:
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(6, 6))
    P = 20.0 * a @ a.T + np.diag([400.0] * 3 + [4.0] * 3)
    x = np.r_[rng.uniform(60.0, 120.0), rng.uniform(-30.0, 30.0, 2), rng.normal(size=3)]
    p = tuple(pack_covariance(P))
    xs = tuple(x)
    sigma, q, d = 0.8, 0.05 * seed, 0.1
    for _ in range(40):
        acc = rng.uniform(-2.0, 2.0, 3)
        L = attitude_from_boresight(x[:3] + rng.normal(size=3))
        z = rng.normal(scale=0.01, size=2) + np.array([0.1, -0.1])
        xs, p = predict6_components(xs, p, tuple(acc), d, q)
        xs, p = update6_components(xs, p, tuple(z), tuple(L.ravel()), sigma)
        x, P = _numpy_ekf_step(x, P, acc, d, z, L, sigma, q)
        np.testing.assert_allclose(xs, x, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(unpack_covariance(np.array(p)), P, rtol=1e-7, atol=1e-9)


@settings(max_examples=examples(60))
@given(
    st.floats(0.3, 30.0), st.floats(0.01, 10.0), st.integers(0, 2**31 - 1),
    st.floats(20.0, 200.0),
)  # fmt: skip
def test_six_state_covariance_stays_symmetric_positive_definite(
    p0: float, v0: float, seed: int, depth: float
) -> None:
    rng = np.random.default_rng(seed)
    xs: tuple = (depth, *rng.uniform(-20.0, 20.0, 2), *rng.normal(size=3))
    p: tuple = (p0 * p0,) * 3 + (v0 * v0,) * 3 + (0.0,) * 15
    for _ in range(30):
        xs, p = predict6_components(xs, p, tuple(rng.uniform(-3, 3, 3)), 0.1)
        if xs[0] <= 1.0:
            break
        z = (xs[1] / xs[0] + rng.normal(scale=0.01), xs[2] / xs[0] + rng.normal(scale=0.01))
        xs, p = update6_components(xs, p, z, tuple(np.eye(3).ravel()), 1.0)
        P = unpack_covariance(np.array(p))
        assert np.all(np.isfinite(P))
        assert np.linalg.eigvalsh(P).min() > -1e-9 * np.abs(P).max()


@pytest.mark.parametrize("T1", [0.3, 4.0, 15.0])
def test_w_closed_form_equals_the_matrix_form_eq29_and_s_xx_its_position_block(T1: float) -> None:
    sx, sv, d = 100.0, 10.0, 0.1
    phi = reference.state_transition(T1)
    gram = reference.gramian(T1, np.eye(3))
    s_f = np.diag([sx] * 3 + [sv] * 3)
    W = phi.T @ s_f @ gram @ s_f @ np.linalg.inv(np.eye(6) + gram @ s_f) @ phi  # (eq. 29)
    wpp, wpv, wvv = guidance.osa_w_components(T1, sx, sv)
    np.testing.assert_allclose([W[0, 0], W[0, 3], W[3, 3]], [wpp, wpv, wvv], rtol=1e-12)
    assert W[3, 0] == pytest.approx(wpv, rel=1e-12)
    assert wpp == pytest.approx(guidance.osa_s(T1, sx, sv) / guidance.lq_lambda(T1, sx, sv))
    rng = np.random.default_rng(int(T1 * 10))
    a = rng.normal(size=(6, 6))
    P = 10.0 * a @ a.T
    F = np.eye(6)
    F[:3, 3:] = d * np.eye(3)
    q = 0.3  # white target acceleration density [ft^2/s^3]
    Q = q * np.block([[d**3 / 3 * np.eye(3), d**2 / 2 * np.eye(3)],
                      [d**2 / 2 * np.eye(3), d * np.eye(3)]])  # fmt: skip
    Pm = F @ P @ F.T + Q
    pxx, sxx = guidance.osa_moving_weights(
        tuple(pack_covariance(P[:3, :3])), tuple(P[:3, 3:].ravel()),
        tuple(pack_covariance(P[3:, 3:])), d, T1, sx, sv, q,
    )  # fmt: skip
    np.testing.assert_allclose(unpack_covariance(np.array(pxx)), Pm[:3, :3], rtol=1e-12)
    np.testing.assert_allclose(
        unpack_covariance(np.array(sxx)), (Pm @ W @ Pm)[:3, :3], rtol=1e-10, atol=1e-12
    )


@pytest.mark.parametrize("seed", range(6))
def test_osa_gradient_with_the_six_state_weight_equals_finite_differences(seed: int) -> None:
    """The analytic gradient (eqs. 38-40) with S_XX of the 6-state P equals central
    differences of the expected information term f(Delta_a) = tr[S_XX H^T Gamma^-1 H]."""
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(6, 6))
    P = 30.0 * a @ a.T + np.eye(6)
    T1, d, sigma = 3.0 + seed, 0.1, 1.0
    pxx, sxx = guidance.osa_moving_weights(
        tuple(pack_covariance(P[:3, :3])), tuple(P[:3, 3:].ravel()),
        tuple(pack_covariance(P[3:, 3:])), d, T1, 100.0, 10.0,
    )  # fmt: skip
    X = np.r_[rng.uniform(40.0, 90.0), rng.uniform(-15.0, 15.0, 2)]
    L = attitude_from_boresight(X + rng.normal(size=3))
    Pxx, Sxx = unpack_covariance(np.array(pxx)), unpack_covariance(np.array(sxx))
    grad = guidance.osa_gradient_components(tuple(X), pxx, sxx, tuple(L.ravel()), sigma, d)
    fd = reference.osa_gradient_fd(X, Pxx, Sxx, L, sigma, d, step=1e-5)
    np.testing.assert_allclose(grad, fd, rtol=1e-4, atol=1e-9 * np.abs(fd).max())
    assert np.abs(fd).max() > 0.0


def test_osa_beats_eo_on_the_paper_moving_target_over_30_seeds() -> None:
    """Dual control pays when the target velocity must be learned: OSA's median J well below
    EO's (in `make demo`'s 1000 episodes: 544 vs 5.4e4, 0.01x; asserted with a wide margin)."""
    env = gym.make(MT)
    eo, osa = make_policy("eo", env), make_policy("osa", env)
    costs: dict[str, list[float]] = {"eo": [], "osa": []}
    for seed in range(30):
        for name, pol in (("eo", eo), ("osa", osa)):
            obs, _ = env.reset(seed=seed)
            done = False
            while not done:
                obs, _, done, _, info = env.step(pol.predict(obs)[0])
            costs[name].append(info["cost"])
    assert np.median(costs["osa"]) < 0.2 * np.median(costs["eo"])


def test_the_filter_learns_the_target_velocity_under_osa() -> None:
    """Noise-free paper scenario: the velocity estimate error falls from |V_t| to well below
    it (V_t = [2, -1, 0.5] ft/s, prior mean 0)."""
    env = gym.make(MT, noise=False)
    pol = make_policy("osa", env)
    obs, _ = env.reset(seed=0)
    t0 = env.unwrapped.truth()
    err0 = np.linalg.norm(t0.estimates[0, 3:] - (t0.point_velocities[0] - t0.velocity))
    done = False
    while not done:
        obs, _, done, _, info = env.step(pol.predict(obs)[0])
    t = env.unwrapped.truth()
    err = np.linalg.norm(t.estimates[0, 3:] - (t.point_velocities[0] - t.velocity))
    assert err0 == pytest.approx(np.linalg.norm([2.0, -1.0, 0.5]))
    assert err < 0.1 * err0
    assert info["miss_distance"] < 3.0  # 1.0 ft measured; EO misses by 36.5 ft here


@pytest.mark.parametrize("steps", [5, 40, 120])
def test_osa_maneuver_from_an_observation_equals_the_matrix_forms(steps: int) -> None:
    """OSA - EO on real observations (non-zero cross-covariances) equals Delta_a = 1/2
    B_{k+1}^-1 grad f (eq. 32) built from numpy matrices: Phi and G of eq. 9, B_{k+1} of
    eq. 28, S_{k+1} = P^- W P^- of eq. 29, and a finite-difference gradient of f."""
    env = gym.make(MT, camera="inertial")
    eo, osa = make_policy("eo", env), make_policy("osa", env)
    obs, _ = env.reset(seed=4)
    for _ in range(steps):
        obs, *_ = env.step(osa.predict(obs)[0])
    m = env.unwrapped.mission
    lay = m.layout
    o = obs.astype(float)
    x = np.r_[o[lay["estimate"]], o[lay["velocity_estimate"]]]
    P = unpack_covariance(o[lay["covariance"]])
    T = float(o[lay["time_to_go"].start])
    d = min(m.dt, T)
    T1 = T - d
    a_eo = eo.acceleration(obs[None, :].astype(float))[0]
    a_next = np.clip(a_eo, -m.a_max, m.a_max)
    Phi = np.eye(6)
    Phi[:3, 3:] = d * np.eye(3)
    G = np.concatenate([-0.5 * d * d * np.eye(3), -d * np.eye(3)])  # (eq. 9)
    x_pred, P_pred = Phi @ x + G @ a_next, Phi @ P @ Phi.T
    s_f = np.diag([m.sx] * 3 + [m.sv] * 3)
    B = reference.osa_b_matrix(T1, d, s_f, np.eye(3))  # (eq. 28)
    phi = reference.state_transition(T1)
    gram = reference.gramian(T1, np.eye(3))
    W = phi.T @ s_f @ gram @ s_f @ np.linalg.inv(np.eye(6) + gram @ s_f) @ phi  # (eq. 29)
    S_xx = (P_pred @ W @ P_pred)[:3, :3]
    grad = reference.osa_gradient_fd(x_pred[:3], P_pred[:3, :3], S_xx, np.eye(3), m.sigma, d)
    delta = 0.5 * np.linalg.solve(B, grad)  # (eq. 32)
    got = osa.acceleration(obs[None, :].astype(float))[0] - a_eo
    assert np.abs(P[:3, 3:]).max() > 1e-3  # the cross-covariances take part
    np.testing.assert_allclose(got, delta, rtol=1e-4, atol=1e-6 * np.abs(delta).max())
    assert np.abs(delta).max() > 1e-6
