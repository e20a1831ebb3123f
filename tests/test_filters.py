"""The alternative filters (vision_guidance_env/filters/, ``filter`` config key): each
against an independent covariance-form implementation, the inverse-depth covariance transform
against a Monte Carlo of the filter's own Gaussian, agreement with the paper's EKF where the
problem is near linear, positive definite covariances, the batched env equal to the single env,
and the consistency tooling (chi-square quantiles against mpmath)."""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

import vision_guidance_env  # noqa: F401
from tests.extras import needs_plot
from tests.profiles import examples
from vision_guidance_env.filters import (
    FILTERS,
    InverseDepthFilter,
    InverseDepthPositionVelocityFilter,
    IteratedFilter,
    IteratedPositionVelocityFilter,
    PositionFilter,
    RangeBankFilter,
)
from vision_guidance_env.filters.bank import BANK_SIZE
from vision_guidance_env.filters.idp import anchor_frame, idp6_cartesian, idp_cartesian, recentre6
from vision_guidance_env.filters.iekf import ITERATIONS
from vision_guidance_env.layout import COV6_INDEX, COV_INDEX

RDV, OBS = "VisionGuidance/Rendezvous-v0", "VisionGuidance/ObstacleAvoidance-v0"
MT = "VisionGuidance/MovingTarget-v0"


def _mat(p: tuple) -> np.ndarray:
    """The symmetric matrix of 6 (``COV_INDEX``) or 21 (``COV6_INDEX``) entries."""
    n, index = (3, COV_INDEX) if len(p) == 6 else (6, COV6_INDEX)
    out = np.empty((n, n))
    for (i, j), v in zip(index, p, strict=True):
        out[i, j] = out[j, i] = v
    return out


def _attitude(yaw: float, pitch: float) -> tuple:
    """A camera attitude L_c (rows: the camera axes in the inertial frame), row-major."""
    cy, sy, cp, sp = math.cos(yaw), math.sin(yaw), math.cos(pitch), math.sin(pitch)
    b = np.array([cp * cy, cp * sy, sp])
    y = np.array([-sy, cy, 0.0])
    z = np.cross(b, y)
    return tuple(np.stack([b, y, z]).ravel())


def _project(x: np.ndarray, att: tuple) -> np.ndarray:
    c = np.array(att).reshape(3, 3) @ x
    return np.array([c[1] / c[0], c[2] / c[0]])


def _jacobian(x: np.ndarray, att: tuple) -> np.ndarray:
    """dh/dX of the pinhole projection by central differences (independent of the kernels'
    analytic H = Hbar L_c / Xc)."""
    eps = 1e-6 * max(1.0, float(np.linalg.norm(x)))
    cols = [
        (_project(x + eps * e, att) - _project(x - eps * e, att)) / (2 * eps) for e in np.eye(3)
    ]
    return np.stack(cols, axis=1)


def _kalman(x, P, z, h, H, R):
    """The covariance-form Kalman update with Joseph's form (the textbook, eqs. 12-14)."""
    S = H @ P @ H.T + R
    K = P @ H.T @ np.linalg.inv(S)
    x_new = x + K @ (z - h)
    IKH = np.eye(len(x)) - K @ H
    return x_new, IKH @ P @ IKH.T + K @ R @ K.T


def _random_case(rng: np.random.Generator):
    att = _attitude(rng.uniform(-0.5, 0.5), rng.uniform(-0.4, 0.4))
    boresight = np.array(att[:3])
    truth = boresight * rng.uniform(20.0, 120.0) + rng.normal(0.0, 3.0, 3)
    prior = truth + rng.normal(0.0, 2.0, 3)
    A = rng.normal(size=(3, 3))
    P = 4.0 * np.eye(3) + A @ A.T
    sigma = rng.uniform(0.3, 2.0)
    z = _project(truth, att) + rng.normal(0.0, sigma / (np.array(att[:3]) @ truth), 2)
    return att, prior, P, sigma, z


def test_iterated_ekf_against_a_covariance_form_gauss_newton() -> None:
    """IteratedFilter.update = the textbook iterated EKF (Gauss-Newton with R = sigma^2 /
    Xc_i^2 at each iterate, H by finite differences, Joseph form) to 1e-7."""
    rng = np.random.default_rng(1)
    for _ in range(50):
        att, prior, P, sigma, z = _random_case(rng)
        p6 = tuple(P[i, j] for i, j in COV_INDEX)
        x_new, p_new = IteratedFilter().update(tuple(prior), p6, tuple(z), att, sigma)
        xi = prior.copy()
        for _ in range(ITERATIONS):
            H = _jacobian(xi, att)
            depth = np.array(att[:3]) @ xi
            R = (sigma / depth) ** 2 * np.eye(2)
            h_lin = _project(xi, att) + H @ (prior - xi)  # h(x_i) + H_i (x^- - x_i)
            xi, Pi = _kalman(prior, P, z, h_lin, H, R)
        scale = max(1.0, float(np.abs(prior).max()))
        np.testing.assert_allclose(x_new, xi, rtol=0, atol=1e-7 * scale)
        np.testing.assert_allclose(_mat(p_new), Pi, rtol=1e-6, atol=1e-9)


def test_iterated_6_state_ekf_against_a_covariance_form_gauss_newton() -> None:
    """IteratedPositionVelocityFilter.update = the textbook iterated EKF on [X; V] (H = [dh/dX,
    0] by finite differences, R = sigma^2 / Xc_i^2, Joseph form) to 1e-7; its first iterate
    alone is the 6-state EKF's update."""
    rng = np.random.default_rng(2)
    for _ in range(50):
        att, prior, P3, sigma, z = _random_case(rng)
        A = rng.normal(size=(6, 6))
        P = 0.5 * (A @ A.T) + np.eye(6)
        P[:3, :3] += P3
        x6 = np.concatenate((prior, rng.normal(0.0, 2.0, 3)))
        p21 = tuple(P[i, j] for i, j in COV6_INDEX)
        x_new, p_new = IteratedPositionVelocityFilter(2.0).update(
            tuple(x6), p21, tuple(z), att, sigma
        )
        xi = x6.copy()
        for _ in range(ITERATIONS):
            H = np.hstack((_jacobian(xi[:3], att), np.zeros((2, 3))))
            depth = np.array(att[:3]) @ xi[:3]
            R = (sigma / depth) ** 2 * np.eye(2)
            h_lin = _project(xi[:3], att) + H @ (x6 - xi)
            xi, Pi = _kalman(x6, P, z, h_lin, H, R)
        scale = max(1.0, float(np.abs(x6).max()))
        np.testing.assert_allclose(x_new, xi, rtol=0, atol=1e-7 * scale)
        np.testing.assert_allclose(_mat(p_new), Pi, rtol=1e-6, atol=1e-9)


def _textbook_iekf(prior: np.ndarray, P: np.ndarray, z: np.ndarray, att: tuple, sigma: float):
    """The covariance-form iterated EKF (finite-difference H, R = sigma^2 / Xc_i^2, Joseph)."""
    xi = prior.copy()
    for _ in range(ITERATIONS):
        H = _jacobian(xi, att)
        R = (sigma / (np.array(att[:3]) @ xi)) ** 2 * np.eye(2)
        xi, Pi = _kalman(prior, P, z, _project(xi, att) + H @ (prior - xi), H, R)
    return xi, Pi


