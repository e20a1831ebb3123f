"""Tests of vision_guidance_env.filters.ekf against an independent textbook EKF written here."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from tests.ekf_arrays import expected_depth, nees, predict, update
from tests.profiles import examples
from vision_guidance_env.camera import attitude_from_boresight, in_fov, measure, to_camera

MIN_TRUE_DEPTH = 1.0  # ft, the env's min_depth gate


# --------------------------------------------------------------------------------------------
# Independent reference: plain numpy, Jacobian derived by the quotient rule
# --------------------------------------------------------------------------------------------
def ref_h(attitude: np.ndarray, x: np.ndarray) -> np.ndarray:
    l1, l2, l3 = attitude
    return np.array([l2 @ x / (l1 @ x), l3 @ x / (l1 @ x)])


def ref_jacobian(attitude: np.ndarray, x: np.ndarray) -> np.ndarray:
    """d/dX (l_j . X)/(l_1 . X) = (l_j (l_1 . X) - (l_j . X) l_1) / (l_1 . X)^2."""
    l1, l2, l3 = attitude
    q = l1 @ x
    return np.vstack([(l2 * q - (l2 @ x) * l1) / q**2, (l3 * q - (l3 @ x) * l1) / q**2])


def ref_update(
    x: np.ndarray, P: np.ndarray, z: np.ndarray, attitude: np.ndarray, sigma: float
) -> tuple[np.ndarray, np.ndarray]:
    depth = attitude[0] @ x
    H = ref_jacobian(attitude, x)
    R = (sigma**2 / depth**2) * np.eye(2)
    K = P @ H.T @ np.linalg.inv(H @ P @ H.T + R)
    x_new = x + K @ (z - ref_h(attitude, x))
    ikh = np.eye(3) - K @ H
    P_new = ikh @ P @ ikh.T + K @ R @ K.T
    return x_new, P_new


def test_reference_jacobian_matches_finite_differences() -> None:
    """Guard the reference itself."""
    rng = np.random.default_rng(5)
    for _ in range(10):
        L = attitude_from_boresight(rng.normal(size=3))
        x = L.T @ np.array([rng.uniform(5, 80), *rng.uniform(-20, 20, 2)])
        fd = np.empty((2, 3))
        for j in range(3):
            e = np.zeros(3)
            e[j] = 1e-5
            fd[:, j] = (ref_h(L, x + e) - ref_h(L, x - e)) / 2e-5
        np.testing.assert_allclose(ref_jacobian(L, x), fd, rtol=0, atol=1e-8)


# --------------------------------------------------------------------------------------------
# Scenario: stationary target, moving vehicle, camera attitude per step, gated updates
# --------------------------------------------------------------------------------------------
@dataclass
class Scenario:
    target: np.ndarray  # (3,) ft
    velocity: np.ndarray  # (3,) ft/s, initial vehicle velocity
    est0: np.ndarray  # (3,) ft, initial estimate of the relative position
    P0: np.ndarray  # (3, 3) ft^2
    sigma: float
    dt: float
    steps: int
    camera: str  # "inertial", "velocity", "gimbal", "random"
    fov_deg: float | None
    accel_scale: float


def make_scenario(seed: int, **overrides: object) -> Scenario:
    rng = np.random.default_rng(seed)
    target = np.array([100.0, 20.0, 20.0]) + rng.uniform(-30.0, 30.0, 3)
    a = rng.normal(size=(3, 3))
    kwargs: dict[str, object] = dict(
        target=target,
        velocity=np.array([10.0, 2.0, 0.0]) + rng.uniform(-3.0, 3.0, 3),
        est0=target + rng.uniform(-30.0, 30.0, 3),
        P0=400.0 * np.eye(3) + 50.0 * (a @ a.T),
        sigma=float(rng.uniform(0.3, 3.0)),
        dt=0.1,
        steps=150,
        camera="random",
        fov_deg=None,
        accel_scale=2.0,
    )
    kwargs.update(overrides)
    return Scenario(**kwargs)  # type: ignore[arg-type]


def camera_attitude(
    mode: str, rng: np.random.Generator, velocity: np.ndarray, true_rel: np.ndarray, est: np.ndarray
) -> np.ndarray:
    if mode == "inertial":
        return np.eye(3)
    if mode == "velocity":
        return attitude_from_boresight(velocity)
    if mode == "gimbal":
        return attitude_from_boresight(est)
    # random attitude around the true line of sight (sometimes far off it)
    return attitude_from_boresight(true_rel / np.linalg.norm(true_rel) + rng.normal(0.0, 0.4, 3))


def run_filter(
    sc: Scenario, seed: int, check: bool = False, sync: bool = False
) -> tuple[list[tuple[np.ndarray, np.ndarray]], list[tuple[np.ndarray, np.ndarray]], int, int]:
    """Fly the vehicle, gate the update like an env, run the EKF (tests.ekf_arrays.update) and the
    reference side by side.

    With ``sync`` the reference restarts every step from the module's predicted state, so the
    comparison is of each update, not of rounding differences compounded over hundreds of
    steps (which an ill-conditioned long run amplifies whatever the implementation).

    Returns the module trajectory, the reference trajectory, the number of updates and the
    number of skipped updates.
    """
    rng = np.random.default_rng(seed)
    vehicle = np.zeros(3)
    velocity = sc.velocity.copy()
    est = sc.est0 - vehicle
    P = sc.P0.copy()
    ref_est, ref_P = est.copy(), P.copy()
    traj: list[tuple[np.ndarray, np.ndarray]] = []
    ref_traj: list[tuple[np.ndarray, np.ndarray]] = []
    n_update = n_skip = 0
    for _ in range(sc.steps):
        accel = rng.normal(0.0, sc.accel_scale, 3)
        est = predict(est, velocity, accel, sc.dt)
        ref_est = ref_est - velocity * sc.dt - 0.5 * sc.dt**2 * accel
        if sync:
            ref_est, ref_P = est.copy(), P.copy()
        vehicle = vehicle + velocity * sc.dt + 0.5 * sc.dt**2 * accel
        velocity = velocity + accel * sc.dt
        true_rel = sc.target - vehicle
        L = camera_attitude(sc.camera, rng, velocity, true_rel, est)
        cam_true = to_camera(L, true_rel)
        seen = (
            bool(in_fov(cam_true, sc.fov_deg))
            and cam_true[0] >= MIN_TRUE_DEPTH
            and float(expected_depth(L, est)) > 0.0
        )
        if seen:
            z = measure(cam_true, sc.sigma, rng)
            est, P = update(est, P, z, L, sc.sigma)
            ref_est, ref_P = ref_update(ref_est, ref_P, z, L, sc.sigma)
            n_update += 1
        else:
            n_skip += 1
        if check:
            assert np.array_equal(P, P.T), "covariance lost exact symmetry"
            assert np.all(np.isfinite(P)) and np.all(np.isfinite(est))
            np.linalg.cholesky(P)  # raises if not positive definite
            assert np.linalg.eigvalsh(P).min() > 0.0
        traj.append((est.copy(), P.copy()))
        ref_traj.append((ref_est.copy(), ref_P.copy()))
    return traj, ref_traj, n_update, n_skip


def assert_traj_close(
    traj: list[tuple[np.ndarray, np.ndarray]], ref_traj: list[tuple[np.ndarray, np.ndarray]]
) -> None:
    for k, ((e, P), (re, rP)) in enumerate(zip(traj, ref_traj, strict=True)):
        np.testing.assert_allclose(e, re, rtol=1e-8, atol=1e-8, err_msg=f"estimate at step {k}")
        scale = np.abs(rP).max()
        np.testing.assert_allclose(P, rP, rtol=0, atol=1e-8 * scale, err_msg=f"P at step {k}")


# --------------------------------------------------------------------------------------------
# Equality with the reference
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("camera", ["inertial", "velocity", "gimbal", "random"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_update_equals_textbook_ekf_on_random_sequences(camera: str, seed: int) -> None:
    sc = make_scenario(seed, camera=camera, steps=80)
    traj, ref_traj, n_update, _ = run_filter(sc, seed + 100)
    assert n_update > 40
    assert_traj_close(traj, ref_traj)
    # the filter actually learned something: the covariance shrank a lot
    assert np.trace(traj[-1][1]) < 0.5 * np.trace(sc.P0)


def test_single_update_equals_reference_at_random_points() -> None:
    rng = np.random.default_rng(9)
    for _ in range(200):
        L = attitude_from_boresight(rng.normal(size=3))
        x = L.T @ np.array([rng.uniform(0.5, 200.0), *rng.uniform(-100.0, 100.0, 2)])
        a = rng.normal(size=(3, 3))
        P = a @ a.T * rng.uniform(0.1, 500.0) + 1e-3 * np.eye(3)
        z = ref_h(L, x) + rng.normal(0.0, 0.05, 2)
        sigma = float(rng.uniform(0.1, 3.0))
        e, Pn = update(x, P, z, L, sigma)
        re, rPn = ref_update(x, P, z, L, sigma)
        np.testing.assert_allclose(e, re, rtol=1e-9, atol=1e-9 * np.abs(x).max())
        np.testing.assert_allclose(Pn, rPn, rtol=0, atol=1e-9 * np.abs(rPn).max())


def test_update_closed_form_on_axis() -> None:
    """L = I, estimate on the optical axis, P = p I: lateral variance p s^2 / (p + s^2)."""
    D, p, sigma = 40.0, 25.0, 2.0
    x = np.array([D, 0.0, 0.0])
    z = np.array([0.01, -0.02])
    e, Pn = update(x, p * np.eye(3), z, np.eye(3), sigma)
    gain = p * D / (p + sigma**2)
    np.testing.assert_allclose(e, [D, gain * 0.01, gain * -0.02], rtol=1e-13)
    np.testing.assert_allclose(
        Pn, np.diag([p, p * sigma**2 / (p + sigma**2), p * sigma**2 / (p + sigma**2)]), rtol=1e-13
    )


def test_batch_of_filters_equals_each_filter_alone() -> None:
    rng = np.random.default_rng(77)
    n = 7
    target = np.array([100.0, 20.0, 20.0]) + rng.uniform(-20, 20, (n, 3))
    vehicle = np.zeros((n, 3))
    velocity = np.array([10.0, 2.0, 0.0]) + rng.uniform(-2, 2, (n, 3))
    est = target + rng.uniform(-20, 20, (n, 3))
    a = rng.normal(size=(n, 3, 3))
    P = 400.0 * np.eye(3) + 30.0 * a @ np.swapaxes(a, -1, -2)
    singles = [(est[i].copy(), P[i].copy()) for i in range(n)]
    sigma, dt = 1.0, 0.1
    for _ in range(40):
        accel = rng.normal(0.0, 2.0, (n, 3))
        est = predict(est, velocity, accel, dt)
        singles = [(predict(e, velocity[i], accel[i], dt), p) for i, (e, p) in enumerate(singles)]
        vehicle = vehicle + velocity * dt + 0.5 * dt**2 * accel
        velocity = velocity + accel * dt
        true_rel = target - vehicle
        L = attitude_from_boresight(true_rel + rng.normal(0.0, 5.0, (n, 3)))
        z = measure(to_camera(L, true_rel), sigma, rng)
        assert np.all(expected_depth(L, est) > 0.0)
        est, P = update(est, P, z, L, sigma)
        singles = [update(e, p, z[i], L[i], sigma) for i, (e, p) in enumerate(singles)]
        for i, (e, p) in enumerate(singles):
            np.testing.assert_allclose(est[i], e, rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(P[i], p, rtol=1e-12, atol=1e-12)
    assert est.shape == (n, 3) and P.shape == (n, 3, 3)


def test_batched_update_with_gating_mask() -> None:
    """Env-style batch gating with np.where keeps the prediction where not seen."""
    rng = np.random.default_rng(4)
    est = np.array([[50.0, 1.0, 2.0], [-30.0, 0.0, 0.0], [20.0, -3.0, 4.0]])
    P = np.broadcast_to(100.0 * np.eye(3), (3, 3, 3)).copy()
    L = np.broadcast_to(np.eye(3), (3, 3, 3))
    z = rng.normal(0.0, 0.05, (3, 2))
    depth = expected_depth(L, est)
    np.testing.assert_array_equal(depth, [50.0, -30.0, 20.0])
    seen = depth > 0.0
    with np.errstate(all="ignore"):
        upd_e, upd_P = update(est, P, z, L, 1.0)
    new_e = np.where(seen[:, None], upd_e, est)
    new_P = np.where(seen[:, None, None], upd_P, P)
    np.testing.assert_array_equal(new_e[1], est[1])
    np.testing.assert_array_equal(new_P[1], P[1])
    for i in (0, 2):
        e, p = ref_update(est[i], P[i], z[i], L[i], 1.0)
        np.testing.assert_allclose(new_e[i], e, rtol=1e-12)
        np.testing.assert_allclose(new_P[i], p, rtol=1e-12, atol=1e-12)


def test_predict_is_exact_relative_kinematics() -> None:
    est = np.array([100.0, 20.0, 20.0])
    vel = np.array([10.0, 2.0, 0.0])
    acc = np.array([1.0, -2.0, 4.0])
    np.testing.assert_allclose(
        predict(est, vel, acc, 0.5), [100.0 - 5.0 - 0.125, 20.0 - 1.0 + 0.25, 20.0 - 0.5], 1e-15
    )


def test_noise_free_update_at_truth_keeps_estimate_and_shrinks_covariance() -> None:
    rng = np.random.default_rng(11)
    for _ in range(20):
        L = attitude_from_boresight(rng.normal(size=3))
        x = L.T @ np.array([rng.uniform(5, 100), *rng.uniform(-30, 30, 2)])
        a = rng.normal(size=(3, 3))
        P = 100.0 * a @ a.T + np.eye(3)
        e, Pn = update(x, P, ref_h(L, x), L, 1.0)
        np.testing.assert_allclose(e, x, rtol=1e-13, atol=1e-12)
        # information only removes uncertainty: P - P_new is positive semi-definite
        assert np.linalg.eigvalsh(P - Pn).min() > -1e-9 * np.abs(P).max()
        assert np.trace(Pn) < np.trace(P)


# --------------------------------------------------------------------------------------------
# Properties over long gated sequences: exact symmetry and positive definiteness
# --------------------------------------------------------------------------------------------
@settings(max_examples=examples(60))
@given(
    seed=st.integers(0, 2**31 - 1),
    camera=st.sampled_from(["inertial", "velocity", "gimbal", "random"]),
    fov_deg=st.sampled_from([None, 15.0, 30.0, 60.0]),
    sigma=st.floats(0.05, 5.0),
    accel_scale=st.floats(0.0, 6.0),
    dt=st.sampled_from([0.05, 0.1, 0.2]),
)
@example(seed=352444, camera="random", fov_deg=None, sigma=0.0625, accel_scale=4.0, dt=0.1)
def test_covariance_stays_symmetric_positive_definite(
    seed: int,
    camera: str,
    fov_deg: float | None,
    sigma: float,
    accel_scale: float,
    dt: float,
) -> None:
    # 300 steps (15-60 s): the vehicle passes the target region (x ~ 70-130 ft at ~10 ft/s)
    # and leaves it behind, so the true point crosses behind the camera and out of a limited
    # field of view
    sc = make_scenario(
        seed,
        camera=camera,
        fov_deg=fov_deg,
        sigma=sigma,
        accel_scale=accel_scale,
        dt=dt,
        steps=300,
    )
    traj, ref_traj, _, _ = run_filter(sc, seed, check=True, sync=True)
    assert_traj_close(traj, ref_traj)
    P_last = traj[-1][1]
    assert np.linalg.eigvalsh(P_last).min() > 0.0
    assert np.trace(P_last) <= np.trace(sc.P0) * (1 + 1e-12)


@pytest.mark.parametrize("camera", ["inertial", "velocity"])
def test_gating_branches_are_exercised_when_flying_past(camera: str) -> None:
    sc = make_scenario(3, camera=camera, fov_deg=45.0, steps=300, accel_scale=0.5)
    traj, ref_traj, n_update, n_skip = run_filter(sc, 3, check=True)
    assert n_update > 20
    assert n_skip > 50  # the target ends up behind the vehicle
    assert_traj_close(traj, ref_traj)


# --------------------------------------------------------------------------------------------
# NEES and expected depth
# --------------------------------------------------------------------------------------------
def test_nees_of_known_errors() -> None:
    assert float(nees(np.array([2.0, 3.0, 4.0]), np.diag([4.0, 9.0, 16.0]))) == pytest.approx(
        3.0, rel=1e-14
    )
    assert float(nees(np.zeros(3), np.eye(3))) == 0.0
    rng = np.random.default_rng(21)
    A = rng.normal(size=(6, 3, 3)) + 3.0 * np.eye(3)
    w = rng.normal(size=(6, 3))
    P = A @ np.swapaxes(A, -1, -2)
    err = np.einsum("nij,nj->ni", A, w)  # e = A w  =>  e^T (A A^T)^-1 e = |w|^2
    out = nees(err, P)
    assert out.shape == (6,)
    np.testing.assert_allclose(out, np.sum(w**2, axis=-1), rtol=1e-10)


def test_nees_is_chi2_on_average_for_consistent_errors() -> None:
    rng = np.random.default_rng(8)
    A = np.array([[3.0, 0.0, 0.0], [1.0, 2.0, 0.0], [-1.0, 0.5, 4.0]])
    err = rng.standard_normal((20000, 3)) @ A.T
    mean = float(np.mean(nees(err, np.broadcast_to(A @ A.T, (20000, 3, 3)))))
    assert mean == pytest.approx(3.0, abs=0.1)  # std of the mean is sqrt(6/20000) = 0.017


def _nees_reference(e: tuple, p: tuple) -> tuple[float, float]:
    """``(e^T P^-1 e, cond(P))`` in 50-digit arithmetic from the float64 entries as given."""
    import mpmath as mp

    mp.mp.dps = 50
    a, d, f, b, c, g = p
    Pm = mp.matrix([[a, b, c], [b, d, g], [c, g, f]])
    E = mp.matrix(list(e))
    ev = mp.eigsy(Pm)[0]
    return float((E.T * mp.inverse(Pm) * E)[0]), float(max(ev) / min(ev))


def _adjugate_nees(e: tuple, p: tuple) -> float:
    """The former NEES, e^T adj(P) e / det P (kept here to show the test's bound fails it)."""
    x, y, z = e
    a, d, f, b, c, g = p
    i00, i01, i02 = d * f - g * g, c * g - b * f, b * g - c * d
    i11, i12, i22 = a * f - c * c, b * c - a * g, a * d - b * b
    det = a * i00 + b * i01 + c * i02
    quad = i00 * x * x + i11 * y * y + i22 * z * z + 2.0 * (i01 * x * y + i02 * x * z + i12 * y * z)
    return quad / det


NEES_ERROR = 1e-14
"""The NEES's relative error bound, times cond(P) (``ekf.nees_components``: a few u cond(P),
u = 1.1e-16; measured at most 1.3 u cond(P) on 1200 random cases of condition 1 to 1e15)."""


def test_nees_of_ill_conditioned_covariances_matches_the_extended_precision_value() -> None:
    """e^T P^-1 e by the U D U^T factors against a 50-digit reference on covariances of
    condition 1e5 to 1e14 (random rotations and scales, errors along the long and the short
    axes): relative error <= 1e-14 cond(P), never negative; floats and arrays bit for bit
    equal. The adjugate form breaks that bound on the same cases."""
    from vision_guidance_env.filters.ekf import nees_components
    from vision_guidance_env.layout import COV_INDEX

    rng = np.random.default_rng(31)
    cases, adjugate_failures = [], 0
    for exponent in np.linspace(5.0, 14.0, 19):
        Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        lam = np.array([1.0, 10.0 ** (exponent * rng.uniform()), 10.0**exponent])
        lam *= 10.0 ** rng.uniform(-4.0, 4.0)  # ft^2 of any scale
        P = (Q * lam) @ Q.T
        p = tuple(float(P[i, j]) for i, j in COV_INDEX)
        for e in (Q @ (rng.normal(size=3) * np.sqrt(lam)), rng.normal(size=3) * np.sqrt(lam[2])):
            cases.append((tuple(float(v) for v in e), p))
    for e, p in cases:
        ref, cond = _nees_reference(e, p)
        assert 1e4 < cond < 1e15
        got = nees_components(e, p)
        assert isinstance(got, float) and got > 0.0
        assert abs(got - ref) <= NEES_ERROR * cond * ref, (got, ref, cond)
        adjugate = _adjugate_nees(e, p)
        adjugate_failures += not abs(adjugate - ref) <= NEES_ERROR * cond * ref
    assert adjugate_failures >= 5  # the bound is tight enough to catch the old form
    # the batched form: the same bits
    es = tuple(np.array([c[0][k] for c in cases]) for k in range(3))
    ps = tuple(np.array([c[1][k] for c in cases]) for k in range(6))
    batched = nees_components(es, ps)
    np.testing.assert_array_equal(batched, [nees_components(e, p) for e, p in cases])


def test_env_nees_of_an_ill_conditioned_covariance_single_and_batched() -> None:
    """The reproduction of issue 31: the obstacle mission at sigma = 1e-4 with the largest
    prior (p0_std = 3.1591 ft), reset(seed=0): after the first steps info["nees"] equals
    the 50-digit e^T P^-1 e of ``truth()`` (P of condition 1.1e9-1.2e9, where the adjugate gave
    -1.59e5 against 5.89e4), and the batched env gives the same bits."""
    import gymnasium as gym

    import vision_guidance_env  # noqa: F401

    env_id = "VisionGuidance/ObstacleAvoidance-v0"
    kwargs = {"sigma": 1e-4, "p0_std": 3.1591, "diagnostics": True}
    env = gym.make(env_id, **kwargs)
    vec = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point", **kwargs)
    env.reset(seed=0)
    vec.reset(seed=0)
    conds = []
    for _ in range(5):
        info = env.step(np.zeros(2, dtype=np.float32))[4]
        vinfo = vec.step(np.zeros((2, 2), dtype=np.float32))[4]
        t = env.unwrapped.truth()
        for i in range(2):
            assert t.detected[i]
            e = tuple(float(v) for v in t.points[i] - t.position - t.estimates[i])
            P = t.covariances[i]
            p = (P[0, 0], P[1, 1], P[2, 2], P[0, 1], P[0, 2], P[1, 2])
            ref, cond = _nees_reference(e, tuple(float(v) for v in p))
            conds.append(cond)
            assert abs(info["nees"][i] - ref) <= NEES_ERROR * cond * ref
        np.testing.assert_array_equal(vinfo["nees"][0], info["nees"])
    assert max(conds) > 1e9


def test_expected_depth() -> None:
    L = attitude_from_boresight(np.array([1.0, 1.0, 0.0]))
    np.testing.assert_allclose(
        expected_depth(L, np.array([3.0, 1.0, 5.0])), 4.0 / np.sqrt(2.0), rtol=1e-14
    )


# --------------------------------------------------------------------------------------------
# definiteness at extreme condition numbers (U D U^T update, published covariance)
# --------------------------------------------------------------------------------------------
def _sym(p: tuple) -> np.ndarray:
    from vision_guidance_env.layout import COV_INDEX

    P = np.zeros((3, 3))
    for v, (i, j) in zip(p, COV_INDEX, strict=True):
        P[i, j] = P[j, i] = float(v)
    return P


def _exact_update(x: np.ndarray, P: np.ndarray, att: np.ndarray, sigma: float) -> list:
    """Eigenvalues of the exact updated covariance (information form in 50-digit arithmetic:
    Y' = P^-1 + M^T M / sigma^2, R = sigma^2/Xc^2 I, H = M / Xc)."""
    import mpmath as mp

    mp.mp.dps = 50
    Pm, L = mp.matrix(P.tolist()), mp.matrix(att.tolist())
    Xc = L * mp.matrix(x.tolist())
    h1, h2 = Xc[1] / Xc[0], Xc[2] / Xc[0]
    M = mp.matrix([[-h1, 1, 0], [-h2, 0, 1]]) * L
    Y = Pm**-1 + M.T * M / mp.mpf(sigma) ** 2
    return sorted(float(v) for v in mp.eig(Y**-1)[0])


def test_update_of_a_flat_covariance_matches_the_exact_update() -> None:
    """The update where the covariance form of the Joseph update lost definiteness
    (eigenvalues -7.9e-8, 2.3e-8, 205): ``ObstacleAvoidance-v0``, sigma = 3e-4, reset(seed=3),
    the second update of obstacle 1 (its inputs copied from that run), a covariance already
    flattened across the first line of sight (eigenvalues 370, ~sigma^2). The U D U^T update
    matches the exact update's eigenvalues to 1e-6."""
    from vision_guidance_env.filters.ekf import update_components

    x = (43.000189816885594, 8.599118521415086, 8.599932394156964)
    p = (370.3703703765432, 14.814814898395065, 14.814814898395062,
         74.07407405864198, 74.07407405864197, 14.814814808395063)  # fmt: skip
    z = (0.20000241914228456, 0.19999622181291776)
    sigma = 3e-4
    _, new_p = update_components(x, p, z, tuple(np.eye(3).ravel()), sigma)
    got = np.linalg.eigvalsh(_sym(new_p))
    exact = _exact_update(np.array(x), _sym(p), np.eye(3), sigma)
    assert got.min() > 0.0
    np.testing.assert_allclose(got, exact, rtol=1e-6)


@pytest.mark.parametrize("sigma", [1e-3, 3e-4, 1e-4])
def test_env_covariance_stays_positive_definite_at_small_sigma(sigma: float) -> None:
    """The obstacle mission's filters over a whole episode at small image noise, with the
    largest prior the valid range allows (``MAX_CONDITION``: 100 steps)."""
    import gymnasium as gym

    import vision_guidance_env  # noqa: F401
    from vision_guidance_env.missions.base import MAX_CONDITION

    p0_std = min(20.0, 0.999 * sigma * (MAX_CONDITION / 100) ** 0.5)
    env = gym.make("VisionGuidance/ObstacleAvoidance-v0", sigma=sigma, p0_std=p0_std)
    env.reset(seed=3)
    base = env.unwrapped
    worst = np.inf
    for _ in range(200):
        _, _, terminated, truncated, _ = env.step(np.zeros(2, dtype=np.float32))
        for p, seen in zip(base._cov, base._det, strict=True):
            if seen:
                ev = np.linalg.eigvalsh(_sym(p))
                worst = min(worst, ev[0] / ev[-1])
        if terminated or truncated:
            break
    assert 0.0 < worst < 1e-6  # positive, at a condition number past 1e6


@settings(max_examples=examples(200))
@given(
    seed=st.integers(0, 2**31 - 1),
    log_cond=st.floats(0.0, 14.0),
    log_scale=st.floats(-6.0, 8.0),
    size=st.sampled_from([3, 6]),
)
def test_observed_covariance_is_positive_definite_after_the_float32_cast(
    seed: int, log_cond: float, log_scale: float, size: int
) -> None:
    """Any positive definite P (condition number up to 1e14, entries 1e-6..1e8), published by
    ``observed_covariance`` and cast to float32, has a Cholesky factor; the plain cast of the
    same P often has not (checked on the worst conditions)."""
    from vision_guidance_env.filters.ekf import observed_covariance
    from vision_guidance_env.layout import COV6_INDEX, COV_INDEX

    rng = np.random.default_rng(seed)
    Q, _ = np.linalg.qr(rng.normal(size=(size, size)))
    ev = 10.0 ** (log_scale - np.linspace(0.0, log_cond, size))
    P = (Q * ev) @ Q.T
    P = 0.5 * (P + P.T)
    index = COV_INDEX if size == 3 else COV6_INDEX
    p = tuple(P[i, j] for i, j in index)
    pub = np.array(observed_covariance(p, size), dtype=np.float32).astype(np.float64)
    M = np.zeros((size, size))
    for v, (i, j) in zip(pub, index, strict=True):
        M[i, j] = M[j, i] = v
    np.linalg.cholesky(M)  # raises if not positive definite


def test_plain_float32_cast_of_a_flat_covariance_is_not_positive_definite() -> None:
    """Why the published covariance is inflated: the float32 cast of an observed covariance
    of condition 4e8 (the obstacle mission at sigma = 1e-3) is indefinite."""
    from vision_guidance_env.filters.ekf import observed_covariance, update_components

    L = attitude_from_boresight(np.array([1.0, 0.3, 0.2]))
    x = np.array([45.0, 13.5, 9.0])
    _, p = update_components(
        tuple(x), (400.0, 400.0, 400.0, 0.0, 0.0, 0.0), tuple(ref_h(L, x)), tuple(L.ravel()), 1e-3
    )
    plain = _sym(tuple(np.float32(v) for v in p))
    published = _sym(tuple(np.float32(v) for v in observed_covariance(p, 3)))
    assert np.linalg.eigvalsh(plain).min() < 0.0
    assert np.linalg.eigvalsh(published).min() > 0.0


def test_generated_6_state_kernel_is_up_to_date() -> None:
    """``vision_guidance_env/filters/_ud6.py`` is exactly what its generator writes."""
    from vision_guidance_env.filters import gen_ud6

    assert gen_ud6.OUT.read_text() == gen_ud6.source()


@pytest.mark.parametrize("sigma", [1.0, 1e-2, 2.6e-4, 1e-4])
def test_6_state_update_stays_positive_definite_and_equals_the_joint_update(sigma: float) -> None:
    """The 6-state U D U^T update against the joint update (eqs. 12-14, the Joseph form of
    eq. 13 in 50-digit arithmetic) along a flight past a moving point, from the default sigma
    down to the smallest valid one (the geometry where the previous form of the update lost
    definiteness is in ``tests/test_fuzz.py``)."""
    import mpmath as mp

    from vision_guidance_env.filters.ekf import PositionVelocityFilter, predict6_components
    from vision_guidance_env.layout import COV6_INDEX

    mp.mp.dps = 50
    f = PositionVelocityFilter(2.0)
    rng = np.random.default_rng(3)
    target, vt = np.array([40.0, 6.0, -4.0]), np.array([1.0, -0.5, 0.3])
    pos, vel = np.zeros(3), np.array([10.0, 1.0, 0.0])
    x, p = f.initial(tuple(target + rng.normal(0, 2.0, 3) - pos), tuple(vel), 0.2)
    for _ in range(25):
        acc = rng.normal(0.0, 2.0, 3)
        x, p = predict6_components(x, p, tuple(acc), 0.1)
        pos, vel, target = pos + vel * 0.1 + 0.005 * acc, vel + 0.1 * acc, target + vt * 0.1
        L = attitude_from_boresight(np.array(x[:3]))
        z = ref_h(L, target - pos) + rng.normal(0.0, sigma / max(L[0] @ (target - pos), 1.0), 2)
        new_x, new_p = update6_components_checked(x, p, z, L, sigma)
        P = np.zeros((6, 6))
        for v, (i, j) in zip(new_p, COV6_INDEX, strict=True):
            P[i, j] = P[j, i] = float(v)
        np.linalg.cholesky(P)  # positive definite
        x, p = new_x, new_p


def update6_components_checked(x: tuple, p: tuple, z: np.ndarray, L: np.ndarray, sigma: float):  # type: ignore[no-untyped-def]
    """``update6_components`` and the joint Joseph update in 50 digits: the same x' and P'."""
    import mpmath as mp

    from vision_guidance_env.filters.ekf import update6_components
    from vision_guidance_env.layout import COV6_INDEX

    new_x, new_p = update6_components(x, p, tuple(z), tuple(float(v) for v in L.ravel()), sigma)
    P = mp.matrix(6, 6)
    for v, (i, j) in zip(p, COV6_INDEX, strict=True):
        P[i, j] = P[j, i] = mp.mpf(v)
    X = mp.matrix([mp.mpf(v) for v in x])
    Lm = mp.matrix(L.tolist())
    Xc = Lm * X[0:3, 0]
    h = [Xc[1] / Xc[0], Xc[2] / Xc[0]]
    M = mp.matrix([[-h[0], 1, 0], [-h[1], 0, 1]]) * Lm
    H = mp.matrix(2, 6)
    for r in range(2):
        for c in range(3):
            H[r, c] = M[r, c] / Xc[0]
    R = mp.eye(2) * (mp.mpf(sigma) / Xc[0]) ** 2
    K = P * H.T * (H * P * H.T + R) ** -1
    innovation = mp.matrix([mp.mpf(float(z[0])) - h[0], mp.mpf(float(z[1])) - h[1]])
    x_ref = X + K * innovation
    A = mp.eye(6) - K * H
    P_ref = A * P * A.T + K * R * K.T
    scale = max(abs(float(P_ref[i, i])) for i in range(6))
    for k, (i, j) in enumerate(COV6_INDEX):
        assert abs(float(new_p[k]) - float(P_ref[i, j])) <= 1e-9 * scale
    for i in range(6):
        assert abs(float(new_x[i]) - float(x_ref[i])) <= 1e-8 * (1.0 + abs(float(x_ref[i])))
    return new_x, new_p
