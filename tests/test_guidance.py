"""Tests of vision_guidance_env.guidance: closed forms against matrix forms (eqs. 18-44).

In the spirit of python-control's statefbk_test.py: every scalar law is checked against the
matrix expression it was derived from, the limits of the closed form against the classical
results, and the analytic OSA gradient against finite differences of an independently written
objective.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from tests.guidance_reference import (
    collision_cone,
    gramian,
    lq_accel,
    lq_accel_matrix,
    osa_b_matrix,
    osa_delta_a,
    osa_gradient,
    osa_gradient_fd,
    osa_objective,
    osa_s_matrix,
    osa_weight,
    osa_weight_components,
    state_transition,
)
from tests.profiles import examples
from vision_guidance_env.camera import attitude_from_boresight, measurement_jacobian, to_camera
from vision_guidance_env.guidance import (
    collision_cone_components,
    lq_gains,
    lq_lambda,
    osa_beta,
    osa_gradient_components,
    osa_s,
)
from vision_guidance_env.ops import ARRAY_OPS, FLOAT_OPS

SX, SV = 100.0, 10.0  # paper weights
MASKS = [(1.0, 1.0, 1.0), (0.0, 1.0, 1.0)]

vec3 = arrays(np.float64, 3, elements=st.floats(-150.0, 150.0, allow_nan=False))
times = st.floats(0.01, 30.0)
weights = st.floats(0.1, 1e3)


def s_f_matrix(sx: float, sv: float) -> np.ndarray:
    return np.diag([sx] * 3 + [sv] * 3)


def random_spd(rng: np.random.Generator, scale: float) -> np.ndarray:
    a = rng.normal(size=(3, 3))
    return scale * (a @ a.T) + 0.05 * scale * np.eye(3)


# --------------------------------------------------------------------------------------------
# Building blocks
# --------------------------------------------------------------------------------------------
def test_state_transition_is_matrix_exponential() -> None:
    F = np.block([[np.zeros((3, 3)), np.eye(3)], [np.zeros((3, 3)), np.zeros((3, 3))]])
    for T in (0.0, 0.3, 7.0):
        series = np.eye(6) + F * T + F @ F * T**2 / 2.0  # F is nilpotent: the series stops
        np.testing.assert_allclose(state_transition(T), series, rtol=0, atol=1e-15)


@pytest.mark.parametrize("mask", MASKS)
@pytest.mark.parametrize("T", [0.0, 0.4, 5.0, 20.0])
def test_gramian_equals_quadrature(mask: tuple[float, float, float], T: float) -> None:
    """Simpson's rule is exact for the quadratic integrand e^{Fs} G B^-1 G^T e^{F^T s}."""
    b_inv = np.diag(mask)
    G = np.vstack([np.zeros((3, 3)), -np.eye(3)])

    def integrand(s: float) -> np.ndarray:
        phi = state_transition(s)
        return phi @ G @ b_inv @ G.T @ phi.T

    simpson = T / 6.0 * (integrand(0.0) + 4.0 * integrand(T / 2.0) + integrand(T))
    np.testing.assert_allclose(gramian(T, b_inv), simpson, rtol=1e-13, atol=1e-13)


def test_lambda_values() -> None:
    assert float(lq_lambda(0.0, SX, SV)) == 1.0
    assert float(lq_lambda(2.0, SX, SV)) == pytest.approx(
        1.0 + 20.0 + 800.0 / 3.0 + 1000.0 * 16.0 / 12.0, rel=1e-15
    )


# --------------------------------------------------------------------------------------------
# Estimated optimal law: closed form (eq. 34) against matrix form (eq. 18)
# --------------------------------------------------------------------------------------------
@settings(max_examples=examples(150))
@given(X=vec3, Vv=vec3, T=times, sx=weights, sv=weights)
def test_lq_accel_equals_matrix_form_rendezvous(
    X: np.ndarray, Vv: np.ndarray, T: float, sx: float, sv: float
) -> None:
    a = lq_accel(X, Vv, 0.0, T, sx, sv)
    a_mat = lq_accel_matrix(np.concatenate([X, -Vv]), np.zeros(6), T, s_f_matrix(sx, sv), np.eye(3))
    k1, k2 = lq_gains(T, sx, sv)
    scale = 1e-9 * (np.abs(k1 * X).max() + np.abs(k2 * Vv).max()) + 1e-12
    np.testing.assert_allclose(a, a_mat, rtol=0, atol=scale)