def _bank_state(rng: np.random.Generator, att: tuple, centre: np.ndarray) -> tuple:
    """A measured bank (flag 0): components near ``centre``, random PD covariances and
    weights, as the filter stores them."""
    xs = [centre + rng.normal(0.0, 3.0, 3) for _ in range(BANK_SIZE)]
    ps = []
    for _ in range(BANK_SIZE):
        A = rng.normal(size=(3, 3))
        ps.append(2.0 * np.eye(3) + A @ A.T)
    lw = np.log(rng.dirichlet(np.ones(BANK_SIZE)))
    x = (0.0, 0.0, 0.0, *np.concatenate(xs), *lw, 0.0)
    p = (0.0,) * 6 + tuple(P[i, j] for P in ps for i, j in COV_INDEX)
    return tuple(float(v) for v in x), tuple(float(v) for v in p), xs, ps, lw


def test_bank_update_against_a_textbook_gaussian_sum() -> None:
    """RangeBankFilter's measured update = an independent Gaussian sum: each component by the
    covariance-form iterated EKF, its weight times the density of z under N(h(X_k),
    H P_k H^T + sigma^2 / Xc_k^2 I) in image units (H by finite differences), the published
    estimate and covariance the mixture's moments; to 1e-6."""
    rng = np.random.default_rng(3)
    for _ in range(20):
        att, prior, _, sigma, z = _random_case(rng)
        x, p, xs, ps, lw = _bank_state(rng, att, prior)
        new_x, new_p = RangeBankFilter().update(x, p, tuple(z), att, sigma)
        means, covs, logs = [], [], []
        for xk, pk, wk in zip(xs, ps, lw, strict=True):
            H = _jacobian(xk, att)
            S = H @ pk @ H.T + (sigma / (np.array(att[:3]) @ xk)) ** 2 * np.eye(2)
            r = z - _project(xk, att)
            logs.append(wk - 0.5 * r @ np.linalg.solve(S, r) - 0.5 * np.log(np.linalg.det(S)))
            m, c = _textbook_iekf(xk, pk, z, att, sigma)
            means.append(m)
            covs.append(c)
        logs = np.array(logs) - np.max(logs)
        w = np.exp(logs) / np.exp(logs).sum()
        mean = sum(wk * m for wk, m in zip(w, means, strict=True))
        cov = sum(
            wk * (c + np.outer(m - mean, m - mean)) for wk, m, c in zip(w, means, covs, strict=True)
        )
        scale = float(np.abs(prior).max())
        np.testing.assert_allclose(new_x[:3], mean, rtol=0, atol=1e-6 * scale)
        np.testing.assert_allclose(_mat(new_p[:6]), cov, rtol=1e-5, atol=1e-7 * np.abs(cov).max())
        got_w = np.exp(np.array(new_x[3 + 3 * BANK_SIZE : 3 + 4 * BANK_SIZE]))
        np.testing.assert_allclose(got_w, w, rtol=1e-5, atol=1e-9)
        assert got_w.sum() == pytest.approx(1.0, rel=1e-12)


def test_bank_first_measurement_against_the_depth_posterior() -> None:
    """At the first image point the bank's depth along the measured line of sight has the
    mean and std of the exact posterior of the prior on that line, p(t | z) ~ t^2 N(t w;
    X_hat, P) (t^2 from the image noise's density at depth t, std sigma / t), integrated on
    a grid: the mean within 2 %, the std 1.0-1.2x (the components' own depth spread widens
    it: measured 1.05-1.15x); every component starts on the line."""
    rng = np.random.default_rng(4)
    ratios = []
    for _ in range(10):
        att = _attitude(rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3))
        L = np.array(att).reshape(3, 3)
        truth = L[0] * rng.uniform(15.0, 60.0) + rng.normal(0.0, 2.0, 3)
        p0 = 20.0
        prior = truth + rng.normal(0.0, p0, 3)
        z = _project(truth, att)
        bank = RangeBankFilter()
        x, p = bank.initial(tuple(prior), (0.0, 0.0, 0.0), p0)
        new_x, new_p = bank.update(x, p, tuple(z), att, 1e-3)
        w = L.T @ np.array([1.0, z[0], z[1]])
        w /= np.linalg.norm(w)
        t = np.linspace(1e-3, 400.0, 400_001)
        density = t**2 * np.exp(-0.5 * np.sum((t[:, None] * w - prior) ** 2, axis=1) / p0**2)
        mean = np.sum(t * density) / np.sum(density)
        std = np.sqrt(np.sum((t - mean) ** 2 * density) / np.sum(density))
        m = np.array(new_x[:3])
        assert np.linalg.norm(np.cross(m, w)) < 1e-6 * np.linalg.norm(m)  # on the line
        assert m @ w == pytest.approx(mean, rel=0.02)
        ratios.append(np.sqrt(w @ _mat(new_p[:6]) @ w) / std)
        for k in range(BANK_SIZE):
            xk = np.array(new_x[3 + 3 * k : 6 + 3 * k])
            assert np.linalg.norm(np.cross(xk, w)) < 1e-6 * np.linalg.norm(xk)
        assert new_x[-1] == 0.0
    assert 1.0 <= min(ratios) and max(ratios) <= 1.2, ratios


def test_bank_first_measurement_of_a_prior_behind_the_camera_keeps_a_depth_spread() -> None:
    """A prior whose depth on the measured line is behind the camera (t* < 0): the bank still
    spans ``BANK_SPAN`` prior stds of depth from the floor (its depth std over 5 ft), and every
    entry is finite."""
    bank = RangeBankFilter()
    att = _attitude(0.0, 0.0)
    x, p = bank.initial((-80.0, 0.0, 0.0), (0.0, 0.0, 0.0), 20.0)
    new_x, new_p = bank.update(x, p, (0.01, 0.0), att, 1.0)
    assert np.all(np.isfinite(new_x)) and np.all(np.isfinite(new_p))
    assert new_x[0] > 0.0 and np.sqrt(new_p[0]) > 5.0


def test_bank_component_behind_the_camera_is_kept_and_loses_its_weight() -> None:
    """A component behind the camera when the point is measured: its state and covariance are
    kept as they were, its weight falls to ~0 (``BANK_BEHIND``), and the mixture is the
    others'."""
    rng = np.random.default_rng(5)
    att, prior, _, sigma, z = _random_case(rng)
    x, p, xs, ps, lw = _bank_state(rng, att, prior)
    behind = -np.array(att[:3]) * 10.0  # 10 ft behind the camera
    x = (*x[:3], *behind, *x[6:])
    new_x, new_p = RangeBankFilter().update(x, p, tuple(z), att, sigma)
    np.testing.assert_array_equal(new_x[3:6], behind)
    np.testing.assert_array_equal(new_p[6:12], p[6:12])
    weights = np.exp(np.array(new_x[3 + 3 * BANK_SIZE : 3 + 4 * BANK_SIZE]))
    assert weights[0] < 1e-300 and weights.sum() == pytest.approx(1.0)


