"""Tests of vision_guidance_env.camera: attitude, pinhole projection, Jacobian, FOV, noise."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from tests.profiles import examples
from vision_guidance_env.camera import (
    IDENTITY_ROWS,
    attitude_from_boresight,
    hbar,
    in_fov,
    innovation_terms,
    measure,
    measurement_jacobian,
    noise_std,
    project,
    to_camera,
    visible_components,
)

coords = st.floats(-100.0, 100.0, allow_nan=False, allow_infinity=False)
directions = arrays(np.float64, 3, elements=coords).filter(lambda v: np.linalg.norm(v) > 1e-3)
vertical = st.builds(
    lambda sign, scale, eps: np.array([eps, 0.0, sign * scale]),
    st.sampled_from([-1.0, 1.0]),
    st.floats(1e-2, 1e3),
    st.sampled_from([0.0, 1e-12, 1e-8, 1e-6, 1e-4]),
)


def _check_rotation(L: np.ndarray, boresight: np.ndarray) -> None:
    np.testing.assert_allclose(L @ L.T, np.eye(3), rtol=0, atol=1e-9)
    assert np.linalg.det(L) == pytest.approx(1.0, abs=1e-9)
    np.testing.assert_allclose(L[0], boresight / np.linalg.norm(boresight), rtol=0, atol=1e-12)


@settings(max_examples=examples(200))
@given(boresight=st.one_of(directions, vertical))
def test_attitude_is_right_handed_rotation_with_boresight_first(boresight: np.ndarray) -> None:
    L = attitude_from_boresight(boresight)
    assert L.shape == (3, 3)
    _check_rotation(L, boresight)
    # right-handed: x cross y = z
    np.testing.assert_allclose(np.cross(L[0], L[1]), L[2], rtol=0, atol=1e-9)
    b = boresight / np.linalg.norm(boresight)
    if abs(b[2]) < 1.0 - 1e-6:
        # camera Y is horizontal and camera Z leans up (inertial Z made perpendicular)
        assert abs(L[1, 2]) < 1e-9
        assert L[2, 2] > 0.0
    # the boresight maps onto the optical axis
    np.testing.assert_allclose(L @ b, [1.0, 0.0, 0.0], rtol=0, atol=1e-9)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_vertical_boresight_uses_inertial_y(sign: float) -> None:
    L = attitude_from_boresight(np.array([0.0, 0.0, 5.0 * sign]))
    _check_rotation(L, np.array([0.0, 0.0, sign]))
    np.testing.assert_allclose(L[2], [0.0, 1.0, 0.0], rtol=0, atol=1e-15)


@pytest.mark.parametrize("length", [1.0, 1e-3, 42.0])
def test_inertial_x_boresight_gives_identity(length: float) -> None:
    np.testing.assert_allclose(
        attitude_from_boresight(np.array([length, 0.0, 0.0])), np.eye(3), rtol=0, atol=1e-15
    )


def test_attitude_batch_and_rejects_zero() -> None:
    rng = np.random.default_rng(0)
    b = rng.normal(size=(4, 2, 3))
    b[0, 0] = [0.0, 0.0, -2.0]  # vertical in the batch
    L = attitude_from_boresight(b)
    assert L.shape == (4, 2, 3, 3)
    for i in range(4):
        for j in range(2):
            np.testing.assert_allclose(L[i, j], attitude_from_boresight(b[i, j]), atol=1e-15)
    with pytest.raises(ValueError):
        attitude_from_boresight(np.zeros(3))
    with pytest.raises(ValueError):
        attitude_from_boresight(np.array([np.nan, 1.0, 0.0]))


def test_project_and_hbar_values() -> None:
    xc = np.array([4.0, 2.0, -1.0])
    np.testing.assert_allclose(project(xc), [0.5, -0.25], rtol=1e-15)
    np.testing.assert_array_equal(hbar(project(xc)), [[-0.5, 1.0, 0.0], [0.25, 0.0, 1.0]])
    L = attitude_from_boresight(np.array([1.0, 1.0, 0.0]))
    X = np.array([3.0, 1.0, 2.0])
    np.testing.assert_allclose(to_camera(L, X), L @ X, rtol=1e-15)
    # range is preserved by the rotation
    assert np.linalg.norm(to_camera(L, X)) == pytest.approx(np.linalg.norm(X), rel=1e-14)


@settings(max_examples=examples(150))
@given(
    boresight=st.one_of(directions, vertical),
    cam=arrays(
        np.float64,
        3,
        elements=st.floats(-50.0, 50.0, allow_nan=False),
    ),
    depth=st.floats(2.0, 300.0),
)
def test_measurement_jacobian_equals_finite_differences(
    boresight: np.ndarray, cam: np.ndarray, depth: float
) -> None:
    L = attitude_from_boresight(boresight)
    cam = cam.copy()
    cam[0] = depth
    X = L.T @ cam  # a point in front of the camera
    H = measurement_jacobian(L, X)
    assert H.shape == (2, 3)
    step = 1e-5 * np.linalg.norm(X)
    fd = np.empty((2, 3))
    for j in range(3):
        e = np.zeros(3)
        e[j] = step
        fd[:, j] = (project(to_camera(L, X + e)) - project(to_camera(L, X - e))) / (2 * step)
    scale = np.abs(fd).max()
    np.testing.assert_allclose(H, fd, rtol=0, atol=1e-6 * scale + 1e-14)


def test_measurement_jacobian_batch() -> None:
    rng = np.random.default_rng(1)
    L = attitude_from_boresight(rng.normal(size=(5, 3)) + [3.0, 0.0, 0.0])
    X = np.einsum("nji,nj->ni", L, rng.uniform(5.0, 50.0, (5, 3)))
    H = measurement_jacobian(L, X)
    assert H.shape == (5, 2, 3)
    for i in range(5):
        np.testing.assert_allclose(H[i], measurement_jacobian(L[i], X[i]), rtol=1e-14)


@pytest.mark.parametrize("fov_deg", [10.0, 30.0, 45.0, 60.0])
def test_in_fov_boundary(fov_deg: float) -> None:
    depth = 20.0
    edge = depth * np.tan(np.radians(fov_deg))
    angle = 0.7  # direction of the lateral offset in the image plane
    on = np.array([depth, edge, 0.0])
    assert bool(in_fov(on, fov_deg))  # boundary is inside (<=)
    for scale, expected in [(1.0 - 1e-9, True), (1.0 + 1e-9, False), (0.5, True), (2.0, False)]:
        pt = np.array([depth, scale * edge * np.cos(angle), scale * edge * np.sin(angle)])
        assert bool(in_fov(pt, fov_deg)) is expected, (scale, fov_deg)
    # behind the camera or on the image plane: never seen, with or without a limit
    for fov in (fov_deg, None):
        assert not bool(in_fov(np.array([-depth, 0.0, 0.0]), fov))
        assert not bool(in_fov(np.array([0.0, 0.0, 0.0]), fov))
    assert bool(in_fov(np.array([1e-6, 1e3, -1e3]), None))
    batch = np.array([on, [depth, 2 * edge, 0.0], [-depth, 0.0, 0.0], [depth, 0.0, 0.0]])
    np.testing.assert_array_equal(in_fov(batch, fov_deg), [True, False, False, True])


def test_measure_without_rng_is_noise_free() -> None:
    xc = np.array([[50.0, 5.0, -10.0], [10.0, 1.0, 2.0]])
    np.testing.assert_array_equal(measure(xc, 1.0, None), project(xc))
    np.testing.assert_allclose(measure(xc, 1.0, None), [[0.1, -0.2], [0.1, 0.2]], rtol=1e-15)


@pytest.mark.parametrize(("depth", "sigma"), [(50.0, 1.0), (8.0, 1.0), (120.0, 3.0)])
def test_measure_noise_std_is_sigma_over_true_depth(depth: float, sigma: float) -> None:
    n = 20000
    xc = np.array([depth, 0.3 * depth, -0.1 * depth])
    z = measure(np.broadcast_to(xc, (n, 3)), sigma, np.random.default_rng(2024))
    assert z.shape == (n, 2)
    expected = sigma / depth
    assert noise_std(np.array(depth), sigma) == pytest.approx(expected, rel=1e-15)
    err = z - project(xc)
    # 1/sqrt(2 n) = 0.5 % standard error on the std; 3 % is > 5 standard errors
    np.testing.assert_allclose(err.std(axis=0), expected, rtol=0.03)
    np.testing.assert_allclose(err.mean(axis=0), 0.0, atol=5 * expected / np.sqrt(n))
    # the two image axes are independent
    assert abs(np.corrcoef(err.T)[0, 1]) < 0.05


def test_measure_reproducible_and_depth_dependent() -> None:
    xc = np.array([[10.0, 0.0, 0.0], [100.0, 0.0, 0.0]])
    z1 = measure(xc, 1.0, np.random.default_rng(7))
    z2 = measure(xc, 1.0, np.random.default_rng(7))
    np.testing.assert_array_equal(z1, z2)
    # same normal draws scaled by 1/Xc: the far point is 10x less noisy
    std = np.random.default_rng(7).standard_normal((2, 2))
    np.testing.assert_allclose(z1, std / xc[:, :1], rtol=1e-14)


def test_innovation_terms_identity_shortcut_equals_the_general_formula() -> None:
    """L_c = I takes a shortcut (no products with 0 and 1): the same numbers, on floats and on
    arrays, as the general formula with an equal attitude that is not the shared constant."""
    general = tuple(float(v) for v in np.eye(3).ravel())
    assert general == IDENTITY_ROWS and general is not IDENTITY_ROWS
    rng = np.random.default_rng(3)
    for _ in range(50):
        x = (float(rng.uniform(5.0, 200.0)), *rng.uniform(-50.0, 50.0, 2).tolist())
        a = rng.normal(size=(3, 3))
        P = 100.0 * a @ a.T + np.eye(3)
        p = (P[0, 0], P[1, 1], P[2, 2], P[0, 1], P[0, 2], P[1, 2])  # COV_INDEX order
        fast = innovation_terms(x, p, IDENTITY_ROWS, 2.0)
        slow = innovation_terms(x, p, general, 2.0)
        assert fast == slow
    xs = tuple(rng.uniform(5.0, 100.0, 64) for _ in range(3))
    ps = tuple(np.full(64, v) for v in p)
    fast = innovation_terms(xs, ps, IDENTITY_ROWS, 0.5)
    slow = innovation_terms(xs, ps, general, 0.5)
    for f, s in zip(fast, slow, strict=True):
        np.testing.assert_array_equal(np.broadcast_to(f, (64,)), np.broadcast_to(s, (64,)))


@pytest.mark.parametrize("fov_deg", [None, 10.0, 45.0])
def test_visible_components_is_in_fov_and_deep_enough_on_floats_and_arrays(
    fov_deg: float | None,
) -> None:
    rng = np.random.default_rng(5)
    cam = rng.uniform(-60.0, 60.0, size=(2000, 3))
    tan = None if fov_deg is None else float(np.tan(np.radians(fov_deg)))
    on_arrays = visible_components(cam[:, 0], cam[:, 1], cam[:, 2], 2.0, tan)
    on_floats = [visible_components(*c, 2.0, tan) for c in cam.tolist()]
    assert all(isinstance(v, bool) for v in on_floats)
    np.testing.assert_array_equal(on_arrays, on_floats)
    expected = in_fov(cam, fov_deg) & (cam[:, 0] >= 2.0)
    np.testing.assert_array_equal(on_arrays, expected)  # no sample sits on the cone's edge
    assert 0 < on_arrays.sum() < len(cam)


def test_gimbal_axis_floats_equal_arrays_and_the_plain_rule() -> None:
    """The target where usable and not at the origin, else V_v; the same on floats and arrays."""
    from vision_guidance_env.camera import gimbal_axis
    from vision_guidance_env.ops import ARRAY_OPS, FLOAT_OPS

    rng = np.random.default_rng(5)
    target = rng.normal(size=(40, 3))
    target[::7] = 0.0  # at the origin: not followed
    ok = rng.random(40) < 0.6
    vel = rng.normal(size=(40, 3))
    ref = np.where((ok & np.any(target != 0.0, axis=1))[:, None], target, vel)
    batch = np.stack(gimbal_axis(tuple(target.T), ok, tuple(vel.T), ARRAY_OPS), axis=-1)
    np.testing.assert_array_equal(batch, ref)
    for n in range(40):
        one = gimbal_axis(tuple(target[n].tolist()), bool(ok[n]), tuple(vel[n].tolist()), FLOAT_OPS)
        assert one == tuple(ref[n].tolist())