@settings(max_examples=examples(150))
@given(
    vehicle=vec3,
    Vv=vec3,
    wp=vec3,
    u=st.floats(2.0, 20.0),
    ahead=st.floats(1.0, 200.0),
    sx=weights,
    sv=weights,
)
def test_lq_accel_equals_matrix_form_x_uncontrolled(
    vehicle: np.ndarray,
    Vv: np.ndarray,
    wp: np.ndarray,
    u: float,
    ahead: float,
    sx: float,
    sv: float,
) -> None:
    """Obstacle mission: B^-1 = diag(0, 1, 1), t_go = (X_wp - X_v)_x / u, V_f = [u, 0, 0]."""
    wp = wp.copy()
    wp[0] = vehicle[0] + ahead
    Vv = Vv.copy()
    Vv[0] = u
    V_f = np.array([u, 0.0, 0.0])
    T = (wp[0] - vehicle[0]) / u
    b_inv = np.diag([0.0, 1.0, 1.0])
    s_f = s_f_matrix(sx, sv)
    a = lq_accel(wp - vehicle, Vv, V_f, T, sx, sv)

    # relative state to the waypoint: x = [X_wp - X_v; -V_v], x_f = [0; -V_f]
    a_rel = lq_accel_matrix(
        np.concatenate([wp - vehicle, -Vv]), np.concatenate([np.zeros(3), -V_f]), T, s_f, b_inv
    )
    # the same in vehicle coordinates, x_f = [X_wp; V_f] (with the sign of G = [0; -I] the
    # state enters as -[X_v; V_v] and the target as -[X_wp; V_f])
    a_abs = lq_accel_matrix(
        -np.concatenate([vehicle, Vv]), -np.concatenate([wp, V_f]), T, s_f, b_inv
    )
    k1, k2 = lq_gains(T, sx, sv)
    scale = 1e-9 * (np.abs(k1 * (wp - vehicle)).max() + np.abs(k2 * (Vv - V_f)).max()) + 1e-12
    for a_m in (a_rel, a_abs):
        assert a_m[0] == 0.0  # no X control
        np.testing.assert_allclose(a[1:], a_m[1:], rtol=0, atol=scale)


def test_lq_accel_matrix_form_sign_convention() -> None:
    """Paper rendezvous at t = 0: the law pulls towards the target (positive Y, Z command)."""
    X = np.array([100.0, 20.0, 20.0])
    Vv = np.array([10.0, 2.0, 0.0])
    a = lq_accel_matrix(np.concatenate([X, -Vv]), np.zeros(6), 20.0, s_f_matrix(SX, SV), np.eye(3))
    assert a[2] > 0.0
    np.testing.assert_allclose(a, lq_accel(X, Vv, 0.0, 20.0, SX, SV), rtol=1e-10)


def test_k2_is_the_corrected_coefficient() -> None:
    """k2 uses sx T^2 (eq. 18), not the extracted sx T^2 / 2."""
    T = 3.0
    k1, k2 = lq_gains(T, SX, SV)
    lam = 1.0 + SV * T + SX * T**3 / 3.0 + SX * SV * T**4 / 12.0
    assert float(k1) == pytest.approx((SX * T + SX * SV * T**2 / 2.0) / lam, rel=1e-14)
    assert float(k2) == pytest.approx((SX * T**2 + SX * SV * T**3 / 3.0 + SV) / lam, rel=1e-14)
    wrong = (SX * T**2 / 2.0 + SX * SV * T**3 / 3.0 + SV) / lam
    assert abs(float(k2) - wrong) > 1e-3


@pytest.mark.parametrize("T", [0.5, 2.0, 10.0, 20.0])
def test_classical_limit(T: float) -> None:
    """sv = 0, sx -> inf: a = 3 (X + T V) / T^2 with V = -V_v."""
    rng = np.random.default_rng(int(T * 10))
    X = rng.uniform(-100.0, 100.0, 3)
    Vv = rng.uniform(-10.0, 10.0, 3)
    a = lq_accel(X, Vv, 0.0, T, 1e12, 0.0)
    classical = 3.0 * (X + T * (-Vv)) / T**2
    np.testing.assert_allclose(a, classical, rtol=1e-8, atol=1e-8 * np.abs(classical).max())
    k1, k2 = lq_gains(T, 1e12, 0.0)
    assert float(k1) == pytest.approx(3.0 / T**2, rel=1e-9)
    assert float(k2) == pytest.approx(3.0 / T, rel=1e-9)
    # a finite weight is not the limit yet
    assert abs(float(lq_gains(T, 1e-2, 0.0)[0]) - 3.0 / T**2) > 1e-3 / T**2