def _point(anchor: np.ndarray, frame: tuple, si: np.ndarray) -> np.ndarray:
    """X(s) = B + (u0 + alpha v1 + beta v2) / rho (the inverse-depth point, written here
    independently of filters.idp_cartesian)."""
    u0, v1, v2 = np.array(frame[:3]), np.array(frame[3:6]), np.array(frame[6:])
    return anchor + (u0 + si[0] * v1 + si[1] * v2) / si[2]


def test_inverse_depth_update_against_a_covariance_form_ekf_on_its_state() -> None:
    """InverseDepthFilter's tracked update = the textbook EKF on s = (alpha, beta, rho) with
    h(s) the projection of X(s), H = dh/ds by finite differences and R = sigma^2 / Xc_hat^2 I
    (eq. 16): its point X(s') to 1e-6 and its published covariance J P_s' J^T (J by finite
    differences) to 1e-4, whatever frame the update then re-centres on. The image points come
    from truths drawn from the filter's Gaussian."""
    rng = np.random.default_rng(2)
    filt = InverseDepthFilter()
    for _ in range(50):
        att, prior, _, sigma, _ = _random_case(rng)
        anchor = rng.normal(0.0, 2.0, 3)
        frame = anchor_frame(*(prior - anchor))
        rho0 = 1.0 / np.linalg.norm(prior - anchor)
        s = np.array([rng.normal(0, 0.02), rng.normal(0, 0.02), rho0])
        A = np.diag([0.01, 0.01, 0.1 * rho0]) @ rng.normal(size=(3, 3))  # rows scaled
        Ps = A @ A.T + np.diag([1e-4, 1e-4, (0.05 * rho0) ** 2])  # rho's std ~ 0.2 rho
        ps6 = tuple(Ps[i, j] for i, j in COV_INDEX)
        truth = _point(anchor, frame, rng.multivariate_normal(s, Ps))
        depth_true = np.array(att[:3]) @ truth
        z = _project(truth, att) + rng.normal(0.0, sigma / depth_true, 2)
        xc, pc = idp_cartesian(tuple(s), tuple(anchor), frame, ps6)
        new_x, new_p = filt.update(
            (*xc, *s, *anchor, *frame, 0.0), (*pc, *ps6), tuple(z), att, sigma
        )
        eps = 1e-7
        H = np.stack(
            [(_project(_point(anchor, frame, s + eps * e), att)
              - _project(_point(anchor, frame, s - eps * e), att)) / (2 * eps) for e in np.eye(3)],
            axis=1,
        )  # fmt: skip
        depth = np.array(att[:3]) @ _point(anchor, frame, s)
        R = (sigma / depth) ** 2 * np.eye(2)
        s_ref, Ps_ref = _kalman(s, Ps, z, _project(_point(anchor, frame, s), att), H, R)
        # the update's own state is re-centred (alpha = beta = 0, filters.recentre): its point
        # and first-order covariance are the reference's
        assert new_x[3] == 0.0 and new_x[4] == 0.0
        new_frame = new_x[9:18]
        np.testing.assert_allclose(
            _point(np.array(new_x[6:9]), new_frame, np.array(new_x[3:6])),
            _point(anchor, frame, s_ref), rtol=1e-6,
        )  # fmt: skip
        np.testing.assert_allclose(new_x[:3], _point(anchor, frame, s_ref), rtol=1e-6)
        J = np.stack(
            [(_point(anchor, frame, s_ref + 1e-8 * e) - _point(anchor, frame, s_ref - 1e-8 * e))
             / 2e-8 for e in np.eye(3)],
            axis=1,
        )  # fmt: skip
        np.testing.assert_allclose(_mat(new_p[:6]), J @ Ps_ref @ J.T, rtol=1e-4, atol=1e-9)
        assert new_x[18] == 0.0


def test_inverse_depth_covariance_transform_against_monte_carlo() -> None:
    """The published covariance J P_s J^T against the sample covariance of X(s) over 200,000
    draws of s ~ N(s_hat, P_s) at a typical spread (relative range std 5 %): within 3 % (the
    first-order transform's own error at that spread is about 1 %)."""
    rng = np.random.default_rng(3)
    frame = anchor_frame(60.0, 10.0, -5.0)
    u0, v1, v2 = (np.array(frame[i : i + 3]) for i in (0, 3, 6))
    anchor = np.array([-2.0, 1.0, 0.5])
    s = np.array([0.01, -0.02, 1 / 60.0])
    Ps = np.diag([0.02**2, 0.015**2, (0.05 * s[2]) ** 2])
    Ps[0, 2] = Ps[2, 0] = 0.3 * 0.02 * 0.05 * s[2]
    draws = rng.multivariate_normal(s, Ps, size=200_000)
    X = anchor + (u0 + draws[:, :1] * v1 + draws[:, 1:2] * v2) / draws[:, 2:3]
    _, pc = idp_cartesian(tuple(s), tuple(anchor), frame, tuple(Ps[i, j] for i, j in COV_INDEX))
    sample = np.cov(X.T)
    np.testing.assert_allclose(
        _mat(pc),
        sample,
        rtol=0.03,
        atol=0.03 * np.sqrt(np.outer(np.diag(sample), np.diag(sample))).max() * 0.05,
    )


@pytest.mark.parametrize(
    ("env_id", "name"),
    [(RDV, "idp"), (RDV, "iekf"), (RDV, "bank"), (MT, "iekf"), (MT, "idp")],
)
def test_near_linear_problem_gives_the_ekf_estimate(env_id: str, name: str) -> None:
    """Negligible noise (sigma = 1e-3) and a tight prior (p0_std = 0.01 ft; the moving
    target's v0_std = 0.01 ft/s): the filter's estimates stay within 1e-3 ft (and ft/s) of the
    EKF's over a whole episode (the same EO actions in both); the moving target's idp within
    3e-3 (it starts from the first image point and the prior's position block, P_XV^- dropped:
    on seed 4 the gap is 2.1e-3 ft while both are 0.026-0.028 ft from the truth)."""
    from policies import make_policy

    kw: dict = {"sigma": 1e-3, "p0_std": 0.01, "scenario": "random"}
    if env_id == MT:
        kw["v0_std"] = 0.01
    a, b = gym.make(env_id, **kw), gym.make(env_id, filter=name, **kw)
    eo = make_policy("eo", a)
    oa, _ = a.reset(seed=4)
    b.reset(seed=4)
    worst, done = 0.0, False
    while not done:
        action = eo.predict(oa)[0]
        oa, _, done, _, _ = a.step(action)
        b.step(action)
        gap = a.unwrapped.truth().estimates - b.unwrapped.truth().estimates
        worst = max(worst, float(np.abs(gap).max()))
    assert worst < (3e-3 if (env_id, name) == (MT, "idp") else 1e-3)


@settings(max_examples=examples(60))
@example(seed=3, name="idp", sigma=10.0, camera="gimbal", env_id=RDV)  # a frame drift once
@example(seed=2233, name="idp", sigma=1.0, camera="inertial", env_id=OBS)  # a clipped variance
@given(
    seed=st.integers(0, 10_000),
    name=st.sampled_from(["idp", "iekf", "bank"]),
    sigma=st.sampled_from([1e-3, 0.1, 1.0, 10.0]),
    camera=st.sampled_from(["inertial", "gimbal", "los0", "velocity"]),
    env_id=st.sampled_from([RDV, OBS, MT]),
)
def test_covariances_stay_symmetric_positive_definite(
    seed: int, name: str, sigma: float, camera: str, env_id: str
) -> None:
    """Random episodes (random actions): every published covariance has a Cholesky factor in
    float64 and in float32 (the observation), and the estimates are finite (the moving
    target: its 6-state filters)."""
    if env_id == MT and name == "bank":
        name = "iekf"  # the moving target's 6-state filters: the EKF, iekf and idp
    env = gym.make(env_id, filter=name, sigma=sigma, camera=camera, scenario="random")
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    lay = env.unwrapped.mission.layout
    for _ in range(60):
        obs, _, terminated, truncated, _ = env.step(env.action_space.sample())
        t = env.unwrapped.truth()
        assert np.all(np.isfinite(t.estimates))
        for det, cov in zip(t.detected, t.covariances, strict=True):
            if det:
                np.linalg.cholesky(cov)
        for field in [k for k in lay.slices if k.endswith("covariance")]:
            p = tuple(obs[lay.slices[field]].astype(np.float64))
            if any(p):
                np.linalg.cholesky(_mat(p).astype(np.float32))
        if terminated or truncated:
            break


@pytest.mark.parametrize(
    ("env_id", "name"),
    [(RDV, f) for f in ("idp", "iekf")]
    + [pytest.param(RDV, "bank", marks=pytest.mark.slow)]
    + [(OBS, f) for f in ("idp", "iekf", "bank")]
    + [(MT, "iekf"), (MT, "idp")],
)
def test_batched_env_equals_single_envs(env_id: str, name: str) -> None:
    """The batched env's episodes are the single envs' of the same seeds: with the inertial
    camera bit for bit, NEES metrics included; with the gimbal camera bit for bit in cost and
    miss, the NEES to 1e-9 where the filter holds (its float64 state differs from the single
    env's in the last bits there, as the EKF's does: the camera attitude's numpy arithmetic on
    one axis and on a batch; the float32 observation, and so every action, is the same; the
    moving target's idp to 1e-3: under EO its covariance is ill-conditioned, and the NEES,
    e^T P^-1 e, magnifies those bits to 8e-5 in one run)."""
    from train.evaluate import evaluate

    for camera in ("inertial", "gimbal"):
        kw = {"filter": name, "scenario": "random", "camera": camera, "diagnostics": True}
        a = evaluate(env_id, ["eo", "osa"], 12, 3, kw, vectorized=True)
        b = evaluate(env_id, ["eo", "osa"], 12, 3, kw, vectorized=False)
        for x, y in zip(a, b, strict=True):
            for ex, ey in zip(x.episodes, y.episodes, strict=True):
                assert (ex["cost"], ex["miss_distance"]) == (ey["cost"], ey["miss_distance"])
                if camera == "inertial":
                    assert (ex["nees_time_avg"], ex["nees_in_band"]) == (
                        ey["nees_time_avg"], ey["nees_in_band"]
                    )  # fmt: skip
                elif ey["nees_time_avg"] < 1e3:
                    rel = 1e-3 if (env_id, name) == (MT, "idp") else 1e-9
                    assert ex["nees_time_avg"] == pytest.approx(ey["nees_time_avg"], rel=rel)


def test_filter_key_is_validated_and_the_ekf_is_the_default() -> None:
    assert isinstance(gym.make(RDV).unwrapped.mission.filter, PositionFilter)
    assert type(gym.make(RDV).unwrapped.mission.filter) is FILTERS[3]["ekf"]
    with pytest.raises(
        ValueError, match="config 'filter' must be one of \\['ekf', 'idp', 'iekf', 'bank'\\]"
    ):
        gym.make(RDV, filter="ukf")
    with pytest.raises(
        ValueError, match="must be one of \\['ekf', 'iekf', 'idp'\\] for the moving_target"
    ):
        gym.make(MT, filter="bank")
    assert type(gym.make(MT, filter="iekf").unwrapped.mission.filter) is FILTERS[6]["iekf"]
    assert type(gym.make(MT, filter="idp").unwrapped.mission.filter) is FILTERS[6]["idp"]
    with pytest.raises(ValueError, match="'process_noise' must be 0 with filter 'idp'.*got 0.01"):
        gym.make(MT, filter="idp", process_noise=0.01)
    with pytest.raises(ValueError, match="config 'filter'"):
        gym.make_vec(RDV, num_envs=2, vectorization_mode="vector_entry_point", filter=3)


def test_the_first_measurement_initialises_the_inverse_depth_state() -> None:
    """Before its first measurement an idp point publishes the prior (X_hat_0, p0^2 I, as the
    EKF); the first image point sets the anchor at the vehicle and u0 along the measured line
    of sight, with alpha = beta = 0."""
    a, b = gym.make(RDV, scenario="random"), gym.make(RDV, scenario="random", filter="idp")
    oa, _ = a.reset(seed=9)
    ob, _ = b.reset(seed=9)
    np.testing.assert_array_equal(oa, ob)  # the prior, published the same
    ob, *_ = b.step(np.zeros(3, dtype=np.float32))
    state = b.unwrapped._est[0]
    assert state[18] == 0.0 and state[3] == 0.0 and state[4] == 0.0
    z = b.unwrapped.truth().image_points[0]
    los = np.array([1.0, z[0], z[1]])
    np.testing.assert_allclose(state[9:12], los / np.linalg.norm(los), atol=1e-12)  # inertial L_c
    anchor = np.array(state[6:9])
    assert np.linalg.norm(anchor) == 0.0  # the vehicle at the measurement


def test_chi_square_quantiles_against_mpmath() -> None:
    """consistency.chi2_quantile (Wilson-Hilferty) against mpmath's exact quantile to 1e-3
    from 30 degrees of freedom on, and metrics.NEES_BAND_3 exact to 1e-9."""
    import mpmath

    from train.consistency import average_nees_band, chi2_quantile
    from train.metrics import NEES_BAND_3

    def exact(p: float, k: float) -> float:
        def cdf(x: float) -> mpmath.mpf:
            return mpmath.gammainc(k / 2, 0, x / 2, regularized=True) - p

        return float(mpmath.re(mpmath.findroot(cdf, (1e-6, 10.0 * k + 40.0), solver="bisect")))

    for k in (30, 300, 3000, 30000):
        for p in (0.025, 0.975):
            assert chi2_quantile(p, k) == pytest.approx(exact(p, k), rel=1e-3)
    assert NEES_BAND_3[0] == pytest.approx(exact(0.025, 3), rel=1e-9)
    assert NEES_BAND_3[1] == pytest.approx(exact(0.975, 3), rel=1e-9)
    lo, hi = average_nees_band(1000)
    assert lo < 3.0 < hi and hi - lo == pytest.approx(2 * 1.96 * math.sqrt(6 / 1000), rel=0.02)