@pytest.mark.parametrize(("sx", "sv"), [(SX, SV), (1.0, 0.5), (1e4, 3.0)])
def test_zero_time_to_go_limit(sx: float, sv: float) -> None:
    k1, k2 = lq_gains(0.0, sx, sv)
    assert float(k1) == 0.0
    assert float(k2) == pytest.approx(sv, rel=1e-15)
    for T in (1e-4, 1e-6, 1e-8):
        k1, k2 = lq_gains(T, sx, sv)
        assert abs(float(k1)) <= 2.0 * sx * T
        assert abs(float(k2) - sv) <= 2.0 * (sv**2 + sx) * T
    # batch of times to go, including T = 0
    Ts = np.array([0.0, 1e-3, 1.0, 20.0])
    k1s, k2s = lq_gains(Ts, sx, sv)
    assert k1s.shape == (4,)
    for T, k1, k2 in zip(Ts, k1s, k2s, strict=True):
        assert (k1, k2) == pytest.approx(tuple(float(k) for k in lq_gains(T, sx, sv)), rel=1e-15)


def test_lq_accel_batch() -> None:
    rng = np.random.default_rng(2)
    X = rng.normal(0.0, 50.0, (6, 3))
    Vv = rng.normal(0.0, 5.0, (6, 3))
    T = rng.uniform(0.0, 20.0, 6)
    a = lq_accel(X, Vv, 0.0, T, SX, SV)
    assert a.shape == (6, 3)
    for i in range(6):
        np.testing.assert_allclose(a[i], lq_accel(X[i], Vv[i], 0.0, T[i], SX, SV), rtol=1e-15)


# --------------------------------------------------------------------------------------------
# OSA weights: scalar forms (eqs. 36-37) against matrix forms (eqs. 28-29)
# --------------------------------------------------------------------------------------------
def b_matrix_masked(T1: float, d: float, sx: float, sv: float, mask: np.ndarray) -> np.ndarray:
    """Eq. 28 written out here with B^-1 = diag(mask); returns the controlled block."""
    b_inv = np.diag(mask)
    phi = np.block([[np.eye(3), T1 * np.eye(3)], [np.zeros((3, 3)), np.eye(3)]])
    gram = np.kron(np.array([[T1**3 / 3, T1**2 / 2], [T1**2 / 2, T1]]), b_inv)
    g_k = -np.vstack([0.5 * d * d * np.eye(3), d * np.eye(3)])
    s_f = s_f_matrix(sx, sv)
    core = np.linalg.inv(np.eye(6) + gram @ s_f).T @ s_f
    full = g_k.T @ phi.T @ core @ phi @ g_k
    idx = np.flatnonzero(mask)
    return full[np.ix_(idx, idx)] + d * np.eye(len(idx))


@settings(max_examples=examples(100))
@given(
    T1=st.one_of(st.just(0.0), st.floats(1e-3, 30.0)),
    d=st.floats(0.01, 1.0),
    sx=weights,
    sv=weights,
)
def test_osa_beta_equals_b_matrix(T1: float, d: float, sx: float, sv: float) -> None:
    scalar = float(osa_beta(T1, d, sx, sv) / lq_lambda(T1, sx, sv))
    B = osa_b_matrix(T1, d, s_f_matrix(sx, sv), np.eye(3))
    np.testing.assert_allclose(B, scalar * np.eye(3), rtol=1e-9, atol=1e-12 * scalar)
    # X uncontrolled: the Y, Z block is unchanged (B = diag(big, 1, 1) in the module's form,
    # B^-1 = diag(0, 1, 1) in the test's own form)
    B_big = osa_b_matrix(T1, d, s_f_matrix(sx, sv), np.diag([1e9, 1.0, 1.0]))
    np.testing.assert_allclose(B_big[1:, 1:], scalar * np.eye(2), rtol=1e-9, atol=1e-12 * scalar)
    B_masked = b_matrix_masked(T1, d, sx, sv, np.array([0.0, 1.0, 1.0]))
    np.testing.assert_allclose(B_masked, scalar * np.eye(2), rtol=1e-9, atol=1e-12 * scalar)


def test_osa_beta_keeps_the_dropped_term() -> None:
    """The sv d^2 term dropped by the extracted eq. 37 matters at T1 = 0.

    There B_{k+1} = d + sx d^4/4 + sv d^2.
    """
    d = 0.1
    assert float(osa_beta(0.0, d, SX, SV)) == pytest.approx(d + SX * d**4 / 4 + SV * d**2)
    assert float(osa_beta(0.0, d, SX, SV)) == pytest.approx(
        osa_b_matrix(0.0, d, s_f_matrix(SX, SV), np.eye(3))[0, 0], rel=1e-13
    )