def test_consistency_study_rows_and_the_ekf_inconsistency() -> None:
    """A small consistency run: rows for every cell, and on the random rendezvous the paper's
    EKF has its average NEES outside the band at most steps while the inverse-depth filter has
    it inside at most (the study's finding at 1000 runs, checked here at 100)."""
    from train.consistency import average_nees_band, nees_trace

    out = {}
    for name in ("ekf", "idp"):
        _, t, mean, count = nees_trace(RDV, "eo", {"scenario": "random", "filter": name}, 100, 0)
        bands = np.array([average_nees_band(int(c)) for c in count])
        out[name] = float(np.mean((mean >= bands[:, 0]) & (mean <= bands[:, 1])))
        assert len(t) == 200 and np.all(count == 100)
    assert out["ekf"] < 0.1 and out["idp"] > 0.8


def test_recentre_keeps_the_point_and_its_covariance() -> None:
    """filters.recentre turns the frame onto the bearing (alpha = beta = 0, u0 along it) and
    leaves the published X and J P_s J^T unchanged (to 1e-12 and 1e-9), for bearings up to 60
    degrees off u0."""
    from vision_guidance_env.filters.idp import recentre

    rng = np.random.default_rng(5)
    for _ in range(200):
        frame = anchor_frame(*rng.normal(size=3))
        s = np.array([*rng.uniform(-1.5, 1.5, 2), rng.uniform(0.002, 0.5)])
        A = rng.normal(size=(3, 3)) * np.array([[0.02], [0.02], [0.2 * s[2]]])
        ps = tuple((A @ A.T + 1e-6 * np.eye(3))[i, j] for i, j in COV_INDEX)
        anchor = tuple(rng.normal(size=3))
        x0, p0 = idp_cartesian(tuple(s), anchor, frame, ps)
        s1, frame1, ps1 = recentre(tuple(s), frame, ps)
        assert s1[0] == 0.0 and s1[1] == 0.0
        x1, p1 = idp_cartesian(s1, anchor, frame1, ps1)
        np.testing.assert_allclose(x1, x0, rtol=1e-12, atol=1e-12 * np.abs(x0).max())
        np.testing.assert_allclose(_mat(p1), _mat(p0), rtol=1e-9, atol=1e-12 * np.abs(p0).max())
        np.linalg.cholesky(_mat(ps1))


def test_first_measurement_bearing_covariance_against_monte_carlo() -> None:
    """The first measurement's bearing covariance (sigma rho)^2 (I - w w^T) against the
    spread of the measured line of sight's (alpha, beta) over 100,000 noisy image points of
    one point 40 ft away, 35 deg off the boresight (l = 1.22): both variances to 3 %."""
    att = _attitude(0.3, -0.2)
    L = np.array(att).reshape(3, 3)
    direction = L.T @ np.array([1.0, 0.55, -0.42])
    point = 40.0 * direction / np.linalg.norm(direction)
    sigma = 1.0
    z0 = _project(point, att)
    depth = L[0] @ point
    filt = InverseDepthFilter()
    x, p = filt.initial(tuple(point), (10.0, 0.0, 0.0), 5.0)  # the prior at the point
    new_x, new_p = filt.update(x, p, tuple(z0), att, sigma)
    frame = new_x[9:18]
    u0, v1, v2 = np.array(frame[:3]), np.array(frame[3:6]), np.array(frame[6:])
    rng = np.random.default_rng(6)
    zs = z0 + rng.normal(0.0, sigma / depth, (100_000, 2))
    rays = (L.T @ np.stack([np.ones(len(zs)), zs[:, 0], zs[:, 1]])).T
    ab = np.stack([rays @ v1, rays @ v2], axis=1) / (rays @ u0)[:, None]
    np.testing.assert_allclose(_mat(new_p[6:])[:2, :2], np.cov(ab.T), rtol=0.03, atol=1e-9)
    assert new_x[5] == pytest.approx(1.0 / 40.0, rel=1e-12)  # the prior's depth on the ray
    # its variance: the prior's along the ray (5 ft) as an inverse depth, 5^2 / 40^4
    assert _mat(new_p[6:])[2, 2] == pytest.approx(25.0 / 40.0**4, rel=1e-9)


def test_inverse_depth_floor_at_a_point_beyond_infinity() -> None:
    """An image point that says "farther than infinity" (on the anchor's own bearing, seen
    from 5 ft aside of the anchor, with the depth barely known) floors rho at RHO_MIN; the
    point is then published at 1000 ft (RHO_PUBLISHED), its covariance positive definite."""
    from vision_guidance_env.filters.idp import RHO_MIN, RHO_PUBLISHED

    filt = InverseDepthFilter()
    att = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)  # looking along X
    frame = anchor_frame(1.0, 0.25, 0.0)
    anchor = (0.0, -5.0, 0.0)
    s = (0.0, 0.0, math.hypot(1.0, 0.25) / 20.0)  # X = (18.8, -0.3, 0): 20 ft from the anchor
    ps = (1e-8, 1e-8, 4e-3, 0.0, 0.0, 0.0)
    xc, pc = idp_cartesian(s, anchor, frame, ps)
    new_x, new_p = filt.update((*xc, *s, *anchor, *frame, 0.0), (*pc, *ps), (0.3, 0.0), att, 1e-3)
    assert new_x[5] == pytest.approx(RHO_MIN, rel=1e-9)
    assert np.linalg.norm(np.array(new_x[:3]) - anchor) == pytest.approx(
        1.0 / RHO_PUBLISHED, rel=1e-6
    )
    np.linalg.cholesky(_mat(new_p[:6]))


@pytest.mark.slow
@needs_plot
def test_the_consistency_command_writes_every_missions_filters(tmp_path) -> None:
    """``vision-guidance consistency``: a row per mission x scenario x its filters x law (the
    moving target: its three 6-state filters) and the four files."""
    import csv

    from tests.cli_runner import run_cli
    from train import consistency

    out = tmp_path / "c"
    done = run_cli("consistency", "--episodes", "2", "--out", str(out), cwd=tmp_path, timeout=300)
    assert done.returncode == 0, done.stderr
    rows = list(csv.DictReader((out / "consistency.csv").open()))
    cells = {(r["env_id"], r["filter"]) for r in rows}
    assert cells == {(e, f) for e in (RDV, OBS) for f in ("ekf", "idp", "iekf", "bank")} | {
        (MT, "ekf"), (MT, "idp"), (MT, "iekf"),
    }  # fmt: skip
    assert len(rows) == len(cells) * len(consistency.SCENARIOS) * len(consistency.POLICIES)
    assert (out / "consistency.png").stat().st_size > 10_000
    text = (out / "consistency.md").read_text()
    assert "| MovingTarget-v0 | random | iekf | osa |" in text
    assert "| MovingTarget-v0 | random | idp | osa |" in text


def _moving_point(anchor: np.ndarray, frame: tuple, tau: float, si: np.ndarray) -> np.ndarray:
    """[X; V_t](s) of the moving point's inverse-depth state s = (alpha, beta, rho, w): X = B +
    (u0 + alpha v1 + beta v2 + tau w) / rho, V_t = w / rho (written here independently of
    filters.idp6_cartesian)."""
    u0, v1, v2 = np.array(frame[:3]), np.array(frame[3:6]), np.array(frame[6:])
    w = si[3:6]
    return np.concatenate([anchor + (u0 + si[0] * v1 + si[1] * v2 + tau * w) / si[2], w / si[2]])


def _moving_case(rng: np.random.Generator) -> tuple:
    """A moving point's state: the anchor, frame, tau, s and P_s (rho's std 5-20 %)."""
    att = _attitude(rng.uniform(-0.5, 0.5), rng.uniform(-0.4, 0.4))
    anchor = rng.normal(0.0, 5.0, 3)
    frame = anchor_frame(*(np.array(att[:3]) * 80.0 + rng.normal(0.0, 5.0, 3)))
    rho0 = 1.0 / rng.uniform(40.0, 120.0)
    s = np.array([rng.normal(0, 0.02), rng.normal(0, 0.02), rho0, *rng.normal(0, 2.0, 3) * rho0])
    A = np.diag([0.01, 0.01, 0.1 * rho0, rho0, rho0, rho0]) @ rng.normal(size=(6, 6))
    Ps = A @ A.T + np.diag([1e-4, 1e-4, (0.05 * rho0) ** 2, *[(0.5 * rho0) ** 2] * 3])
    return att, anchor, frame, float(rng.uniform(0.5, 5.0)), s, Ps


def test_moving_inverse_depth_update_against_a_covariance_form_ekf_on_its_state() -> None:
    """The moving target's idp update = the textbook EKF on s = (alpha, beta, rho, w) with
    h(s) the projection of X(s), H = dh/ds by finite differences and R = sigma^2 / Xc_hat^2 I
    (eq. 16): its [X; V] to 1e-6 and its published covariance J P_s' J^T (J by finite
    differences) to 1e-4, after the frame is re-centred. Image points from truths drawn from
    the filter's Gaussian."""
    rng = np.random.default_rng(12)
    filt = InverseDepthPositionVelocityFilter(2.0)
    for _ in range(50):
        att, anchor, frame, tau, s, Ps = _moving_case(rng)
        sigma = rng.uniform(0.3, 2.0)
        w_off = rng.normal(0.0, 10.0, 3)  # W = -V_v [ft/s]
        ps = tuple(Ps[i, j] for i, j in COV6_INDEX)
        truth = _moving_point(anchor, frame, tau, rng.multivariate_normal(s, Ps))[:3]
        z = _project(truth, att) + rng.normal(0.0, sigma / (np.array(att[:3]) @ truth), 2)
        xc, pc = idp6_cartesian(tuple(s), tuple(anchor), tuple(w_off), tau, frame, ps)
        state = (*xc, *s, *anchor, *w_off, tau, *frame, 0.0)
        new_x, new_p = filt.update(state, (*pc, *ps), tuple(z), att, sigma)

        def h(si: np.ndarray, anchor=anchor, frame=frame, tau=tau, att=att) -> np.ndarray:
            return _project(_moving_point(anchor, frame, tau, si)[:3], att)

        eps = 1e-7
        H = np.stack([(h(s + eps * e) - h(s - eps * e)) / (2 * eps) for e in np.eye(6)], axis=1)
        depth = np.array(att[:3]) @ _moving_point(anchor, frame, tau, s)[:3]
        s_ref, Ps_ref = _kalman(s, Ps, z, h(s), H, (sigma / depth) ** 2 * np.eye(2))
        ref = _moving_point(anchor, frame, tau, s_ref) + np.concatenate([np.zeros(3), w_off])
        assert new_x[6] == 0.0 and new_x[7] == 0.0  # re-centred
        np.testing.assert_allclose(new_x[:6], ref, rtol=1e-6, atol=1e-8)
        J = np.stack(
            [(_moving_point(anchor, frame, tau, s_ref + 1e-9 * e)
              - _moving_point(anchor, frame, tau, s_ref - 1e-9 * e)) / 2e-9 for e in np.eye(6)],
            axis=1,
        )  # fmt: skip
        np.testing.assert_allclose(_mat(new_p[:21]), J @ Ps_ref @ J.T, rtol=1e-4, atol=1e-8)
        assert new_x[28] == 0.0 and new_x[12:19] == state[12:19]  # anchor, W, tau kept


def test_moving_inverse_depth_transform_against_monte_carlo() -> None:
    """idp6_cartesian's covariance against the sample covariance of [X; V](s) over 200,000
    draws of s ~ N(s_hat, P_s) at rho's relative std 5 % (and w's 20 %): every entry within
    4 % of sqrt(P_ii P_jj) (the first-order transform's own error there is about 1 %)."""
    rng = np.random.default_rng(13)
    frame = anchor_frame(60.0, 10.0, -5.0)
    anchor, tau, rho = np.array([-2.0, 1.0, 0.5]), 3.0, 1 / 60.0
    s = np.array([0.01, -0.02, rho, 2.0 * rho, -1.0 * rho, 0.5 * rho])
    Ps = np.diag([0.02**2, 0.015**2, (0.05 * rho) ** 2, *[(0.2 * rho) ** 2] * 3])
    Ps[0, 2] = Ps[2, 0] = 0.3 * 0.02 * 0.05 * rho
    Ps[2, 3] = Ps[3, 2] = 0.2 * 0.05 * 0.2 * rho * rho
    draws = rng.multivariate_normal(s, Ps, size=200_000)
    u0, v1, v2 = (np.array(frame[i : i + 3]) for i in (0, 3, 6))
    w = draws[:, 3:6]
    X = anchor + (u0 + draws[:, :1] * v1 + draws[:, 1:2] * v2 + tau * w) / draws[:, 2:3]
    V = w / draws[:, 2:3]
    sample = np.cov(np.hstack([X, V]).T)
    _, pc = idp6_cartesian(
        tuple(s), tuple(anchor), (0.0, 0.0, 0.0), tau, frame,
        tuple(Ps[i, j] for i, j in COV6_INDEX),
    )  # fmt: skip
    scale = np.sqrt(np.outer(np.diag(sample), np.diag(sample)))  # sqrt(P_ii P_jj)
    assert np.all(np.abs(_mat(pc) - sample) < 0.04 * scale)


def test_recentre6_keeps_the_point_its_velocity_and_covariance() -> None:
    """filters.recentre6 turns the frame onto the bearing (alpha = beta = 0) and leaves the
    published [X; V] and J P_s J^T unchanged (1e-12, 1e-9), bearings up to 60 deg off u0."""
    rng = np.random.default_rng(14)
    for _ in range(200):
        _, anchor, frame, tau, s, Ps = _moving_case(rng)
        s[:2] = rng.uniform(-1.5, 1.5, 2)
        ps = tuple(Ps[i, j] for i, j in COV6_INDEX)
        w_off = tuple(rng.normal(size=3))
        x0, p0 = idp6_cartesian(tuple(s), tuple(anchor), w_off, tau, frame, ps)
        s1, frame1, ps1 = recentre6(tuple(s), frame, ps)
        assert s1[0] == 0.0 and s1[1] == 0.0
        x1, p1 = idp6_cartesian(s1, tuple(anchor), w_off, tau, frame1, ps1)
        np.testing.assert_allclose(x1, x0, rtol=1e-12, atol=1e-12 * np.abs(x0).max())
        np.testing.assert_allclose(_mat(p1), _mat(p0), rtol=1e-9, atol=1e-12 * np.abs(p0).max())
        np.linalg.cholesky(_mat(ps1))