@pytest.mark.parametrize("mask", MASKS)
@pytest.mark.parametrize("T1", [0.0, 0.05, 1.0, 8.0, 19.9])
def test_osa_weight_equals_s_matrix(mask: tuple[float, float, float], T1: float) -> None:
    rng = np.random.default_rng(int(T1 * 100) + int(mask[0]))
    for sx, sv in [(SX, SV), (3.0, 0.2)]:
        P = random_spd(rng, 100.0)
        S = osa_weight(P, T1, sx, sv, mask)
        S_mat = osa_s_matrix(P, T1, s_f_matrix(sx, sv), np.diag(mask))
        scale = np.abs(S_mat).max()
        np.testing.assert_allclose(S, S_mat, rtol=0, atol=1e-10 * scale + 1e-300)
        # closed form s/Lambda P E P with s = sx^2 T1^3/3 (1 + sv T1/4)
        s = sx**2 * T1**3 / 3.0 * (1.0 + sv * T1 / 4.0)
        assert float(osa_s(T1, sx, sv)) == pytest.approx(s, rel=1e-14, abs=0.0)
        expected = s / float(lq_lambda(T1, sx, sv)) * P @ np.diag(mask) @ P
        np.testing.assert_allclose(S, expected, rtol=1e-12, atol=1e-12 * scale)
        np.testing.assert_allclose(S, S.T, rtol=0, atol=1e-12 * scale)


def test_osa_weight_batch() -> None:
    rng = np.random.default_rng(6)
    P = np.stack([random_spd(rng, 50.0) for _ in range(4)])
    T1 = np.array([0.0, 1.0, 5.0, 12.0])
    S = osa_weight(P, T1, SX, SV, (0.0, 1.0, 1.0))
    assert S.shape == (4, 3, 3)
    for i in range(4):
        np.testing.assert_allclose(
            S[i], osa_weight(P[i], T1[i], SX, SV, (0.0, 1.0, 1.0)), rtol=1e-14
        )


# --------------------------------------------------------------------------------------------
# OSA objective and gradient
# --------------------------------------------------------------------------------------------
def direct_objective(
    X: np.ndarray, P: np.ndarray, S: np.ndarray, attitude: np.ndarray, sigma: float
) -> float:
    """tr[S H^T (H P H^T + R)^-1 H], R = sigma^2 / Xc^2 I (no 1/Xc cancellation used)."""
    H = measurement_jacobian(attitude, X)
    depth = to_camera(attitude, X)[0]
    R = sigma**2 / depth**2 * np.eye(2)
    return float(np.trace(S @ H.T @ np.linalg.inv(H @ P @ H.T + R) @ H))