def test_the_moving_inverse_depth_filter_publishes_the_ekfs_prior_until_it_measures() -> None:
    """Before the first measurement the idp target publishes the EKF's prior; the first image
    point anchors it at the vehicle (B = 0, tau = 0, u0 along the measured line of sight), w
    = rho V_t^- = 0."""
    kw = {"scenario": "random"}
    a, b = gym.make(MT, **kw), gym.make(MT, filter="idp", **kw)
    oa, _ = a.reset(seed=9)
    ob, _ = b.reset(seed=9)
    np.testing.assert_array_equal(oa, ob)
    b.step(np.zeros(3, dtype=np.float32))
    x = b.unwrapped._est[0]
    assert x[28] == 0.0 and x[6] == x[7] == 0.0 and x[9:12] == (0.0, 0.0, 0.0)
    assert x[12:15] == (0.0, 0.0, 0.0) and x[18] == 0.0
    z = b.unwrapped.truth().image_points[0]
    los = np.array([1.0, z[0], z[1]])
    np.testing.assert_allclose(x[19:22], los / np.linalg.norm(los), atol=1e-12)


def test_the_moving_inverse_depth_filter_is_consistent_under_osa() -> None:
    """The consistency test on the moving target's random scenario under OSA, 100 runs: the
    EKF's average NEES is outside the band at nearly every step, idp's inside at most (200 of
    200 steps at 1000 runs, README)."""
    from train.consistency import average_nees_band, nees_trace

    out = {}
    for name in ("ekf", "idp"):
        _, _, mean, count = nees_trace(MT, "osa", {"scenario": "random", "filter": name}, 100, 0)
        bands = np.array([average_nees_band(int(c)) for c in count])
        out[name] = float(np.mean((mean >= bands[:, 0]) & (mean <= bands[:, 1])))
    assert out["ekf"] < 0.1 and out["idp"] > 0.8, out


def test_the_moving_inverse_depth_prediction_keeps_s_and_moves_the_published_gaussian() -> None:
    """The prediction keeps s and P_s, moves tau by d, W by -a d and the anchor as a
    stationary point (eq. 10); its published [X; V] and P (the EKF's prediction of them) are
    the transform of the propagated state (Jacobian at tau + d = Phi times that at tau)."""
    from vision_guidance_env.dynamics import propagate_relative_components

    rng = np.random.default_rng(15)
    filt = InverseDepthPositionVelocityFilter(2.0)
    for _ in range(20):
        _, anchor, frame, tau, s, Ps = _moving_case(rng)
        w_off = tuple(rng.normal(0.0, 10.0, 3))
        ps = tuple(Ps[i, j] for i, j in COV6_INDEX)
        xc, pc = idp6_cartesian(tuple(s), tuple(anchor), w_off, tau, frame, ps)
        x = (*xc, *s, *anchor, *w_off, tau, *frame, 0.0)
        vel = tuple(-v for v in w_off)  # V_v, as in the env: W = -V_v
        acc, d = tuple(rng.normal(0, 5, 3)), 0.1
        nx, npc = filt.predict(x, (*pc, *ps), vel, acc, d)
        assert nx[6:12] == x[6:12] and npc[21:] == ps and nx[19:] == x[19:]
        assert nx[18] == pytest.approx(tau + d, abs=1e-15)
        np.testing.assert_allclose(nx[15:18], np.array(w_off) - np.array(acc) * d, rtol=1e-15)
        b = propagate_relative_components(tuple(anchor), vel, acc, d)
        np.testing.assert_allclose(nx[12:15], b, rtol=1e-15)
        ref_x, ref_p = idp6_cartesian(tuple(s), tuple(b), tuple(nx[15:18]), nx[18], frame, ps)
        np.testing.assert_allclose(nx[:6], ref_x, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(_mat(npc[:21]), _mat(ref_p), rtol=1e-10, atol=1e-14)


def test_the_moving_first_measurement_covariance_is_the_first_order_one() -> None:
    """The first measurement with a nonzero V_t^- (not reached in the missions, where it is 0
    then): w = rho V_t^-, cov(w) = rho^2 P_VV^- + V_t V_t^T var(rho), cov(rho, w) = V_t
    var(rho), P_s positive definite."""
    filt = InverseDepthPositionVelocityFilter(2.0)
    att = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
    x_pub, p_pub = filt.initial((80.0, 5.0, -3.0), (-10.0, 0.0, 0.0), 20.0)
    x0 = list(filt.initial((80.0, 5.0, -3.0), (-10.0, 0.0, 0.0), 20.0)[0])
    x0[15:18] = (0.0, 0.0, 0.0)  # W = 0 while V^- = 10 ft/s: V_t^- = (10, 0, 0)
    new_x, new_p = filt.update(tuple(x0), p_pub, (0.06, -0.04), att, 1.0)
    rho, vt = new_x[8], np.array([10.0, 0.0, 0.0])
    P = _mat(new_p[21:])
    np.testing.assert_allclose(new_x[9:12], rho * vt, rtol=1e-12)
    expected = rho**2 * 4.0 * np.eye(3) + np.outer(vt, vt) * P[2, 2]
    np.testing.assert_allclose(P[3:, 3:], expected, rtol=1e-12)
    np.testing.assert_allclose(P[2, 3:], vt * P[2, 2], rtol=1e-12)
    np.linalg.cholesky(P)


def test_the_moving_inverse_depth_floor() -> None:
    """An image point that pulls the depth beyond 1000 ft floors rho at RHO_MIN_MOVING (to
    the re-centring's factor), the published covariance positive definite."""
    from vision_guidance_env.filters.idp import RHO_MIN_MOVING, anchor_frame

    filt = InverseDepthPositionVelocityFilter(2.0)
    att = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)  # looking along X
    frame = anchor_frame(1.0, 0.25, 0.0)
    anchor = (0.0, -5.0, 0.0)
    s = (0.0, 0.0, math.hypot(1.0, 0.25) / 20.0, 0.0, 0.0, 0.0)  # 20 ft from the anchor
    ps = (1e-8, 1e-8, 4e-3, 1e-8, 1e-8, 1e-8) + (0.0,) * 15
    xc, pc = idp6_cartesian(s, anchor, (0.0, 0.0, 0.0), 0.0, frame, ps)
    x = (*xc, *s, *anchor, 0.0, 0.0, 0.0, 0.0, *frame, 0.0)
    new_x, new_p = filt.update(x, (*pc, *ps), (0.3, 0.0), att, 1e-3)
    assert new_x[8] == pytest.approx(RHO_MIN_MOVING, rel=1e-2) and new_x[8] <= RHO_MIN_MOVING
    np.linalg.cholesky(_mat(new_p[:21]))


# --------------------------------------------------------------------------------------------
# the condition bound of the alternative filters (filters.condition_floor)
# --------------------------------------------------------------------------------------------
def _sym(p: tuple) -> np.ndarray:
    """The 3 x 3 matrix of 6 entries (COV_INDEX)."""
    P = np.zeros((3, 3))
    for v, (i, j) in zip(p, COV_INDEX, strict=True):
        P[i, j] = P[j, i] = float(v)
    return P


def _cond_mp(p: tuple) -> float:
    """cond(P) of the 6 entries (COV_INDEX) in 50-digit arithmetic."""
    import mpmath as mp

    mp.mp.dps = 50
    a, d, f, b, c, e = p
    ev = mp.eigsy(mp.matrix([[a, b, c], [b, d, e], [c, e, f]]))[0]
    assert min(ev) > 0
    return float(max(ev) / min(ev))


def test_condition_floor_bounds_the_condition_and_leaves_a_moderate_p_unchanged() -> None:
    """Covariances of condition 1e3-1e16: after ``condition_floor`` the condition is at most
    ``CONDITION_BOUND`` (50-digit eigenvalues of the float64 result, to a relative 1e-4: the
    rounding of the added eps); those below CONDITION_BOUND / 100 come back bit for bit; floats
    and arrays give the same bits."""
    from vision_guidance_env.filters import CONDITION_BOUND, condition_floor

    rng = np.random.default_rng(5)
    cases = []
    for exponent in np.linspace(3.0, 16.0, 27):
        Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        lam = np.array([1.0, 10.0 ** (exponent * rng.uniform()), 10.0**exponent])
        P = (Q * lam * 10.0 ** rng.uniform(-4.0, 6.0)) @ Q.T
        cases.append(tuple(float(P[i, j]) for i, j in COV_INDEX))
    acted = 0
    for p in cases:
        before = np.linalg.cond(_sym(p))
        out = condition_floor(p)
        after = _cond_mp(out)
        assert after <= CONDITION_BOUND * (1.0 + 1e-4), (before, after)
        if before < CONDITION_BOUND / 100.0:
            assert out == p
        acted += out != p
        if before > 10.0 * CONDITION_BOUND:
            assert after > CONDITION_BOUND / 10.0  # a floor, not a reset to the identity
    assert acted >= 8
    arrays = condition_floor(tuple(np.array([p[k] for p in cases]) for k in range(6)))
    for k in range(6):
        np.testing.assert_array_equal(arrays[k], [condition_floor(p)[k] for p in cases])


@pytest.mark.parametrize(
    ("env_id", "config", "seed", "steps", "before"),
    [
        (  # the obstacle mission's iterated EKF: condition 3.3e12 at step 322 before the floor
            OBS,
            {"dt": 0.19487161663305896, "sigma": 1e-4, "min_depth": 0.026018904413236784,
             "a_max": 0.04435607119200036, "sx": 5.583375890018992e-06,
             "sv": 3.0270919475966247, "p0_std": 11.952286093331985, "u": 83.8506376197967,
             "d_min": 37.834697042972806, "safety_weight": 358.4418005084104,
             "sx_ap": 1000000.0, "sv_ap": 46.173750349302196, "scenario": "random",
             "filter": "iekf"},
            2086618954, 330, 3.3e12,
        ),
        (  # the moving target's iterated EKF, v0_std = 0 with process noise: 1.9e15 before
            MT,
            {"dt": 0.5993700569726815, "sigma": 1e-4, "min_depth": 0.001,
             "a_max": 231.23171388245882, "sx": 5.773585979479617e-06, "sv": 0.0,
             "p0_std": 0.22287267400803715, "t_f": 299.68502848634074, "v0_std": 0.0,
             "process_noise": 0.1, "camera": "velocity", "fov_deg": 48.27833771227614,
             "initial_velocity": [10.0, 0.0, 0.0],
             "target_velocity": [3.0357660241986224, 61.183794964328285, 31.370762518955132],
             "filter": "iekf"},
            1154067710, 75, 1.9e15,
        ),
    ],
)  # fmt: skip
def test_alternative_filters_keep_the_condition_bound_where_they_passed_it(
    env_id: str, config: dict, seed: int, steps: int, before: float
) -> None:
    """Runs (found by a fuzz over the valid ranges) where the position covariance passed the
    documented bound of 1e11 (to ``before``): now at most ``CONDITION_BOUND`` (to 1e-4, the
    eigenvalues' rounding), positive definite, and the floor did act."""
    from policies import make_policy
    from vision_guidance_env.filters import CONDITION_BOUND

    env = gym.make(env_id, **config)
    pol = make_policy("osa" if env_id == OBS else "eo", env)
    obs, _ = env.reset(seed=seed)
    worst = 0.0
    for _ in range(steps):
        obs, _, terminated, truncated, _ = env.step(pol.predict(obs)[0])
        t = env.unwrapped.truth()
        for P, seen in zip(t.covariances, t.detected, strict=True):
            if seen:
                ev = np.linalg.eigvalsh(P[:3, :3])
                assert ev[0] > 0.0
                worst = max(worst, ev[-1] / ev[0])
        if terminated or truncated:  # the next episode of the stream, as the fuzz ran it
            obs, _ = env.reset()
    assert CONDITION_BOUND / 10.0 < worst <= CONDITION_BOUND * (1.0 + 1e-4)


@pytest.mark.parametrize(("env_id", "camera"), [(RDV, "gimbal"), (OBS, "inertial")])
def test_the_compiled_bank_is_its_reference_form_bit_for_bit(env_id: str, camera: str) -> None:
    """Every update and prediction of EO's episodes with the bank (first measurements and
    tracked updates, components behind the camera among them on the obstacle mission): the
    compiled form (``RangeBankFilter.update`` / ``predict``) gives the float form's
    (``update_reference`` / ``predict_reference``) numbers exactly, one point at a time and
    as the rows of one batch."""
    from policies import make_policy

    bank = RangeBankFilter()
    updates: list[tuple] = []
    predictions: list[tuple] = []
    compiled_update, compiled_predict = RangeBankFilter.update, RangeBankFilter.predict

    def spy_update(self: RangeBankFilter, *args: Any) -> tuple:
        updates.append(args)
        return compiled_update(self, *args)

    def spy_predict(self: RangeBankFilter, *args: Any) -> tuple:
        predictions.append(args)
        return compiled_predict(self, *args)

    env = gym.make(env_id, filter="bank", scenario="random", camera=camera)
    eo = make_policy("eo", env)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(RangeBankFilter, "update", spy_update)
        mp.setattr(RangeBankFilter, "predict", spy_predict)
        for seed in range(2):
            obs, _ = env.reset(seed=seed)
            done = False
            while not done:
                obs, _, terminated, truncated, _ = env.step(eo.predict(obs)[0])
                done = terminated or truncated
    assert sum(args[0][-1] > 0.0 for args in updates) >= 2  # first measurements among them
    for args in updates:
        assert bank.update(*args) == bank.update_reference(*args)
    for args in predictions[::10]:
        assert bank.predict(*args) == bank.predict_reference(*args)
    # a batch: the rows of the recorded updates at once (mixed first and tracked), as arrays
    sigma = updates[0][4]
    columns = [np.array([args[i][k] for args in updates]) for i in range(4)
               for k in range(len(updates[0][i]))]  # fmt: skip
    sizes = [len(updates[0][i]) for i in range(4)]
    parts, at = [], 0
    for size in sizes:
        parts.append(tuple(columns[at : at + size]))
        at += size
    new_x, new_p = bank.update(*parts, sigma)
    for j, args in enumerate(updates):
        one_x, one_p = bank.update_reference(*args)
        assert [v[j] for v in new_x] == list(one_x) and [v[j] for v in new_p] == list(one_p)