def draw_case(
    seed: int, T1: float, mask: tuple[float, float, float]
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
    rng = np.random.default_rng(seed)
    boresight = rng.normal(size=3)
    L = attitude_from_boresight(boresight)
    cam = np.array([rng.uniform(5.0, 150.0), *rng.uniform(-40.0, 40.0, 2)])
    X = L.T @ cam
    P = random_spd(rng, float(rng.uniform(1.0, 400.0)))
    S = osa_weight(P, T1, SX, SV, mask)
    sigma = float(rng.uniform(0.2, 3.0))
    return X, P, S, L, sigma


@settings(max_examples=examples(100))
@given(
    seed=st.integers(0, 2**31 - 1),
    T1=st.one_of(st.just(0.0), st.floats(1e-3, 20.0)),
    mask=st.sampled_from(MASKS),
)
def test_osa_objective_equals_direct_expression(
    seed: int, T1: float, mask: tuple[float, float, float]
) -> None:
    X, P, S, L, sigma = draw_case(seed, T1, mask)
    f = float(osa_objective(X, P, S, L, sigma))
    f_direct = direct_objective(X, P, S, L, sigma)
    np.testing.assert_allclose(f, f_direct, rtol=1e-9, atol=1e-12 * np.abs(S).max())
    assert f >= -1e-9 * np.abs(S).max()  # trace of a product of PSD matrices


@pytest.mark.parametrize("mask", MASKS)
@pytest.mark.parametrize("seed", range(20))
def test_osa_kernel_weight_by_coefficient_equals_weight_matrix(
    seed: int, mask: tuple[float, float, float]
) -> None:
    """S = coeff P E P passed as (coeff, E) gives the gradient of S passed entry by entry."""
    T1, d = 3.0 + seed * 0.5, 0.1
    X, P, S, L, sigma = draw_case(seed, T1, mask)
    entries = (P[0, 0], P[1, 1], P[2, 2], P[0, 1], P[0, 2], P[1, 2])  # COV_INDEX order
    coeff = osa_s(T1, SX, SV) / lq_lambda(T1, SX, SV)
    att = tuple(L.ravel())
    w = osa_weight_components(entries, coeff, mask)
    np.testing.assert_allclose(w, [S[0, 0], S[1, 1], S[2, 2], S[0, 1], S[0, 2], S[1, 2]])
    by_matrix = osa_gradient_components(tuple(X), entries, w, att, sigma, d)
    by_coeff = osa_gradient_components(tuple(X), entries, None, att, sigma, d, coeff, mask)
    scale = np.abs(by_matrix).max()
    np.testing.assert_allclose(by_coeff, by_matrix, rtol=1e-10, atol=1e-12 * scale)
    assert scale > 0.0


def test_osa_objective_value_by_hand() -> None:
    """L = I, X on the optical axis, P = p I, S = I: f = 2 / (p + sigma^2), independent of Xc."""
    D, p, sigma = 30.0, 16.0, 2.0
    f = float(osa_objective(np.array([D, 0.0, 0.0]), p * np.eye(3), np.eye(3), np.eye(3), sigma))
    # H = [0 I] / D, H P H^T + R = (p + sigma^2) / D^2 I, H^T (.)^-1 H = diag(0, 1, 1) / (p + s^2)
    assert f == pytest.approx(2.0 / (p + sigma**2), rel=1e-14)


@settings(max_examples=examples(120))
@given(
    seed=st.integers(0, 2**31 - 1),
    T1=st.floats(0.1, 20.0),
    d=st.floats(0.02, 0.5),
    mask=st.sampled_from(MASKS),
)
def test_osa_gradient_equals_finite_differences(
    seed: int, T1: float, d: float, mask: tuple[float, float, float]
) -> None:
    X, P, S, L, sigma = draw_case(seed, T1, mask)
    f = abs(float(osa_objective(X, P, S, L, sigma)))
    assume(f > 0.0)
    grad = osa_gradient(X, P, S, L, sigma, d)
    assert grad.shape == (3,)
    # perturb the predicted estimate by 1e-5 of the depth (the default step of osa_gradient_fd
    # is not scaled to the geometry): truncation ~1e-8, round-off below the floor
    depth = to_camera(L, X)[0]
    step = 2e-5 * depth / d**2
    fd = osa_gradient_fd(X, P, S, L, sigma, d, step=step)
    floor = 1e-13 * f / step
    err = np.linalg.norm(grad - fd)
    assert err <= 1e-6 * np.linalg.norm(grad) + floor, (grad, fd)

    # and against central differences of the independently written objective
    hx = 0.5 * d * d * step
    fd2 = np.empty(3)
    for i in range(3):
        e = np.zeros(3)
        e[i] = hx
        # X^-(Delta_a) = X^-* - d^2/2 Delta_a
        fd2[i] = (
            direct_objective(X - e, P, S, L, sigma) - direct_objective(X + e, P, S, L, sigma)
        ) / (2 * step)
    assert np.linalg.norm(grad - fd2) <= 1e-6 * np.linalg.norm(grad) + 10 * floor, (grad, fd2)


def test_osa_gradient_batch_equals_per_item() -> None:
    cases = [
        draw_case(s, T1, m)
        for s, T1, m in zip(range(8), np.linspace(0.5, 15, 8), MASKS * 4, strict=True)
    ]
    X, P, S, L = (np.stack([c[i] for c in cases]) for i in range(4))
    sigma, d = 1.3, 0.1
    g = osa_gradient(X, P, S, L, sigma, d)
    f = osa_objective(X, P, S, L, sigma)
    assert g.shape == (8, 3)
    assert f.shape == (8,)
    for i in range(8):
        np.testing.assert_allclose(g[i], osa_gradient(X[i], P[i], S[i], L[i], sigma, d), 1e-13)
        np.testing.assert_allclose(f[i], osa_objective(X[i], P[i], S[i], L[i], sigma), 1e-13)


# --------------------------------------------------------------------------------------------
# OSA extra maneuver
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("mask", MASKS)
def test_osa_delta_a_zero_at_final_step(mask: tuple[float, float, float]) -> None:
    X, P, _, L, sigma = draw_case(3, 1.0, mask)
    da = osa_delta_a(X, P, L, 0.0, 0.1, SX, SV, sigma, axis_mask=mask)
    np.testing.assert_array_equal(da, np.zeros(3))
    # a negative T1 (overshoot of the clock) is clipped to zero too
    np.testing.assert_array_equal(
        osa_delta_a(X, P, L, -0.05, 0.1, SX, SV, sigma, axis_mask=mask), np.zeros(3)
    )


def test_osa_delta_a_zero_on_masked_axis_and_nonzero_elsewhere() -> None:
    for seed in range(10):
        X, P, _, L, sigma = draw_case(seed, 5.0, (0.0, 1.0, 1.0))
        da = osa_delta_a(X, P, L, 5.0, 0.1, SX, SV, sigma, axis_mask=(0.0, 1.0, 1.0))
        assert da[0] == 0.0
        assert np.abs(da[1:]).max() > 0.0


@pytest.mark.parametrize("mask", MASKS)
def test_osa_delta_a_is_half_b_inverse_gradient(mask: tuple[float, float, float]) -> None:
    """Delta_a = 1/2 B_{k+1}^-1 grad f (eq. 32) with B_{k+1} from the matrix form (eq. 28)."""
    d, T1 = 0.1, 6.0
    m = np.asarray(mask)
    B_big = osa_b_matrix(T1, d, s_f_matrix(SX, SV), np.diag(np.where(m > 0, 1.0, 1e12)))
    for seed in range(10):
        X, P, S, L, sigma = draw_case(seed, T1, mask)
        grad = osa_gradient(X, P, S, L, sigma, d)
        expected = 0.5 * np.linalg.solve(B_big, grad) * m
        da = osa_delta_a(X, P, L, T1, d, SX, SV, sigma, axis_mask=mask)
        np.testing.assert_allclose(da, expected, rtol=1e-9, atol=1e-12 * np.abs(expected).max())
        da_fd = osa_delta_a(X, P, L, T1, d, SX, SV, sigma, axis_mask=mask, gradient="fd")
        np.testing.assert_allclose(da_fd, da, rtol=0, atol=1e-4 * np.abs(da).max())


def test_osa_delta_a_lowers_expected_cost() -> None:
    """A small step along Delta_a lowers 1/2 Da^T B Da - 1/2 f(X^- - d^2/2 Da) (eq. 31)."""
    d, T1 = 0.1, 6.0
    B = float(osa_beta(T1, d, SX, SV) / lq_lambda(T1, SX, SV))
    for seed in range(10):
        X, P, S, L, sigma = draw_case(seed, T1, (1.0, 1.0, 1.0))
        da = osa_delta_a(X, P, L, T1, d, SX, SV, sigma)
        costs = [
            0.5 * B * float(delta @ delta)
            - 0.5 * direct_objective(X - 0.5 * d * d * delta, P, S, L, sigma)
            for delta in (np.zeros(3), 0.01 * da, -0.01 * da)
        ]
        assert costs[1] < costs[0] < costs[2]


def test_osa_delta_a_batch_and_bad_gradient_name() -> None:
    cases = [draw_case(s, 4.0, (1.0, 1.0, 1.0)) for s in range(5)]
    X, P, _, L = (np.stack([c[i] for c in cases]) for i in range(4))
    T1 = np.array([0.0, 1.0, 4.0, 9.0, 15.0])
    da = osa_delta_a(X, P, L, T1, 0.1, SX, SV, 1.0, axis_mask=(0.0, 1.0, 1.0))
    assert da.shape == (5, 3)
    np.testing.assert_array_equal(da[0], np.zeros(3))
    np.testing.assert_array_equal(da[:, 0], np.zeros(5))
    for i in range(5):
        single = osa_delta_a(X[i], P[i], L[i], T1[i], 0.1, SX, SV, 1.0, axis_mask=(0.0, 1.0, 1.0))
        np.testing.assert_allclose(da[i], single, rtol=1e-13, atol=1e-300)
    with pytest.raises(ValueError):
        osa_delta_a(X[1], P[1], L[1], 1.0, 0.1, SX, SV, 1.0, gradient="exact")


# --------------------------------------------------------------------------------------------
# Collision cone
# --------------------------------------------------------------------------------------------
D_MIN = 10.0


def test_head_on_obstacle_is_critical() -> None:
    r = np.array([50.0, 0.0, 0.0])
    critical, aim = collision_cone(r, np.array([10.0, 0.0, 0.0]), D_MIN)
    assert bool(critical)
    # parallel with no hint: side +Z; tangent point at sin(alpha) = 0.2
    np.testing.assert_allclose(aim, [50.0 - 2.0, 0.0, 10.0 * np.sqrt(0.96)], rtol=1e-14)


def test_obstacle_far_to_the_side_or_behind_is_not_critical() -> None:
    v = np.array([10.0, 0.0, 0.0])
    assert not bool(collision_cone(np.array([50.0, 40.0, 0.0]), v, D_MIN)[0])
    assert not bool(collision_cone(np.array([0.0, 0.0, 50.0]), v, D_MIN)[0])
    assert not bool(collision_cone(np.array([-50.0, 0.0, 0.0]), v, D_MIN)[0])
    assert not bool(collision_cone(np.array([-50.0, 1.0, -2.0]), v, D_MIN)[0])
    # behind and inside the safety circle: not critical either
    assert not bool(collision_cone(np.array([-5.0, 1.0, 0.0]), v, D_MIN)[0])


@pytest.mark.parametrize("dist", [15.0, 40.0, 200.0])
def test_cone_half_angle_boundary(dist: float) -> None:
    alpha = np.arcsin(D_MIN / dist)
    r = np.array([dist, 0.0, 0.0])
    for angle, expected in [(0.999 * alpha, True), (1.001 * alpha, False)]:
        v = 10.0 * np.array([np.cos(angle), np.sin(angle) * 0.6, np.sin(angle) * 0.8])
        assert bool(collision_cone(r, v, D_MIN)[0]) is expected, (dist, angle)


@settings(max_examples=examples(200))
@given(
    r=vec3,
    v=arrays(np.float64, 3, elements=st.floats(-20.0, 20.0, allow_nan=False)),
    margin=st.sampled_from([0.0, 2.5]),
)
def test_aim_point_is_tangent_point_on_safety_circle(
    r: np.ndarray, v: np.ndarray, margin: float
) -> None:
    radius = D_MIN + margin
    dist = np.linalg.norm(r)
    assume(dist > 1.05 * radius)
    assume(np.linalg.norm(v) > 1e-3)
    critical, aim = collision_cone(r, v, D_MIN, margin=margin)
    u = aim - r
    perp = v - (v @ r) / dist**2 * r
    # for V_v within ~1e-4 rad of r the side vector comes from a nearly cancelling difference
    # and is perpendicular to r only to ~1e-16 / angle: allow for that there
    well_posed = np.linalg.norm(perp) > 1e-4 * np.linalg.norm(v)
    rel = 1e-10 if well_posed else 1e-6
    # on the safety circle
    assert np.linalg.norm(u) == pytest.approx(radius, rel=rel)
    # line from the vehicle to the aim point is tangent: perpendicular to the radius
    assert abs(aim @ u) <= 10 * rel * dist * radius
    # tangent length by Pythagoras
    assert np.linalg.norm(aim) ** 2 == pytest.approx(dist**2 - radius**2, rel=10 * rel)
    # criticality is the cone test: ahead and inside the cone half angle
    cos_angle = (v @ r) / (np.linalg.norm(v) * dist)
    cos_alpha = np.sqrt(1.0 - (radius / dist) ** 2)
    if abs(cos_angle - cos_alpha) > 1e-9:
        assert bool(critical) is bool(v @ r > 0.0 and cos_angle > cos_alpha)
    # the aim point is in the plane of r and V_v, on the side V_v leans to
    if well_posed:
        assert abs(np.cross(r, v) @ aim) <= 1e-8 * dist * np.linalg.norm(v) * dist
        assert u @ perp > 0.0


def test_parallel_case_uses_side_hint() -> None:
    r = np.array([30.0, 6.0, 6.0])
    v = np.array([10.0, 2.0, 2.0])  # the paper's t = 0: straight at obstacle 1
    e_r = r / np.linalg.norm(r)
    hint = np.array([0.0, -1.0, 0.0])
    critical, aim = collision_cone(r, v, D_MIN, side_hint=hint)
    assert bool(critical)
    hint_perp = hint - (hint @ e_r) * e_r
    e_perp = hint_perp / np.linalg.norm(hint_perp)
    sin_a = D_MIN / np.linalg.norm(r)
    expected = r + D_MIN * (-sin_a * e_r + np.sqrt(1 - sin_a**2) * e_perp)
    np.testing.assert_allclose(aim, expected, rtol=1e-12, atol=1e-12)
    # the opposite hint gives the mirror image
    _, aim_opp = collision_cone(r, v, D_MIN, side_hint=-hint)
    np.testing.assert_allclose(
        aim_opp - r,
        (expected - r) - 2 * D_MIN * np.sqrt(1 - sin_a**2) * e_perp,
        rtol=1e-12,
        atol=1e-12,
    )
    # a hint along r (the paper's waypoint [100, 20, 20] is) carries no side: inertial +Z
    _, aim_wp = collision_cone(r, v, D_MIN, side_hint=np.array([100.0, 20.0, 20.0]))
    z_perp = np.array([0.0, 0.0, 1.0]) - e_r[2] * e_r
    z_perp /= np.linalg.norm(z_perp)
    np.testing.assert_allclose(
        aim_wp, r + D_MIN * (-sin_a * e_r + np.sqrt(1 - sin_a**2) * z_perp), rtol=1e-12
    )
    # a velocity that leans to one side wins over the hint
    v_lean = v + np.array([0.0, 0.0, 0.05])
    _, aim_lean = collision_cone(r, v_lean, D_MIN, side_hint=hint)
    assert (aim_lean - r) @ (v_lean - (v_lean @ e_r) * e_r) > 0.0


def test_vertical_parallel_falls_back_to_y() -> None:
    r = np.array([0.0, 0.0, 40.0])
    critical, aim = collision_cone(r, np.array([0.0, 0.0, 5.0]), D_MIN)
    assert bool(critical)
    assert aim[1] > 0.0 and abs(aim[0]) < 1e-12
    assert np.linalg.norm(aim - r) == pytest.approx(D_MIN, rel=1e-13)


def test_inside_safety_circle_is_not_critical() -> None:
    """Documented choice: with |r| <= d the cone is undefined, the caller keeps its nominal law;
    the returned aim point is then r - d e_r."""
    v = np.array([10.0, 3.0, 0.0])
    for r in (np.array([6.0, 0.0, 0.0]), np.array([10.0, 0.0, 0.0]), np.array([-3.0, 2.0, 1.0])):
        critical, aim = collision_cone(r, v, D_MIN)
        assert not bool(critical)
        np.testing.assert_allclose(aim, r - D_MIN * r / np.linalg.norm(r), rtol=1e-14, atol=1e-14)
    # just outside the circle, head-on: critical again
    assert bool(collision_cone(np.array([10.5, 0.0, 0.0]), np.array([10.0, 0.0, 0.0]), D_MIN)[0])


@pytest.mark.parametrize("hint", [None, (0.0, 1.0, 0.0), (100.0, 20.0, 20.0)])
def test_collision_cone_kernel_on_floats_equals_it_on_arrays(hint: tuple | None) -> None:
    """The float path (one obstacle: early exit when not critical, a fallback side only when
    V_v gives none) gives the array path's numbers, edge cases included."""
    rng = np.random.default_rng(17)
    r = np.column_stack([rng.uniform(-20.0, 100.0, 400), rng.normal(0.0, 10.0, (400, 2))])
    v = np.column_stack([np.full(400, 10.0), rng.normal(0.0, 2.0, (400, 2))])
    r[:4] = [[30.0, 6.0, 6.0], [50.0, 0.0, 0.0], [0.0, 0.0, 50.0], [50.0, 0.0, 0.0]]  # V_v along r
    v[:4] = [[10.0, 2.0, 2.0], [10.0, 0.0, 0.0], [0.0, 0.0, 10.0], [0.0, 0.0, 0.0]]
    r[4], v[4] = [5.0, 1.0, 0.0], [10.0, 0.0, 0.0]  # inside the safety circle
    r[5], v[5] = [-50.0, 1.0, 0.0], [10.0, 0.0, 0.0]  # behind
    crit, aim = collision_cone_components(
        tuple(r.T), tuple(v.T), D_MIN, None if hint is None else hint, ARRAY_OPS
    )
    for i in range(len(r)):
        c, a = collision_cone_components(
            tuple(r[i].tolist()), tuple(v[i].tolist()), D_MIN, hint, FLOAT_OPS
        )
        assert isinstance(c, bool) and c is bool(crit[i])
        if c:  # the aim point is meaningful where critical
            np.testing.assert_array_equal(a, [aim[0][i], aim[1][i], aim[2][i]])
    assert 50 < int(np.sum(crit)) < 350
    # V_v along r (rows 0-2: the fallback sides) is critical; no speed, inside, behind: not
    assert all(bool(crit[i]) for i in (0, 1, 2)) and not any(bool(crit[i]) for i in (3, 4, 5))


def test_collision_cone_batch_equals_per_item() -> None:
    rng = np.random.default_rng(13)
    r = rng.normal(0.0, 40.0, (10, 3))
    r[0] = [30.0, 6.0, 6.0]
    r[1] = [40.0, 8.0, 9.0]
    r[2] = [5.0, 1.0, 0.0]  # inside the safety circle
    v = np.broadcast_to(np.array([10.0, 2.0, 2.0]), (10, 3))
    hint = np.array([0.0, 1.0, 0.0])
    crit, aim = collision_cone(r, v, D_MIN, side_hint=hint)
    assert crit.shape == (10,) and aim.shape == (10, 3)
    for i in range(10):
        c1, a1 = collision_cone(r[i], v[i], D_MIN, side_hint=hint)
        assert bool(crit[i]) is bool(c1)
        np.testing.assert_allclose(aim[i], a1, rtol=1e-13, atol=1e-13)
    assert bool(crit[0]) and bool(crit[1]) and not bool(crit[2])
